"""No truth on the estimator side: what the runner hands an estimator (DESIGN.md §2, §3).

An estimator that overrides ``fit`` sees everything the runner passes.  It must find no true
cost in it — no rewards on the trajectories, no truth among the spec's keywords — and an
oracle only if it declares itself interactive.
"""

import dataclasses
from typing import ClassVar

import numpy as np
import pytest

import eval.tasks as tasks
import ioc_envs
from ioc_envs import TrajectoryWithRew
from eval.runs import RunSpec, execute
from eval.sweep_config import MethodEntry
from methods import OPTIMAL, Estimator, FittedResult

SEEN: list[dict] = []


@dataclasses.dataclass
class Spy(Estimator):
    """Records what ``fit`` receives; fits nothing."""

    name: ClassVar[str] = "test-spy"
    exact_horizon: ClassVar[bool] = False

    def fit(self, problem, data, **kwargs):
        SEEN.append({"problem": problem, "data": list(data), "kwargs": kwargs})
        return FittedResult(self.name, problem, {}, OPTIMAL)

    def _fit(self, problem, demos, rng):  # never reached: fit is overridden
        raise AssertionError


@dataclasses.dataclass
class InteractiveSpy(Spy):
    name: ClassVar[str] = "test-interactive-spy"
    interactive: ClassVar[bool] = True


def _arrays(obj):
    """Every numeric array reachable from a trajectory (its fields and its infos)."""
    for value in vars(obj).values() if hasattr(obj, "__dict__") else dataclasses.asdict(obj).values():
        if isinstance(value, np.ndarray) and value.dtype != object:
            yield np.asarray(value, dtype=float)
        elif isinstance(value, np.ndarray):
            for item in value:
                yield from (np.asarray(v, dtype=float) for v in item.values() if isinstance(v, (int, float)))


@pytest.mark.parametrize("task_name", ["lq-linear-noisy", "lqr-clean", "pendulum-clean"])
def test_an_estimator_overriding_fit_cannot_read_the_true_costs(task_name):
    task = tasks.get(task_name)
    SEEN.clear()
    record = execute(RunSpec(task, MethodEntry.resolve("tests.eval.test_no_truth:Spy"), seed=3))
    assert record.status == OPTIMAL and len(SEEN) == 1
    seen = SEEN[0]
    assert set(seen["kwargs"]) == {"seed"}                           # no oracle, no config smuggled in
    params, spec = task.env_params(), seen["problem"]
    assert not set(params.truth_fields) & set(dict(spec.env_kwargs))
    costs = [params.stage_costs(spec.states(d), spec.inputs(d)) for d in seen["data"]]
    for demo, cost in zip(seen["data"], costs):
        assert not isinstance(demo, TrajectoryWithRew) and not hasattr(demo, "rews")
        for array in _arrays(demo):                                  # nor hidden anywhere else
            assert not (array.size == cost.size and np.allclose(np.abs(array.ravel()), cost))


def test_only_an_interactive_estimator_gets_the_oracle_from_the_runner():
    task = tasks.get("lq-linear-clean")
    SEEN.clear()
    execute(RunSpec(task, MethodEntry.resolve("tests.eval.test_no_truth:InteractiveSpy"), seed=0))
    oracle = SEEN[0]["kwargs"]["oracle"]
    assert isinstance(oracle, ioc_envs.Expert) and oracle.problem.name == task.spec().name
    x0 = ioc_envs.initial_states(task.env_id, 1, seed=0, **task.kwargs)[0]
    np.testing.assert_allclose(oracle.plan(x0).inputs, ioc_envs.expert(task.env_id, **task.kwargs).plan(x0).inputs)


def test_demonstrations_carry_rewards_only_on_request():
    env = "ioc_envs/ConstrainedLQ-v0"
    plain, with_rewards = (ioc_envs.demonstrations(env, 2, seed=1, rewards=r) for r in (False, True))
    assert not any(isinstance(d, TrajectoryWithRew) for d in plain)
    spec, params = ioc_envs.spec(env), ioc_envs.params(env)
    for a, b in zip(plain, with_rewards):
        np.testing.assert_array_equal(a.obs, b.obs)
        np.testing.assert_allclose(-b.rews, params.stage_costs(spec.states(b), spec.inputs(b)))
