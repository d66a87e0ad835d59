"""The env step path against the spec's CasADi dynamics and features and the numpy true costs."""

import casadi as ca
import gymnasium as gym
import numpy as np
import pytest

from ioc_envs import DataError
from ioc_envs.envs.constrained_lq import ConstrainedLQEnv
from ioc_envs.envs.pendulum import PendulumEnv

CASES = [
    ("ioc_envs/ConstrainedLQ-v0", {}),
    ("ioc_envs/ConstrainedLQ-v0", {"system": "nonlinear", "theta": (0.5, 2.0, 1.5, 1.0)}),
    ("ioc_envs/LQR-v0", {"Q": ((2.0, 0.0), (0.0, 0.5)), "R": ((3.0,),)}),
    ("ioc_envs/LQR-v0", {"A": ((1.0, 0.1, 0.0), (0.0, 1.0, 0.1), (0.0, 0.0, 0.9)),
                         "B": ((0.0, 0.0), (0.0, 1.0), (1.0, 0.5)),
                         "Q": ((2.0, 0.5, 0.0), (0.5, 1.0, 0.0), (0.0, 0.0, 1.0)),
                         "R": ((1.0, 0.2), (0.2, 0.5)), "structure": "full", "horizon": 15}),
    ("ioc_envs/Pendulum-v0", {"Q": ((10.0, 2.0), (2.0, 5.0)), "r": 0.5, "horizon": 60}),
]


def episode(env, seed):
    """Observations, rewards, requested and applied actions of an episode of random actions, a third out of range."""
    obs, _ = env.reset(seed=seed)
    rng = np.random.default_rng(seed)
    scale = 1.0 if not np.isfinite(env.action_space.high).all() else 1.5 * env.action_space.high
    observations, rewards, requested, applied, clipped = [obs], [], [], [], []
    truncated = False
    while not truncated:
        action = scale * rng.uniform(-1, 1, env.action_space.shape)
        obs, reward, terminated, truncated, info = env.step(action)
        assert not terminated and isinstance(reward, float)
        observations.append(obs)
        rewards.append(reward)
        requested.append(action)
        applied.append(info["action"])
        clipped.append(info["action_clipped"])
    return np.array(observations), np.array(rewards), np.array(requested), np.array(applied), np.array(clipped)


@pytest.mark.parametrize(("env_id", "kwargs"), CASES)
def test_episodes_follow_the_spec_dynamics_and_the_true_costs(env_id, kwargs):
    env = gym.make(env_id, **kwargs).unwrapped
    spec, params = env.problem, env.params
    obs, rewards, requested, applied, clipped = episode(env, seed=3)
    low, high = env.action_space.low, env.action_space.high
    np.testing.assert_array_equal(applied, np.clip(requested, low, high))
    np.testing.assert_array_equal(clipped, (applied != requested).any(axis=1))
    # states: CasADi's rollout of the spec's dynamics from the first state, the same operations
    states = spec.rollout(obs[0, : spec.n_x], applied)
    np.testing.assert_array_equal(obs, spec.observe(states, applied))
    # rewards: minus the true stage costs (numpy, the env params' own formula)
    np.testing.assert_allclose(rewards, -params.stage_costs(states, applied), rtol=1e-13, atol=1e-15)


@pytest.mark.parametrize("system", ["linear", "nonlinear"])
def test_constrained_lq_return_is_minus_the_spec_objective(system):
    env = gym.make("ioc_envs/ConstrainedLQ-v0", system=system, theta=(0.5, 2.0, 1.5, 1.0)).unwrapped
    obs, rewards, _, applied, _ = episode(env, seed=5)
    phi = np.asarray(env.problem.condensed.phi(applied.ravel(), obs[0, :2])).ravel()   # P2 §6.1 features, CasADi
    assert rewards.sum() == pytest.approx(-np.dot(env.params.theta, phi), rel=1e-13)


def test_pendulum_rewards_are_the_stage_features_times_the_true_theta():
    env = gym.make("ioc_envs/Pendulum-v0", Q=((10.0, 2.0), (2.0, 5.0)), r=0.5, horizon=40).unwrapped
    obs, rewards, _, applied, _ = episode(env, seed=7)
    x, u = ca.SX.sym("x", 2), ca.SX.sym("u", 1)
    phi = ca.Function("phi", [x, u], [env.problem.stage_features(x, u)]).map(len(applied))
    features = np.asarray(phi(obs[:-1].T, applied.T)).T
    np.testing.assert_allclose(rewards, -features @ env.params.true_theta(), rtol=1e-13)


@pytest.mark.parametrize("action", [[np.nan], [np.inf], [0.1, 0.2], "up", [[0.1, 0.2]]])
def test_malformed_actions_raise(action):
    env = gym.make("ioc_envs/Pendulum-v0").unwrapped
    env.reset(seed=0)
    with pytest.raises(DataError, match="finite number"):
        env.step(action)


def test_steps_after_truncation_raise():
    env = gym.make("ioc_envs/LQR-v0", horizon=2).unwrapped
    env.reset(seed=0)
    env.step(np.zeros(1))
    assert env.step(np.zeros(1))[3]
    with pytest.raises(RuntimeError, match="truncated"):
        env.step(np.zeros(1))


class _InverseCostPendulum(PendulumEnv):
    """A cost 1 / theta, infinite at theta = 0: Python's float division raises there."""

    def _cost_expression(self, x, u, u_prev, s):
        return 1 / x[0]


def test_where_python_raises_the_step_takes_casadis_ieee_value():
    env = _InverseCostPendulum()
    env.reset(options={"initial_state": [0.0, 0.0]})
    obs, reward, *_ = env.step([0.0])
    assert reward == -np.inf
    np.testing.assert_array_equal(obs, [0.0, 0.0])
    env.reset(options={"initial_state": [0.5, 0.0]})
    assert env.step([1.0])[1] == -2.0


def test_kernel_and_casadi_function_agree_off_trajectory():
    env = ConstrainedLQEnv(system="nonlinear")
    entries = np.random.default_rng(1).standard_normal(5).tolist()   # x (2), u_prev, s, u
    np.testing.assert_array_equal(env._kernel(*entries), env._casadi_kernel(*entries))
