"""Pendulum-v0: the infinite-horizon expert (optimality, horizon convergence), data, env rules."""

import casadi as ca
import gymnasium as gym
import numpy as np
import pytest

import ioc_envs
from ioc_envs import ConfigError, DataError
from ioc_envs.core.shooting import kkt_residual
from ioc_envs.envs.pendulum import TORQUE_CHANGE_WEIGHT, PendulumParams, stage_cost
from ioc_envs.segments import segment, segments

ENV = "ioc_envs/Pendulum-v0"
SMOOTH = {"Q": ((1.0, 0.0), (0.0, 1.0)), "r": 0.0}       # Figure P1-1
X0 = np.array([1.65, 0.0])


@pytest.fixture(scope="module")
def default_plan():
    """The expert's full 6500-step solve (5 s record + 60 s tail) for Q = 10 I, r = 1."""
    p = ioc_envs.params(ENV)
    solver = p.true_spec().ocp.solver(500 + 6000)
    return p, solver.solve(p.true_theta(), X0)


#: an interior-point reference is accurate to about IPOPT's tol (1e-10) times the problem's
#: sensitivity; 1e-6 Nm (2e-7 of the 5 Nm bound) leaves two orders of margin for that
REFERENCE_ATOL = 1e-6


def independent_swing(n_steps, Q, r, w=0.0, x0=X0, u_max=5.0):
    """P1 §3 written again (not the code under test): the Euler pendulum (T_s = 0.01 s, g/l = 9.81,
    m l^2 = 1) in multiple-shooting form, |u| as the epigraph u = p - m with p, m >= 0 and
    sum_k x_k'Qx_k + r|u_k| + u_k^2 (+ w (u_k - u_{k-1})^2 with u_{-1} = 0) over ``n_steps``
    inputs, no terminal cost, solved by CasADi Opti/IPOPT."""
    opti = ca.Opti()
    x, p, m = opti.variable(2, n_steps + 1), opti.variable(n_steps), opti.variable(n_steps)
    u = p - m
    opti.subject_to(x[:, 0] == x0)
    opti.subject_to(x[0, 1:] == x[0, :-1] + 0.01 * x[1, :-1])
    opti.subject_to(x[1, 1:] == x[1, :-1] - 0.01 * 9.81 * ca.sin(x[0, :-1]) + 0.01 * u.T)
    opti.subject_to(opti.bounded(0, p, u_max))
    opti.subject_to(opti.bounded(0, m, u_max))
    opti.subject_to(opti.bounded(-u_max, u, u_max))
    z = x[:, :-1]
    cost = (Q[0][0] * ca.sumsqr(z[0, :]) + 2 * Q[0][1] * ca.dot(z[0, :], z[1, :]) + Q[1][1] * ca.sumsqr(z[1, :])
            + r * ca.sum1(p + m) + ca.sumsqr(u))
    if w:
        with_rest = ca.vertcat(0, u)
        cost += w * ca.sumsqr(with_rest[1:] - with_rest[:-1])
    opti.minimize(cost)
    opti.solver("ipopt", {"print_time": False}, {"print_level": 0, "sb": "yes", "tol": 1e-10, "max_iter": 1000})
    return np.asarray(opti.solve().value(u)).ravel()


@pytest.fixture(scope="module")
def reference_plan():
    """The default expert's 6500-step problem solved independently."""
    return independent_swing(6500, 10 * np.eye(2), 1.0)


def test_spec_is_the_family_without_truth_or_bounds():
    spec = ioc_envs.spec(ENV)
    assert spec.param_names == ("Q11", "Q12", "Q22", "r", "R")
    assert spec.normalization.fixed_parameter == "R" and spec.input_bounds is None
    assert spec.psd_blocks == (("Q", (("Q11", "Q12"), ("Q12", "Q22"))),)
    assert ioc_envs.spec(ENV, **SMOOTH) is spec          # the truth does not change the family
    assert spec.env_id == ENV and not {"Q", "r", "u_max"} & set(dict(spec.env_kwargs))
    known = ioc_envs.spec(ENV, known_constraints=True)
    np.testing.assert_array_equal(known.input_bounds[1], [5.0])
    truth = ioc_envs.truth(ENV)
    np.testing.assert_array_equal(truth["theta"], [10, 0, 10, 1, 1])
    assert [c.label for c in ioc_envs.params(ENV).constraints_to_identify()] == ["u0 <= 5", "u0 >= -5"]
    assert "constraints" not in truth


