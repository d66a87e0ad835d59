"""LQR-v0: the Riccati expert, closed-loop demonstrations, the Q/R family, env rules."""

import gymnasium as gym
import numpy as np
import pytest

import ioc_envs
from ioc_envs import ConfigError, DataError
from ioc_envs.envs.lqr import EFFORT_WEIGHT, lqr_gain

ENV = "ioc_envs/LQR-v0"
KW = {"Q": ((2.0, 0.0), (0.0, 0.5)), "R": ((4.0,),)}


def test_expert_gain_solves_the_riccati_equations():
    A, B = np.array([[1.0, 1.0], [0.0, 1.0]]), np.array([[0.0], [1.0]])
    Q, R = np.diag([2.0, 0.5]), np.array([[4.0]])
    K = ioc_envs.expert(ENV, **KW).gain
    # independent check: iterate the Riccati difference equation to its fixed point
    P = Q.copy()
    for _ in range(2000):
        P = A.T @ P @ A - A.T @ P @ B @ np.linalg.solve(R + B.T @ P @ B, B.T @ P @ A) + Q
    np.testing.assert_allclose((B.T @ P @ B + R) @ K + B.T @ P @ A, 0, atol=1e-10)
    np.testing.assert_allclose(A.T @ P @ A - P + A.T @ P @ B @ K + Q, 0, atol=1e-9)
    assert np.abs(np.linalg.eigvals(A + B @ K)).max() < 1


def test_spec_family_truth_and_finite_horizon_agreement():
    spec, truth = ioc_envs.spec(ENV, **KW), ioc_envs.truth(ENV, **KW)
    assert spec.param_names == ("q1", "q2", "r1") and spec.normalization.fixed_parameter == "r1"
    assert {"linear-dynamics", "quadratic-cost", "stage-cost"} <= spec.properties
    np.testing.assert_allclose(truth["theta"], [0.5, 0.125, 1.0])  # trace(R) = 1
    np.testing.assert_allclose(truth["Q"], np.diag([0.5, 0.125]))
    assert spec.n_params == 3 and spec.condensed.n_g == 0
    full = ioc_envs.spec(ENV, structure="full", Q=((1.0, 0.2), (0.2, 1.0)))
    assert full.param_names == ("q11", "q12", "q22", "r11")
    assert full.lower_bounds()[1] == -np.inf
    # the LQR trajectory is (numerically) optimal for the spec's finite-horizon problem too
    x0 = np.array([1.0, -2.0])
    lqr, finite = ioc_envs.expert(ENV, **KW).plan(x0), spec.ocp.solve(truth["theta"], x0)
    assert np.linalg.norm(lqr.inputs - finite.inputs) / np.linalg.norm(lqr.inputs) < 1e-8
    assert lqr.backend == "lqr" and lqr.multipliers.shape == (0,)


def test_closed_loop_demonstrations():
    spec, K = ioc_envs.spec(ENV, **KW), ioc_envs.expert(ENV, **KW).gain
    clean = ioc_envs.demonstrations(ENV, 3, seed=4, rewards=True, **KW)
    noisy = ioc_envs.demonstrations(ENV, 200, seed=4, sigma_u=0.1, **KW)
    for d in clean:
        x, u = spec.states(d), spec.inputs(d)
        np.testing.assert_allclose(u, x[:-1] @ K.T, atol=1e-12)
        np.testing.assert_allclose(d.rews, -(2.0 * x[:-1, 0] ** 2 + 0.5 * x[:-1, 1] ** 2 + 4.0 * u[:, 0] ** 2))
    residual = np.concatenate([spec.inputs(d) - spec.states(d)[:-1] @ K.T for d in noisy])
    assert abs(residual.std() - 0.1) < 0.005 and abs(residual.mean()) < 0.005  # p(u | Kx, sigma^2)
    np.testing.assert_array_equal(spec.states(clean[0])[0], spec.states(noisy[0])[0])  # same z(0) per seed
    spec.unpack(noisy)  # states follow the dynamics


