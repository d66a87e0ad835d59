"""The estimator base class: what ``fit`` guarantees for every estimator."""

import dataclasses
from typing import ClassVar

import numpy as np
import pytest

import ioc_envs
import methods
from ioc_envs import ConfigError, DataError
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


@dataclasses.dataclass
class MeanRating(Estimator):
    """A ratings estimator: the mean rating per phase (what a constant reward model predicts)."""

    name: ClassVar[str] = "test-mean-rating"
    data_kind: ClassVar[str] = "ratings"

    def _fit(self, problem, ratings, rng):
        return FittedResult(self.name, problem, {"mean": ratings.labels.mean(axis=0)}, OPTIMAL)


def test_an_estimator_of_another_data_kind_gets_its_validated_container():
    from tests.ioc_envs.data.test_ratings import sample

    spec, ratings = ioc_envs.spec("ioc_envs/ConstrainedLQ-v0"), sample()
    result = MeanRating().fit(spec, [ratings, ratings])
    np.testing.assert_allclose(result.params["mean"], ratings.labels.mean(axis=0))
    assert result.data_used == {"ratings": 48, "rated_samples": 12, "env_steps": 0}
    with pytest.raises(DataError, match="Ratings container"):
        MeanRating().fit(spec, ioc_envs.demonstrations("ioc_envs/ConstrainedLQ-v0", 1, seed=0))


def test_an_unregistered_data_kind_is_refused_at_registration():
    @dataclasses.dataclass
    class Prefers(MeanRating):
        name: ClassVar[str] = "test-prefers"
        data_kind: ClassVar[str] = "preferences"

    with pytest.raises(ConfigError, match="not registered"):
        methods.register(Prefers)