def test_dynamics_and_features_are_p1_section_3():
    spec = ioc_envs.spec(ENV)
    x, u = np.array([0.3, -1.2]), np.array([2.0])
    np.testing.assert_allclose(spec.step(x, u), [0.3 + 0.01 * -1.2, -1.2 - 0.01 * 9.81 * np.sin(0.3) + 0.01 * 2.0])
    theta = ioc_envs.truth(ENV)["theta"]
    from ioc_envs.core.shooting import total_features
    states, inputs = np.array([x, spec.step(x, u)]), u[None, :]
    # x'Qx + r|u| + u^2 with Q = 10 I, r = 1 (P1 §3), by hand: 10 (0.09 + 1.44) + 2 + 4
    assert theta @ total_features(spec, states, inputs) == pytest.approx(21.3, rel=1e-14)
    assert float(stage_cost(10 * np.eye(2), 1.0, x[None, :], u[None, :])[0]) == pytest.approx(21.3, rel=1e-14)


def test_expert_is_kkt_optimal_with_exact_bound_and_kinks(default_plan, reference_plan):
    p, plan = default_plan
    u = plan.inputs[:, 0]
    assert plan.status == "optimal" and np.abs(u).max() <= 5.0
    # the same problem solved by an independent formulation and solver
    np.testing.assert_allclose(u, reference_plan, atol=REFERENCE_ATOL)
    saturated = np.flatnonzero(u == 5.0)                 # exactly on the bound, not 5 - 1e-9
    np.testing.assert_array_equal(saturated, np.flatnonzero(reference_plan > 5.0 - REFERENCE_ATOL))
    assert saturated[-1] == 96                            # u <= 5 active until 0.96 s (P1 §3.2, "t_i < 0.96 s")
    assert (u > -5.0).all()                                # the lower bound is never active
    # the dead zone of r|u|: exact zeros where the reference is zero to its accuracy (and nowhere else)
    np.testing.assert_array_equal(np.abs(u) < 1e-12, np.abs(reference_plan) < REFERENCE_ATOL)
    assert (np.abs(u) < 1e-12).any()
    theta = p.true_theta()
    residual = kkt_residual(p.true_spec(), theta, X0, plan.inputs)
    assert residual < 1e-8
    # the certificate detects a perturbed plan and wrong parameters
    assert kkt_residual(p.true_spec(), theta, X0, plan.inputs + 1e-4) > 1e-5
    assert kkt_residual(p.true_spec(), theta * np.r_[1, 1, 1.2, 1, 1], X0, plan.inputs) > 1e-3


def test_smooth_expert_is_kkt_optimal():
    p = ioc_envs.params(ENV, **SMOOTH)
    plan = p.true_spec().ocp.solver(500 + 6000).solve(p.true_theta(), X0)
    assert kkt_residual(p.true_spec(), p.true_theta(), X0, plan.inputs) < 1e-8
    assert np.abs(plan.inputs).max() < 5.0                 # Figure P1-1: unconstrained


def test_horizon_convergence_smooth_case():
    """Doubling the tail from 30 s to 60 s leaves the recorded 5 s window unchanged."""
    plans = []
    for tail in (30.0, 60.0):
        p = ioc_envs.params(ENV, tail_seconds=tail, demo_seconds=5.0, **SMOOTH)
        plans.append(p.expert().record(X0))
    assert plans[0].inputs.shape == (500, 1)
    np.testing.assert_allclose(plans[0].inputs, plans[1].inputs, atol=1e-9)
    np.testing.assert_allclose(plans[0].states, plans[1].states, atol=1e-9)


