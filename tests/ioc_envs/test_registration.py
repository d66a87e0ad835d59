"""Every registered ioc_envs/* id: Gymnasium and SB3 env checkers, PPO, seeding, registration.

Runs under gymnasium 0.29 (the main venv) and 1.x (the second venv of ``.ci/run``): the
entry-point plugin exists only in 0.29; the module form and ``import ioc_envs`` work in both.
"""

import subprocess
import sys

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env
from stable_baselines3 import PPO
from stable_baselines3.common.env_checker import check_env as sb3_check_env

import ioc_envs
from ioc_envs.registration import ENVS

#: ids whose episodes walk a MuJoCo plant for every step (about a minute per check here)
SLOW = {"ioc_envs/GaitSettings-v0"}
# every registered id, plus the non-default variants that change the dynamics
VARIANTS = [pytest.param(env_id, {}, marks=pytest.mark.slow) if env_id in SLOW else (env_id, {}) for env_id in ENVS]
VARIANTS += [("ioc_envs/ConstrainedLQ-v0", {"system": "nonlinear"})]
GYMNASIUM_1 = int(gym.__version__.split(".")[0]) >= 1


@pytest.mark.parametrize(("env_id", "kwargs"), VARIANTS)
def test_env_checkers(env_id, kwargs):
    env = gym.make(env_id, **kwargs)
    check_env(env.unwrapped, skip_render_check=True)
    sb3_check_env(env.unwrapped)   # with its warnings: SB3 refuses infinite action bounds there


@pytest.mark.parametrize("env_id", [pytest.param(e, marks=pytest.mark.slow) if e in SLOW else e for e in sorted(ENVS)])
def test_ppo_trains_on_every_id(env_id):
    env = gym.make(env_id)
    model = PPO("MlpPolicy", env, n_steps=128, batch_size=64, n_epochs=2, seed=0, device="cpu")
    model.learn(total_timesteps=256)
    assert model.num_timesteps == 256   # two rollouts of 128 steps, each followed by an update
    obs, _ = env.reset(seed=1)
    for _ in range(5):
        action, _ = model.predict(obs, deterministic=True)
        assert env.action_space.contains(action)
        obs, reward, terminated, truncated, _ = env.step(action)
        assert np.isfinite(obs).all() and np.isfinite(reward)
        if terminated or truncated:
            break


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


@pytest.mark.skipif(GYMNASIUM_1, reason="gymnasium 1.x has no entry-point plugin hook")
def test_make_through_plugin_in_fresh_process():
    code = ("import gymnasium as gym; env = gym.make('ioc_envs/ConstrainedLQ-v0'); "
            "env.reset(seed=0); print(env.observation_space.shape)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "(4,)"


@pytest.mark.skipif(not GYMNASIUM_1, reason="gymnasium 0.29 loads the plugin")
def test_without_plugin_hook_the_plain_id_needs_the_import():
    code = ("import gymnasium as gym\ntry:\n    gym.make('ioc_envs/ConstrainedLQ-v0')\n"
            "except gym.error.NamespaceNotFound:\n    print('not found')")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "not found"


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
