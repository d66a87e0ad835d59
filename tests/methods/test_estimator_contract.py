"""The contract of the estimator interface, checked for EVERY registered estimator.

Parametrised over :func:`methods.names`, so estimators added to the registry (built-in table,
runtime registration or entry points) are covered without editing this file.  Each is fitted
on the first small task it supports; expensive estimators get a tiny budget from ``SMALL``
(a budget large enough to learn something is exercised in their own tests).
"""

import dataclasses

import gymnasium as gym
import numpy as np
import pytest

import ioc_envs
import methods
from ioc_envs import DataError, UnsupportedProblemError
from methods import FittedResult

#: candidate small tasks (env id, env kwargs), tried in order
TASKS = [("ioc_envs/ConstrainedLQ-v0", {"system": "linear"}), ("ioc_envs/ConstrainedLQ-v0", {"system": "nonlinear"})]
TASKS += [(env_id, {}) for env_id in ioc_envs.env_ids() if env_id != "ioc_envs/ConstrainedLQ-v0"
          and "demonstrations" in ioc_envs.params(env_id).data_kinds]
#: tiny budgets of the expensive estimators (everything else runs with its defaults)
SMALL = {
    "gail": {"total_timesteps": 256, "n_steps": 32, "n_epochs": 2, "batch_size": 64},
    "airl": {"total_timesteps": 256, "n_steps": 32, "n_epochs": 2, "batch_size": 64},
    "bc": {"n_epochs": 20},
    "dagger": {"rounds": 2, "episodes_per_round": 2, "n_envs": 2, "bc_batches_per_round": 10},
}
N_DEMOS = 3


def task_for(name):
    """The first task in TASKS that estimator ``name`` supports (skips estimators of other data kinds)."""
    cls = methods.get(name)
    if cls.data_kind != "demonstrations":
        pytest.skip(f"{name} takes {cls.data_kind}: this contract is the demonstrations one (see its own tests)")
    for env_id, kwargs in TASKS:
        if cls.supports(ioc_envs.spec(env_id, **kwargs)):
            return env_id, kwargs
    pytest.fail(f"{name} supports none of the contract tasks {TASKS}; add a small task for it")


class Fitter:
    """An estimator of the contract tasks with its oracle, if it is interactive."""

    def __init__(self, name, env_id, kwargs):
        self.estimator = methods.make(name, **SMALL.get(name, {}))
        self.oracle = {"oracle": ioc_envs.expert(env_id, **kwargs)} if methods.get(name).interactive else {}

    def fit(self, problem, data, **kwargs):
        return self.estimator.fit(problem, data, **self.oracle, **kwargs)



@pytest.fixture(scope="module")
def fitted():
    """One fit per estimator (seed 0), shared by the checks of the result."""
    cache = {}

    def get(name):
        if name not in cache:
            env_id, kwargs = task_for(name)
            demos = ioc_envs.demonstrations(env_id, N_DEMOS, seed=0, **kwargs)
            cache[name] = (env_id, kwargs, Fitter(name, env_id, kwargs).fit(ioc_envs.spec(env_id, **kwargs), demos, seed=0))
        return cache[name]
    return get


#: the estimators of demonstrations (those of other data kinds have their own tests, e.g.
#: tests/methods/kalman_inverse for driving logs)
DEMONSTRATION_METHODS = [n for n in methods.names() if methods.get(n).data_kind == "demonstrations"]