@pytest.mark.slow
def test_horizon_convergence_l1_case(default_plan):
    """With r|u| the window converges slowly (the dead zone near rest): tails 30/60/120 s."""
    p, plan = default_plan
    windows = [plan.inputs[:500]]
    for tail in (12000, 3000):
        windows.append(p.true_spec().ocp.solver(500 + tail).solve(p.true_theta(), X0).inputs[:500])
    changes = [np.abs(windows[0] - windows[1]).max(), np.abs(windows[0] - windows[2]).max()]
    assert changes[0] < 1e-4 < changes[1]                 # 60 -> 120 s: < 1e-4 Nm; 30 -> 60 s larger


def test_long_records_are_stitched_consistently(default_plan):
    """Stitched windows (chunk 250 + tail) agree with the single solve on the recorded 5 s."""
    p, plan = default_plan
    stitched = p.true_spec().ocp.trajectory(p.true_theta(), X0, 500, chunk=250)
    np.testing.assert_allclose(stitched.inputs, plan.inputs[:500], atol=1e-3)
    np.testing.assert_allclose(stitched.states, p.spec().rollout(X0, stitched.inputs), atol=1e-12)


def test_demonstrations_record_the_expert_and_follow_the_noise_model(default_plan):
    p, plan = default_plan
    spec = ioc_envs.spec(ENV)
    demo = ioc_envs.demonstrations(ENV, 1, seed=0, demo_seconds=5.0, rewards=True)[0]
    assert demo.obs.shape == (501, 2) and demo.acts.shape == (500, 1)
    np.testing.assert_allclose(spec.inputs(demo), plan.inputs[:500], atol=1e-10)
    np.testing.assert_allclose(demo.rews, -stage_cost(10 * np.eye(2), 1.0, spec.states(demo)[:-1], spec.inputs(demo)))
    noisy = ioc_envs.demonstrations(ENV, 2, seed=3, sigma_u=0.05, sigma_x0=0.1, initial_spread=0.2)
    again = ioc_envs.demonstrations(ENV, 2, seed=3, sigma_u=0.05, sigma_x0=0.1, initial_spread=0.2)
    np.testing.assert_array_equal(noisy[1].obs, again[1].obs)
    assert not np.array_equal(noisy[0].obs[0], noisy[1].obs[0])
    for d in noisy:   # recorded states follow the dynamics from the recorded x(0) (P2-3)
        np.testing.assert_allclose(spec.states(d), spec.rollout(spec.states(d)[0], spec.inputs(d)), atol=1e-12)


def test_segments_cut_demonstrations(default_plan):
    spec = ioc_envs.spec(ENV)
    demo = ioc_envs.demonstrations(ENV, 1, seed=0, demo_seconds=5.0, rewards=True)[0]
    pieces = segments(spec, demo, duration=2.0, starts=[0.0, 0.5, 3.0])
    assert [len(s.acts) for s in pieces] == [200, 200, 200]
    np.testing.assert_array_equal(pieces[1].obs, demo.obs[50:251])
    np.testing.assert_array_equal(pieces[1].rews, demo.rews[50:250])
    with pytest.raises(DataError, match="not inside"):
        segment(spec, demo, 400, 200)
    with pytest.raises(DataError, match="not inside"):
        segment(spec, demo, 0, 0)


def test_env_replays_the_expert_and_clips():
    env = gym.make(ENV)
    obs, _ = env.reset(seed=0)
    np.testing.assert_array_equal(obs, X0)
    plan = ioc_envs.expert(ENV).plan(obs)
    assert plan.inputs.shape == (200, 1)
    total, truncated, k = 0.0, False, 0
    while not truncated:
        obs, reward, terminated, truncated, info = env.step(plan.inputs[k])
        total, k = total + reward, k + 1
        assert not terminated and not info["action_clipped"]
    assert k == 200
    np.testing.assert_allclose(obs, plan.states[-1], atol=1e-12)
    assert total == pytest.approx(-plan.cost, rel=1e-10)
    env.reset(options={"initial_state": [0.1, 0.0]})
    _, _, _, _, info = env.step(np.array([7.0]))
    assert info["action_clipped"]
    with pytest.raises(DataError):
        env.step(np.array([np.nan]))