def test_env_step_reward_and_action_rule():
    env = gym.make(ENV, **KW)
    obs, _ = env.reset(seed=0, options={"initial_state": [1.0, 2.0]})
    np.testing.assert_array_equal(obs, [1.0, 2.0])
    obs, reward, terminated, truncated, _ = env.step(np.array([0.5]))
    np.testing.assert_allclose(obs, [3.0, 2.5])
    assert reward == pytest.approx(-(2.0 + 0.5 * 4.0 + 4.0 * 0.25)) and not terminated and not truncated
    with pytest.raises(DataError):
        env.step(np.array([np.nan]))
    with pytest.raises(DataError):
        env.reset(options={"initial_state": [1.0]})


@pytest.mark.parametrize("kwargs, match", [
    ({"Q": ((1.0, 0.5), (0.5, 1.0))}, "diagonal"),
    ({"R": ((0.0,),)}, "positive definite"),
    ({"Q": ((1.0, 0.0), (0.0, -1.0))}, "semi-definite"),
    ({"A": ((1.0, 0.0), (0.0, 2.0)), "B": ((1.0,), (0.0,))}, "stabilisable"),
    ({"B": ((1.0,),)}, "rows"),
    ({"structure": "banded"}, "structure"),
    ({"horizon": 0}, "horizon"),
])
def test_bad_configuration(kwargs, match):
    with pytest.raises(ConfigError, match=match):
        ioc_envs.spec(ENV, **kwargs)


def test_lqr_gain_rejects_unstabilisable_systems():
    with pytest.raises(ioc_envs.SolveError):
        lqr_gain(np.diag([1.0, 2.0]), np.array([[1.0], [0.0]]), np.eye(2), np.eye(1))


# ---------------------------------------------------------------------- misspecified demonstrator
def test_sparse_effort_demonstrator_is_no_linear_feedback():
    spec, p = ioc_envs.spec(ENV), ioc_envs.params(ENV)
    exact = ioc_envs.demonstrations(ENV, 3, seed=2)
    mis = ioc_envs.demonstrations(ENV, 3, seed=2, demonstrator="misspecified", rewards=True)

    def gain_residual(demos):   # relative residual of the best linear feedback u = K x
        x = np.vstack([spec.states(d)[:-1] for d in demos])
        u = np.vstack([spec.inputs(d) for d in demos])
        K = np.linalg.lstsq(x, u, rcond=None)[0]
        return np.linalg.norm(u - x @ K) / np.linalg.norm(u)

    assert gain_residual(exact) < 1e-12 and gain_residual(mis) > 3e-3
    def zeros(demos):   # inputs at a kink of ||u||_1: zero to round-off at a non-zero state
        return sum(int((np.abs(spec.inputs(d)[:, 0]) < 1e-12 * np.linalg.norm(spec.states(d)[:-1], axis=1)).sum())
                   for d in demos)

    assert zeros(mis) > 10 and zeros(exact) == 0   # a dead zone

    def costs(demo, rho):
        x, u = spec.states(demo)[:-1], spec.inputs(demo)
        return float((x ** 2).sum() + (u ** 2).sum() + rho * np.abs(u).sum())

    for e, m in zip(exact, mis):   # each is better at its own objective
        assert costs(e, 0.0) < costs(m, 0.0) and costs(m, EFFORT_WEIGHT) < costs(e, EFFORT_WEIGHT)
    np.testing.assert_allclose(-mis[0].rews, p.stage_costs(spec.states(mis[0]), spec.inputs(mis[0])))


def test_sparse_effort_demonstrations_follow_the_closed_loop_noise_model():
    spec = ioc_envs.spec(ENV)
    demonstrator = ioc_envs.params(ENV).misspecified_demonstrator()
    noisy = ioc_envs.demonstrations(ENV, 2, seed=6, sigma_u=0.1, demonstrator="misspecified")
    residual = np.concatenate([spec.inputs(d)[k] - demonstrator.policy(spec.states(d)[k])
                               for d in noisy for k in range(spec.horizon)])
    assert 0.08 < residual.std() < 0.12 and abs(residual.mean()) < 0.03   # u_k = pi(x_k) + eta_k
    spec.unpack(noisy)
