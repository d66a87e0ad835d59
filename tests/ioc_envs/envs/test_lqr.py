"""LQR-v0: the Riccati expert, closed-loop demonstrations, the Q/R family, env rules."""

import cvxpy as cp
import gymnasium as gym
import numpy as np
import pytest
import scipy.linalg

import ioc_envs
from ioc_envs import ConfigError, DataError
from ioc_envs.envs.lqr import ACTION_LIMIT, EFFORT_WEIGHT, lqr_gain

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
    # the spec's finite-horizon problem (40 inputs, no terminal cost) against its closed form, the
    # backward Riccati recursion P_40 = 0 written here; the LQR rollout against scipy's DARE gain
    A, B, Q, R = np.array([[1.0, 1.0], [0.0, 1.0]]), np.array([[0.0], [1.0]]), truth["Q"], truth["R"]
    x0 = np.array([1.0, -2.0])
    P, gains = np.zeros((2, 2)), []
    for _ in range(spec.horizon):
        K = -np.linalg.solve(R + B.T @ P @ B, B.T @ P @ A)
        P = Q + A.T @ P @ (A + B @ K)
        gains.insert(0, K)
    K_dare = -np.linalg.solve(R + B.T @ scipy.linalg.solve_discrete_are(A, B, Q, R) @ B,
                              B.T @ scipy.linalg.solve_discrete_are(A, B, Q, R) @ A)
    x, xl, finite_ref, lqr_ref = x0.copy(), x0.copy(), [], []
    for K in gains:
        finite_ref.append(K @ x)
        lqr_ref.append(K_dare @ xl)
        x, xl = A @ x + B @ finite_ref[-1], A @ xl + B @ lqr_ref[-1]
    lqr, finite = ioc_envs.expert(ENV, **KW).plan(x0), spec.ocp.solve(truth["theta"], x0)
    scale = np.abs(lqr_ref).max()    # both are a few dozen flops per step: round-off ~ 1e-14 of the inputs
    np.testing.assert_allclose(finite.inputs, finite_ref, atol=1e-10 * scale)
    np.testing.assert_allclose(lqr.inputs, lqr_ref, atol=1e-10 * scale)
    # and the two agree closely (the finite-horizon gains converge to the DARE gain backwards in time)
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


def test_action_box_is_finite_wide_and_no_constraint():
    env = gym.make(ENV)
    assert np.isfinite(env.action_space.low).all() and np.isfinite(env.action_space.high).all()
    np.testing.assert_array_equal(env.action_space.high, [ACTION_LIMIT])
    assert ioc_envs.spec(ENV).input_bounds is None          # the problem stays unconstrained
    # wide: the expert's inputs stay far inside the box, also from x(0) far out in N(0, I)'s tail
    K, _ = lqr_gain(*ioc_envs.params(ENV).matrices())
    demos = ioc_envs.demonstrations(ENV, 200, seed=0, sigma_u=0.1, sigma_x0=1.0)
    largest = max(np.abs(ioc_envs.spec(ENV).inputs(d)).max() for d in demos)
    assert largest < 1e-2 * ACTION_LIMIT and np.abs(K @ [10.0, 10.0]).max() < 0.1 * ACTION_LIMIT
    # beyond the box the env clips, as every env does
    env.reset(seed=0, options={"initial_state": [0.0, 0.0]})
    obs, reward, _, _, info = env.step(np.array([3 * ACTION_LIMIT]))
    assert info["action_clipped"] and info["action"][0] == ACTION_LIMIT and obs[1] == ACTION_LIMIT
    assert reward == -ACTION_LIMIT ** 2 and not env.unwrapped.action_bounds_constrain
    # ... (the evaluation counts no violated constraint there: tests/eval/test_metrics.py)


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
class IndependentSparseEffort:
    """The sparse-effort human written again: from x, minimise sum_{j < 80} x_j'x_j + u_j^2 + rho |u_j|
    (Q = I, R = 1 of the default env, no terminal cost) subject to the double integrator, and return u_0.

    Condensed by hand (x_j = Phi_j x + Gamma_j u), the window is the lasso 1/2 u'Hu + f'u + rho ||u||_1.
    cvxpy/Clarabel finds its sign pattern; the exact minimiser for that pattern then solves
    H_FF u_F = -(f_F + rho sign(u_F)) on the non-zero inputs F, and the subgradient condition
    |H_ZF u_F + f_Z| <= rho on the zero ones certifies it (the KKT conditions of the lasso), so the
    reference is exact to round-off, not to an interior-point tolerance.
    """

    def __init__(self, window=80):
        A, B = np.array([[1.0, 1.0], [0.0, 1.0]]), np.array([[0.0], [1.0]])
        powers = [np.linalg.matrix_power(A, j) for j in range(window)]
        self.Phi = np.vstack(powers)                                        # (2 window, 2)
        self.Gamma = np.zeros((2 * window, window))
        for j in range(1, window):
            for i in range(j):
                self.Gamma[2 * j:2 * j + 2, i] = (powers[j - 1 - i] @ B)[:, 0]
        self.H = 2 * (self.Gamma.T @ self.Gamma + np.eye(window))

    def __call__(self, x):
        f = 2 * self.Gamma.T @ self.Phi @ np.asarray(x, dtype=float)
        u = cp.Variable(len(f))
        cp.Problem(cp.Minimize(0.5 * cp.quad_form(u, cp.psd_wrap(self.H)) + f @ u + EFFORT_WEIGHT * cp.norm1(u))).solve(
            solver=cp.CLARABEL)
        signs = np.where(np.abs(u.value) < 1e-6, 0.0, np.sign(u.value))
        for _ in range(100):          # active-set iterations from Clarabel's sign pattern to an exact one
            free = signs != 0
            exact = np.zeros(len(f))
            exact[free] = np.linalg.solve(self.H[np.ix_(free, free)], -(f[free] + EFFORT_WEIGHT * signs[free]))
            slope = self.H @ exact + f
            flipped = free & (np.sign(exact) != signs)
            violated = ~free & (np.abs(slope) > EFFORT_WEIGHT * (1 + 1e-9))
            if not flipped.any() and not violated.any():
                return exact[0]       # KKT of the lasso hold: sign conditions on F, |slope| <= rho on Z
            signs[flipped] = 0.0
            signs[violated] = -np.sign(slope[violated])
        raise AssertionError("no exact sign pattern found")