def test_expert_acts_as_a_time_invariant_feedback_law():
    p = ioc_envs.params(ENV, **SMOOTH)
    expert = p.expert()
    plan = expert.plan(X0)
    np.testing.assert_array_equal(expert.act(X0), plan.inputs[0])
    np.testing.assert_allclose(expert.act(plan.states[60]), plan.inputs[60], atol=1e-8)   # Bellman
    with pytest.raises(DataError):
        expert.act([0.1, 0.2, 0.3])


@pytest.mark.parametrize("kwargs", [{"Q": ((1, 2), (2, 1))}, {"Q": ((1, 0), (1, 1))}, {"r": -1.0},
                                    {"initial_state": (0.0,)}, {"tail_seconds": 0.0}, {"horizon": 0},
                                    {"known_constraints": "yes"}, {"mass": float("nan")}])
def test_bad_parameters_raise_config_errors(kwargs):
    with pytest.raises(ConfigError):
        PendulumParams.from_kwargs(**kwargs)
    with pytest.raises(ConfigError):
        PendulumParams.from_kwargs(damping=1.0)


def torque_costs(states, inputs, w):
    """sum x'(10 I)x + |u| + u^2 + w (u_k - u_{k-1})^2 (u_{-1} = 0) in numpy, for the check below."""
    u = inputs[:, 0]
    return float(10 * np.sum(states[: len(u)] ** 2) + np.sum(np.abs(u) + u ** 2) + w * np.sum(np.diff(u, prepend=0.0) ** 2))


def test_torque_change_demonstrator_smooths_the_torque_within_the_bound():
    """The misspecified demonstrator is the optimum of its stated objective (P1 §3 cost plus
    w (u_k - u_{k-1})^2, same Euler model and bound) over its 200 + 6000-step window, checked by an
    independent solve; each of the two plans is the better one for its own objective."""
    spec, p = ioc_envs.spec(ENV), ioc_envs.params(ENV)
    exact = ioc_envs.demonstrations(ENV, 1, seed=0)[0]
    mis = ioc_envs.demonstrations(ENV, 1, seed=0, demonstrator="misspecified", rewards=True)[0]
    u, v = spec.inputs(mis)[:, 0], spec.inputs(exact)[:, 0]
    np.testing.assert_array_equal(spec.states(mis)[0], X0)
    window = p.record_steps() + round(p.tail_seconds / p.dt)
    reference = independent_swing(window, 10 * np.eye(2), 1.0, w=TORQUE_CHANGE_WEIGHT)
    np.testing.assert_allclose(u, reference[: len(u)], atol=REFERENCE_ATOL)
    assert u.max() <= 5.0 + 1e-9 and u.min() > -5.0
    saturated = np.flatnonzero(np.isclose(u, 5.0, rtol=0, atol=1e-9))
    np.testing.assert_array_equal(saturated, np.flatnonzero(reference[: len(u)] > 5.0 - REFERENCE_ATOL))
    assert len(saturated) > 0      # the upper bound stays active: the constraint remains identifiable
    # the demonstrations differ by far more than the solvers' accuracy (not an "inverse crime")
    assert np.abs(u - v).max() > 1e3 * REFERENCE_ATOL
    # revealed preference on the full windows, costs in numpy: J(v) <= J(u) and J_w(u) <= J_w(v); so
    # the demonstrator's torque changes sum to less than the expert's (w (u_k - u_{k-1})^2 is its cost)
    full_exact = p.true_spec().ocp.solver(window).solve(p.true_theta(), X0)
    planner = p.misspecified_demonstrator().expert.problem          # (P1-2) on the state (x, u_prev)
    full_mis = planner.ocp.solver(window).solve(np.r_[p.true_theta(), TORQUE_CHANGE_WEIGHT], np.r_[X0, 0.0])
    mis_states = full_mis.states[:, :2]
    tol = 1e-9 * torque_costs(full_exact.states, full_exact.inputs, TORQUE_CHANGE_WEIGHT)   # round-off of the sums
    assert torque_costs(full_exact.states, full_exact.inputs, 0.0) <= torque_costs(mis_states, full_mis.inputs, 0.0) + tol
    assert (torque_costs(mis_states, full_mis.inputs, TORQUE_CHANGE_WEIGHT)
            <= torque_costs(full_exact.states, full_exact.inputs, TORQUE_CHANGE_WEIGHT) + tol)
    du, dv = np.diff(full_mis.inputs[:, 0], prepend=0.0), np.diff(full_exact.inputs[:, 0], prepend=0.0)
    assert np.sum(du ** 2) < np.sum(dv ** 2)
    np.testing.assert_allclose(mis.rews, -stage_cost(10 * np.eye(2), 1.0, spec.states(mis)[:-1], spec.inputs(mis)))
    spec.unpack([mis])   # recorded on the Euler model, as the spec says
    assert TORQUE_CHANGE_WEIGHT == 10.0


