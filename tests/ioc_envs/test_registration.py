"""Every registered ioc_envs/* id: Gymnasium and SB3 env checkers, seeding, plugin loading."""

import subprocess
import sys

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env
from stable_baselines3.common.env_checker import check_env as sb3_check_env

import ioc_envs
from ioc_envs.registration import ENVS

#: ids whose episodes walk a MuJoCo plant for every step (about a minute per check here)
SLOW = {"ioc_envs/GaitSettings-v0"}
# every registered id, plus the non-default variants that change the dynamics
VARIANTS = [pytest.param(env_id, {}, marks=pytest.mark.slow) if env_id in SLOW else (env_id, {}) for env_id in ENVS]
VARIANTS += [("ioc_envs/ConstrainedLQ-v0", {"system": "nonlinear"})]


@pytest.mark.parametrize(("env_id", "kwargs"), VARIANTS)
def test_env_checkers(env_id, kwargs):
    env = gym.make(env_id, **kwargs)
    check_env(env.unwrapped, skip_render_check=True)
    sb3_check_env(env.unwrapped, warn=False)


def rollout(env, seed, n_steps):
    obs, _ = env.reset(seed=seed)
    env.action_space.seed(seed)
    out = [obs]
    for _ in range(n_steps):
        obs, reward, terminated, truncated, _ = env.step(env.action_space.sample())
        out.append(np.r_[obs, reward])
        if terminated or truncated:
            obs, _ = env.reset()
            out.append(obs)
    return np.concatenate(out)


@pytest.mark.parametrize(("env_id", "kwargs"), VARIANTS)
def test_seeded_rollouts_are_reproducible(env_id, kwargs):
    a = rollout(gym.make(env_id, **kwargs), seed=3, n_steps=25)
    b = rollout(gym.make(env_id, **kwargs), seed=3, n_steps=25)
    c = rollout(gym.make(env_id, **kwargs), seed=4, n_steps=25)
    np.testing.assert_array_equal(a, b)
    assert a.shape == c.shape and not np.array_equal(a, c)


def test_make_through_plugin_in_fresh_process():
    code = ("import gymnasium as gym; env = gym.make('ioc_envs/ConstrainedLQ-v0'); "
            "env.reset(seed=0); print(env.observation_space.shape)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "(4,)"


def test_make_with_module_prefix_in_fresh_process():
    code = "import gymnasium as gym; print(gym.make('ioc_envs:ioc_envs/ConstrainedLQ-v0').spec.id)"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "ioc_envs/ConstrainedLQ-v0"


def test_import_order_does_not_matter():
    code = "import ioc_envs, gymnasium as gym; print(gym.make('ioc_envs/ConstrainedLQ-v0').spec.id)"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "ioc_envs/ConstrainedLQ-v0"


def test_register_is_idempotent():
    before = len(gym.registry)
    ioc_envs.register_envs()
    assert len(gym.registry) == before
