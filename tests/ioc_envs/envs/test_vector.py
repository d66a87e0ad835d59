"""The vector env against N independent single envs, and its action rule."""

from collections import OrderedDict

import gymnasium as gym
import numpy as np
import pytest

from ioc_envs import ConfigError, DataError
from ioc_envs.core.kernels import UnsupportedOperation
from ioc_envs.envs import env_rules, vector
from ioc_envs.envs.vector import StateVectorEnv

CASES = [
    ("ioc_envs/ConstrainedLQ-v0", {"system": "nonlinear"}),
    ("ioc_envs/LQR-v0", {"horizon": 12}),
    ("ioc_envs/Pendulum-v0", {"horizon": 30, "initial_spread": 0.5}),
]


def single_runs(env_id, kwargs, seed, actions):
    """Each copy as its own env: reset(seed=seed + i), the same actions, reset() at truncation."""
    runs = []
    for i in range(actions.shape[1]):
        env = gym.make(env_id, **kwargs).unwrapped
        obs, _ = env.reset(seed=seed + i)
        rows = []
        for a in actions[:, i]:
            next_obs, reward, _, truncated, info = env.step(a)
            rows.append((obs, reward, info["action"], next_obs, truncated))
            obs = env.reset()[0] if truncated else next_obs
        runs.append(rows)
    return runs


@pytest.mark.parametrize(("env_id", "kwargs"), CASES)
def test_copies_step_as_independent_envs_across_an_autoreset(env_id, kwargs):
    n, seed = 5, 11
    venv = StateVectorEnv(env_id, n, **kwargs)
    horizon = venv.problem.horizon
    high = venv.single_action_space.high
    scale = 1.5 * high if np.isfinite(high).all() else 1.0
    actions = scale * np.random.default_rng(0).uniform(-1, 1, (horizon + 3, n, venv.problem.n_u))
    runs = single_runs(env_id, kwargs, seed, actions)
    obs, _ = venv.reset(seed=seed)
    for k, a in enumerate(actions):
        next_obs, rewards, terminated, truncated, infos = venv.step(a)
        want = [run[k] for run in runs]
        np.testing.assert_allclose(obs, [w[0] for w in want], rtol=1e-14, atol=1e-15)
        np.testing.assert_allclose(rewards, [w[1] for w in want], rtol=1e-13, atol=1e-15)
        np.testing.assert_array_equal(infos["action"], [w[2] for w in want])
        np.testing.assert_array_equal(truncated, [w[4] for w in want])
        assert not terminated.any()
        final = np.stack(infos[vector._FINAL_OBS]) if truncated.all() else next_obs
        np.testing.assert_allclose(final, [w[3] for w in want], rtol=1e-14, atol=1e-15)
        obs = next_obs


def test_casadi_map_where_the_kernel_lacks_an_operation(monkeypatch):
    def refuse(fn, flavour="scalar"):
        raise UnsupportedOperation("test")

    kwargs = {"system": "nonlinear"}
    fast = StateVectorEnv("ioc_envs/ConstrainedLQ-v0", 4, **kwargs)
    monkeypatch.setattr(env_rules, "python_kernel", refuse)
    monkeypatch.setattr(env_rules, "_COMPILED", OrderedDict())   # not the kernel compiled above
    slow = StateVectorEnv("ioc_envs/ConstrainedLQ-v0", 4, **kwargs)
    assert slow._kernel is None
    actions = np.random.default_rng(2).uniform(-1, 1, (3, 4, 1))
    results = []
    for venv in (fast, slow):
        venv.reset(seed=0)
        results.append([venv.step(a)[:2] for a in actions])
    for (obs_f, rew_f), (obs_s, rew_s) in zip(*results):
        np.testing.assert_allclose(obs_f, obs_s, rtol=1e-14)
        np.testing.assert_allclose(rew_f, rew_s, rtol=1e-14)


def test_action_rule_and_bad_arguments():
    venv = StateVectorEnv("ioc_envs/ConstrainedLQ-v0", 3)
    venv.reset(seed=0)
    _, _, _, _, infos = venv.step([[2.0], [-0.5], [-3.0]])
    np.testing.assert_array_equal(infos["action"], [[1.0], [-0.5], [-1.0]])
    np.testing.assert_array_equal(infos["action_clipped"], [True, False, True])
    for bad in ([[0.1], [np.nan], [0.2]], [[0.1], [0.2]], "up"):
        with pytest.raises(DataError):
            venv.step(bad)
    with pytest.raises(ConfigError, match="num_envs"):
        StateVectorEnv("ioc_envs/LQR-v0", 0)
    with pytest.raises(ConfigError, match="seed"):
        venv.reset(seed=[1, 2])
    short = StateVectorEnv("ioc_envs/LQR-v0", 2, horizon=1)
    short.reset(seed=0)
    assert short.step(np.zeros((2, 1)))[3].all()