def law_along(demos):
    """Recorded inputs, the independent law at the recorded states, and whether the demonstrator's
    own window at that state is certified optimal (its plan status), for every step of ``demos``."""
    spec, planner = ioc_envs.spec(ENV), ioc_envs.params(ENV).misspecified_demonstrator().planner
    reference, window = IndependentSparseEffort(), 2 * spec.horizon
    states = np.vstack([spec.states(d)[:-1] for d in demos])
    recorded = np.concatenate([spec.inputs(d)[:, 0] for d in demos])
    law = np.array([reference(x) for x in states])
    certified = np.array([planner.ocp.solver(window).solve(np.array([1.0, EFFORT_WEIGHT]), x).status == "optimal"
                          for x in states])
    return recorded, law, certified


@pytest.fixture(scope="module")
def sparse_effort():
    """Three exact and three misspecified demonstrations (same draws) and the law along the latter."""
    exact = ioc_envs.demonstrations(ENV, 3, seed=2)
    mis = ioc_envs.demonstrations(ENV, 3, seed=2, demonstrator="misspecified", rewards=True)
    return exact, mis, law_along(mis)


@pytest.mark.xfail(strict=True, reason=(
    "SparseEffortDemonstrator: windows that end 'optimal_inaccurate' (small states, |x| < 0.01, "
    "e.g. demonstrations(LQR-v0, 3, seed=2, demonstrator='misspecified')[2] at k = 8..12) are off the "
    "exact lasso minimiser by up to 8e-7 in u (1e-5 relative cost), not 'accurate to IPOPT's tolerance, "
    "1e-10' as SparseEffortDemonstrator.record documents; kinks come out as 1e-10..4e-9, not 0"))
def test_sparse_effort_windows_are_accurate_where_not_certified(sparse_effort):
    recorded, law, certified = sparse_effort[2]
    assert (~certified).any()
    np.testing.assert_allclose(recorded[~certified], law[~certified], atol=1e-9)


def test_sparse_effort_demonstrator_is_no_linear_feedback(sparse_effort):
    spec, p = ioc_envs.spec(ENV), ioc_envs.params(ENV)
    exact, mis, (recorded, law, certified) = sparse_effort
    # the recorded closed loop is the stated receding-horizon law, solved independently, at every
    # window the planner certifies ("optimal"; the others: the xfail test below)
    assert certified.sum() > len(certified) / 2
    np.testing.assert_allclose(recorded[certified], law[certified], atol=1e-9)   # IPOPT's tol (1e-10), margin

    def gain_residual(demos):   # relative residual of the best linear feedback u = K x
        x = np.vstack([spec.states(d)[:-1] for d in demos])
        u = np.vstack([spec.inputs(d) for d in demos])
        K = np.linalg.lstsq(x, u, rcond=None)[0]
        return np.linalg.norm(u - x @ K) / np.linalg.norm(u)

    # a linear feedback reproduces the LQR inputs to round-off, the sparse-effort ones by far not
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
    """u_k = pi(x_k) + eta_k with eta ~ N(0, 0.1^2), pi the independently solved law above.  With
    n = 200 draws the sample std has a standard error of 0.1 / sqrt(2 n) = 0.005 and the mean one of
    0.1 / sqrt(n) = 0.007: the bounds below are 4 standard errors (seeded, so deterministic)."""
    spec = ioc_envs.spec(ENV)
    reference = IndependentSparseEffort()
    noisy = ioc_envs.demonstrations(ENV, 5, seed=6, sigma_u=0.1, demonstrator="misspecified")
    residual = np.concatenate([spec.inputs(d)[k] - reference(spec.states(d)[k])
                               for d in noisy for k in range(spec.horizon)])
    assert residual.shape == (200,)
    assert 0.08 < residual.std() < 0.12 and abs(residual.mean()) < 0.03
    spec.unpack(noisy)