# ---------------------------------------------------------------------- long records (issue 11, item 9)
def independent_lq_gain(Q, dt=0.01, g=9.81):
    """The LQ gain of the Euler pendulum linearised at rest, by Riccati value iteration in numpy."""
    A, B, R = np.array([[1.0, dt], [-dt * g, 1.0]]), np.array([[0.0], [dt]]), np.array([[1.0]])
    P = np.array(Q, dtype=float)
    for _ in range(200_000):
        K = -np.linalg.solve(R + B.T @ P @ B, B.T @ P @ A)
        new = Q + A.T @ P @ (A + B @ K)
        if np.abs(new - P).max() <= 1e-13 * np.abs(P).max():
            return K
        P = new
    raise AssertionError("Riccati iteration did not converge")


def euler_residual(states, inputs, dt=0.01, g=9.81):
    """|x_{k+1} - f(x_k, u_k)| of the Euler pendulum relative to the size of the step's terms."""
    x1, x2, u = states[:-1, 0], states[:-1, 1], inputs[:, 0]
    pred = np.column_stack([x1 + dt * x2, x2 - dt * g * np.sin(x1) + dt * u])
    scale = np.abs(states[:-1]).max(axis=1) + np.abs(u)
    return (np.abs(pred - states[1:]).max(axis=1) / scale).max()


@pytest.mark.parametrize("seconds", [60.0, pytest.param(1000.0, marks=pytest.mark.slow)])
def test_long_smooth_demonstration_decays_exactly(seconds):
    """Q = I, r = 0 (Figure P1-1 quotes t_e = 1000 s): the optimal state decays exponentially for
    ever.  The windows' solver stopped controlling at a state of 1e-13 (inputs 1e-20, later 1e-136)
    and the open-loop replay drifted to |x| = 3e3 at 1000 s; the expert must follow the optimal law,
    here the LQ gain of the linearisation once the state is small (computed independently)."""
    spec = ioc_envs.spec(ENV)
    demo = ioc_envs.demonstrations(ENV, 1, seed=0, demo_seconds=seconds, **SMOOTH)[0]
    states, inputs = spec.states(demo), spec.inputs(demo)
    assert len(inputs) == round(seconds / 0.01) and euler_residual(states, inputs) < 1e-13
    K = independent_lq_gain(np.eye(2))
    size = np.abs(states[:-1]).max(axis=1)
    small = size < 1e-6
    assert small[-1] and small.sum() > 0.5 * len(small)
    # along the small states: u = K x to round-off relative to the state
    assert (np.abs(inputs[small, 0] - states[:-1][small] @ K[0]) / size[small]).max() < 1e-8
    # and the decay never stops: every 10 s the state shrinks by more than 10 orders... of e
    peaks = size[: len(size) // 1000 * 1000].reshape(-1, 1000).max(axis=1)
    assert np.all(peaks[1:] < 1e-2 * peaks[:-1] + 1e-300)