@pytest.mark.parametrize("name", DEMONSTRATION_METHODS)
class TestContract:
    def test_class_declares_its_support(self, name):
        cls = methods.get(name)
        assert cls.name == name and isinstance(cls.data_kind, str) and isinstance(cls.requires, frozenset)
        assert (cls.__doc__ or "").strip(), f"{name} needs a docstring (its first line is its summary)"

    def test_fit_returns_a_result_with_params_or_policy(self, name, fitted):
        env_id, kwargs, result = fitted(name)
        spec = ioc_envs.spec(env_id, **kwargs)
        assert isinstance(result, FittedResult) and result.method == name and result.problem is spec
        assert isinstance(result.status, str) and result.ok, f"{name} failed on a noise-free task: {result.status}"
        assert result.params or result.policy is not None
        if "theta" in result.params:
            assert result.theta.shape == (spec.n_params,) and np.isfinite(result.theta).all()
        assert np.isfinite(result.fit_seconds) and result.fit_seconds > 0
        used = result.data_used
        assert used["demonstrations"] == N_DEMOS and used["transitions"] == N_DEMOS * spec.horizon
        assert isinstance(used["env_steps"], int) and used["env_steps"] >= 0

    def test_plan_and_policy_act(self, name, fitted):
        env_id, kwargs, result = fitted(name)
        spec = ioc_envs.spec(env_id, **kwargs)
        x0 = ioc_envs.initial_states(env_id, 1, seed=99, **kwargs)[0]
        inputs = result.plan(x0)
        assert inputs.shape == (spec.horizon, spec.n_u) and np.isfinite(inputs).all()
        if spec.input_bounds is not None:
            assert (inputs >= spec.input_bounds[0]).all() and (inputs <= spec.input_bounds[1]).all()
        if result.policy is not None:  # the policy acts in the env: its closed loop is plan(x0)
            env = gym.make(env_id, **kwargs)
            obs, _ = env.reset(seed=0, options={"initial_state": x0})
            applied = []
            for _ in range(spec.horizon):
                action, _ = result.policy.predict(obs, deterministic=True)
                assert action.shape == (spec.n_u,)
                obs, _, _, truncated, _ = env.step(action)
                applied.append(np.clip(action, env.action_space.low, env.action_space.high))
            assert truncated
            np.testing.assert_allclose(np.array(applied), inputs, rtol=1e-6, atol=1e-6)

    def test_empty_demonstration_list(self, name):
        env_id, kwargs = task_for(name)
        with pytest.raises(DataError, match="non-empty"):
            Fitter(name, env_id, kwargs).fit(ioc_envs.spec(env_id, **kwargs), [])

    def test_nan_in_data(self, name):
        env_id, kwargs = task_for(name)
        demo = ioc_envs.demonstrations(env_id, 1, seed=0, **kwargs)[0]
        demo.obs[4, 1] = np.nan
        with pytest.raises(DataError, match="finite"):
            Fitter(name, env_id, kwargs).fit(ioc_envs.spec(env_id, **kwargs), [demo])

    def test_wrong_shapes(self, name):
        env_id, kwargs = task_for(name)
        spec, est = ioc_envs.spec(env_id, **kwargs), Fitter(name, env_id, kwargs)
        demo = ioc_envs.demonstrations(env_id, 1, seed=0, **kwargs)[0]
        with pytest.raises(DataError):
            est.fit(spec, [dataclasses.replace(demo, obs=demo.obs[:, :-1])])
        if est.estimator.exact_horizon:
            short = spec.trajectory(spec.states(demo)[:6], spec.inputs(demo)[:5])
            with pytest.raises(DataError, match=f"exactly {spec.horizon}"):
                est.fit(spec, [short])

    def test_demo_from_another_problem(self, name):
        env_id, kwargs = task_for(name)
        others = [(e, k) for e, k in TASKS if (e, k) != (env_id, kwargs)]
        other_id, other_kwargs = others[0]
        demos = ioc_envs.demonstrations(other_id, 1, seed=0, **other_kwargs)
        with pytest.raises(DataError, match="problem"):
            Fitter(name, env_id, kwargs).fit(ioc_envs.spec(env_id, **kwargs), demos)

    def test_not_a_spec(self, name):
        env_id, kwargs = task_for(name)
        with pytest.raises(UnsupportedProblemError):
            Fitter(name, env_id, kwargs).fit(env_id, ioc_envs.demonstrations(env_id, 1, seed=0, **kwargs))

    def test_unsupported_problems_are_refused(self, name):
        cls = methods.get(name)
        for env_id, kwargs in TASKS:
            spec = ioc_envs.spec(env_id, **kwargs)
            if not cls.supports(spec):
                with pytest.raises(UnsupportedProblemError):
                    Fitter(name, *task_for(name)).fit(spec, ioc_envs.demonstrations(env_id, 1, seed=0, **kwargs))
