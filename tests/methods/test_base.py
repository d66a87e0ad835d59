"""The estimator base class: what ``fit`` guarantees for every estimator."""

import dataclasses
from typing import ClassVar

import numpy as np

import ioc_envs
from methods import INADMISSIBLE, OPTIMAL, Estimator, FittedResult


@dataclasses.dataclass
class Fixed(Estimator):
    """Returns a fixed theta with status optimal, whatever the data."""

    name: ClassVar[str] = "fixed"
    exact_horizon: ClassVar[bool] = False
    theta: tuple = ()

    def _fit(self, problem, demos, rng):
        return FittedResult(self.name, problem, {"theta": np.array(self.theta)}, OPTIMAL)


def test_an_estimate_outside_the_admissible_set_is_no_success():
    env = "ioc_envs/Pendulum-v0"
    spec, demos = ioc_envs.spec(env), ioc_envs.demonstrations(env, 1, seed=0)
    # Q = [[1, 3], [3, 1]] has eigenvalue -2; r = -0.5 violates r >= 0
    for theta, what in (((1.0, 3.0, 1.0, 0.0, 1.0), "Q has eigenvalue -2"), ((1.0, 0.0, 1.0, -0.5, 1.0), "r = -0.5")):
        result = Fixed(theta=theta).fit(spec, demos)
        assert result.status == INADMISSIBLE and not result.ok
        assert what in result.diagnostics["error"]
    assert Fixed(theta=(1.0, 0.5, 1.0, 0.0, 1.0)).fit(spec, demos).status == OPTIMAL
