"""ConstrainedLQ-v0: expert optimality, independent solves, demonstrations, env rules."""

import casadi as ca
import cvxpy as cp
import gymnasium as gym
import numpy as np
import pytest

import ioc_envs
from ioc_envs import ConfigError, DataError
from ioc_envs.envs.constrained_lq import MPC_STEPS, RecedingHorizonDemonstrator

ENV = "ioc_envs/ConstrainedLQ-v0"
THETA = np.ones(4)
# mild and large initial states: the large ones saturate |u| <= 1 at the start
X0S = [np.array([0.5, -0.3]), np.array([1.5, 1.0]), np.array([4.0, 0.5]), np.array([-3.0, -2.5])]


def independent_linear_plan(x0, theta=THETA, n=10):
    """(P2-2) for (P2-18a) in multiple-shooting form with cvxpy/Clarabel (states as variables)."""
    A, B = np.array([[1.0, 1.0], [0.0, 1.0]]), np.array([0.0, 1.0])
    z, v = cp.Variable((n + 2, 2)), cp.Variable(n + 1)
    cons = [z[0] == x0, cp.abs(v) <= 1] + [z[k + 1] == A @ z[k] + B * v[k] for k in range(n + 1)]
    cost = (theta[0] * cp.sum_squares(z[: n + 1, 0]) + theta[1] * cp.sum_squares(z[: n + 1, 1])
            + theta[2] * cp.sum_squares(cp.diff(v)) + theta[3] * cp.sum_squares(v))
    cp.Problem(cp.Minimize(cost), cons).solve(solver=cp.CLARABEL, tol_gap_abs=1e-12, tol_gap_rel=1e-12,
                                              tol_feas=1e-12)
    return v.value


def independent_nonlinear_plan(x0, theta=THETA, n=10):
    """(P2-2) for (P2-18b) in multiple-shooting form with CasADi Opti/IPOPT."""
    opti = ca.Opti()
    z, v = opti.variable(2, n + 2), opti.variable(n + 1)
    opti.subject_to(z[:, 0] == x0)
    for k in range(n + 1):
        opti.subject_to(z[0, k + 1] == z[0, k] + (1 - v[k] ** 2) * z[1, k])
        opti.subject_to(z[1, k + 1] == z[1, k] + v[k])
    opti.subject_to(opti.bounded(-1, v, 1))
    opti.minimize(theta[0] * ca.sumsqr(z[0, : n + 1]) + theta[1] * ca.sumsqr(z[1, : n + 1])
                  + theta[2] * ca.sumsqr(v[1:] - v[:-1]) + theta[3] * ca.sumsqr(v))
    opti.solver("ipopt", {"print_time": False}, {"print_level": 0, "sb": "yes", "tol": 1e-12})
    return np.asarray(opti.solve().value(v)).ravel()


@pytest.mark.parametrize("system", ["linear", "nonlinear"])
@pytest.mark.parametrize("x0", X0S, ids=lambda x: str(x))
def test_expert_is_optimal_and_matches_independent_solve(system, x0):
    spec, expert = ioc_envs.spec(ENV, system=system), ioc_envs.expert(ENV, system=system)
    plan = expert.plan(x0)
    assert spec.ocp.kkt_residual(THETA, x0, plan.inputs) < 1e-8
    reference = (independent_linear_plan if system == "linear" else independent_nonlinear_plan)(x0)
    np.testing.assert_allclose(plan.inputs.ravel(), reference, atol=1e-6)
    assert np.abs(plan.inputs).max() <= 1.0
    np.testing.assert_allclose(plan.states, spec.rollout(x0, plan.inputs))


@pytest.mark.parametrize("system", ["linear", "nonlinear"])
def test_large_initial_states_saturate_exactly(system):
    plan = ioc_envs.expert(ENV, system=system).plan(X0S[2])
    on_bound = np.abs(plan.inputs.ravel()) == 1.0  # exactly, not 1 - 1e-9
    assert on_bound.any()
    assert (plan.multipliers > 0).sum() == on_bound.sum()


def test_kkt_residual_detects_a_suboptimal_plan():
    spec, expert = ioc_envs.spec(ENV), ioc_envs.expert(ENV)
    plan = expert.plan(X0S[1])
    assert spec.ocp.kkt_residual(THETA, X0S[1], plan.inputs + 1e-3) > 1e-4
    assert spec.ocp.kkt_residual(2 * THETA - np.r_[0, 0, 0, 1], X0S[1], plan.inputs) > 1e-4


@pytest.mark.parametrize("system", ["linear", "nonlinear"])
def test_rewards_sum_to_minus_objective(system):
    """Rewards are minus the stage costs of P2 §6.1 written out in numpy: theta1 z1^2 + theta2 z2^2
    + theta3 (v_k - v_{k-1})^2 (from k = 1 on) + theta4 v_k^2 for k = 0..N (z_{N+1} not penalised)."""
    spec, theta = ioc_envs.spec(ENV, system=system), np.array([2.0, 0.5, 3.0, 1.0])
    demo = ioc_envs.demonstrations(ENV, 1, seed=5, sigma_u=0.1, system=system, theta=tuple(theta), rewards=True)[0]
    states, inputs = spec.states(demo), spec.inputs(demo)
    z, v = states[:-1], inputs[:, 0]
    by_hand = theta[0] * z[:, 0] ** 2 + theta[1] * z[:, 1] ** 2 + theta[2] * np.diff(v, prepend=v[0]) ** 2 \
        + theta[3] * v ** 2
    np.testing.assert_allclose(demo.rews, -by_hand, rtol=1e-13)   # a few additions: round-off only
    phi = np.asarray(spec.condensed.phi(inputs.ravel(), states[0])).ravel()
    assert demo.rews.sum() == pytest.approx(-theta @ phi, rel=1e-12)


@pytest.mark.parametrize("system", ["linear", "nonlinear"])
def test_env_reproduces_expert_return(system):
    env = gym.make(ENV, system=system)
    obs, _ = env.reset(seed=11)
    plan = ioc_envs.expert(ENV, system=system).plan(obs[:2])
    total, steps, truncated = 0.0, 0, False
    while not truncated:
        obs, reward, terminated, truncated, info = env.step(plan.inputs[steps])
        total, steps = total + reward, steps + 1
        assert not terminated and not info["action_clipped"]
    assert steps == 11
    np.testing.assert_allclose(obs[:2], plan.states[-1], atol=1e-12)
    assert total == pytest.approx(-plan.cost, rel=1e-10)


@pytest.mark.parametrize("system", ["linear", "nonlinear"])
def test_stage_form_is_the_same_objective_on_random_data(system):
    """Lifted stage costs (z1^2, z2^2, s (v - p)^2, v^2) sum to theta^T phi of P2 §6.1, step by step."""
    spec, rng = ioc_envs.spec(ENV, system=system), np.random.default_rng(3)
    form, lifted = spec.stage_form, spec.lifted_spec
    assert "stage-cost" in lifted.properties and "stage-cost" not in spec.properties and lifted.n_x == 4
    assert ("linear-dynamics" in lifted.properties) == (system == "linear")
    for _ in range(5):
        theta = rng.uniform(0.0, 3.0, 4)
        x0, inputs = 2.0 * rng.standard_normal(2), 1.5 * rng.standard_normal((11, 1))   # bounds ignored
        states = spec.rollout(x0, inputs)
        z = form.lift_trajectory(states, inputs)
        np.testing.assert_array_equal(z[:, 2], np.r_[0.0, inputs[:, 0]])                # previous input
        np.testing.assert_array_equal(z[:, 3], np.r_[0.0, np.ones(11)])                  # increment indicator
        np.testing.assert_allclose(z, lifted.rollout(form.lift_state(x0), inputs), rtol=1e-13, atol=1e-13)
        stage = np.array([np.asarray(lifted.stage_features(z[k], inputs[k])).ravel() for k in range(11)])
        true_costs = ioc_envs.params(ENV, system=system, theta=theta).stage_costs(states, inputs)
        np.testing.assert_allclose(stage @ theta, true_costs, rtol=1e-12, atol=1e-12)
        phi = np.asarray(spec.condensed.phi(inputs.ravel(), x0)).ravel()
        phi_lifted = np.asarray(lifted.condensed.phi(inputs.ravel(), form.lift_state(x0))).ravel()
        np.testing.assert_allclose(phi_lifted, phi, rtol=1e-12)
        assert phi[2] > 0 and stage[0, 2] == 0.0          # the increment term exists, but not at k = 0


@pytest.mark.parametrize("system", ["linear", "nonlinear"])
def test_stage_form_plans_are_the_expert_plans(system):
    """The lifted problem from (z(0), 0, 0) has the expert's optimal inputs, saturated ones included."""
    spec = ioc_envs.spec(ENV, system=system)
    theta = (2.0, 0.5, 3.0, 1.0)
    expert = ioc_envs.expert(ENV, system=system, theta=theta)
    saturated = 0
    for x0 in X0S:
        plan = expert.plan(x0)
        lifted = spec.lifted_spec.ocp.solve(np.array(theta), spec.stage_form.lift_state(x0))
        np.testing.assert_allclose(lifted.inputs, plan.inputs, atol=1e-8)
        assert lifted.cost == pytest.approx(plan.cost, rel=1e-9)
        saturated += int(np.abs(plan.inputs).max() == 1.0)
    assert saturated >= 2


def test_noise_free_demonstrations_are_expert_plans():
    spec, expert = ioc_envs.spec(ENV), ioc_envs.expert(ENV)
    demos = ioc_envs.demonstrations(ENV, 3, seed=0)
    for demo in demos:
        states, inputs = spec.states(demo), spec.inputs(demo)
        assert demo.obs.shape == (12, 4) and demo.acts.shape == (11, 1)
        np.testing.assert_array_equal(inputs, expert.plan(states[0]).inputs)


def test_noise_model_p2_3():
    """x(0) = z(0) + sigma_0 eps, U = V + sigma_u eta, states propagated from x(0) with U."""
    spec = ioc_envs.spec(ENV)
    clean = ioc_envs.demonstrations(ENV, 400, seed=1)
    noisy = ioc_envs.demonstrations(ENV, 400, seed=1, sigma_u=0.05, sigma_x0=0.2)
    du = np.concatenate([spec.inputs(n) - spec.inputs(c) for n, c in zip(noisy, clean)])
    dx0 = np.array([spec.states(n)[0] - spec.states(c)[0] for n, c in zip(noisy, clean)])
    assert du.std() == pytest.approx(0.05, rel=0.05) and abs(du.mean()) < 0.005
    assert dx0.std(axis=0) == pytest.approx([0.2, 0.2], rel=0.1)
    for demo in noisy[:5]:
        np.testing.assert_allclose(spec.states(demo), spec.rollout(spec.states(demo)[0], spec.inputs(demo)))


def test_demonstrations_are_seeded():
    a = ioc_envs.demonstrations(ENV, 2, seed=7, sigma_u=0.1)
    b = ioc_envs.demonstrations(ENV, 2, seed=7, sigma_u=0.1)
    c = ioc_envs.demonstrations(ENV, 2, seed=8, sigma_u=0.1)
    np.testing.assert_array_equal(a[1].acts, b[1].acts)
    assert not np.array_equal(a[1].acts, c[1].acts)


def test_env_action_rule_clips_and_rejects_non_finite():
    env = gym.make(ENV).unwrapped
    env.reset(seed=0, options={"initial_state": [1.0, 0.0]})
    obs, _, _, _, info = env.step(np.array([7.0]))
    assert info["action_clipped"] and obs[2] == 1.0 and obs[1] == 1.0
    with pytest.raises(DataError):
        env.step(np.array([np.nan]))
    with pytest.raises(DataError):
        env.step(np.array([0.1, 0.2]))
    with pytest.raises(DataError):
        env.reset(options={"initial_state": [1.0]})


def test_env_truncates_at_horizon_and_hides_truth():
    env = gym.make(ENV, theta=(2.0, 1.0, 0.5, 1.0))
    _, info = env.reset(seed=0)
    for k in range(11):
        obs, _, terminated, truncated, info = env.step(np.zeros(1))
        assert truncated == (k == 10) and not terminated
        assert "theta" not in info
    assert obs[3] == 1.0


@pytest.mark.parametrize("kwargs", [{"system": "quadratic"}, {"theta": (1, 1, 1)}, {"theta": (1, 1, 1, 0)},
                                    {"theta": (1, -1, 1, 1)}, {"horizon": 0}, {"u_max": -1.0}, {"colour": 1}])
def test_bad_env_kwargs_are_rejected(kwargs):
    with pytest.raises(ConfigError):
        ioc_envs.spec(ENV, **kwargs)


def test_bad_demonstration_arguments():
    with pytest.raises(ConfigError):
        ioc_envs.demonstrations(ENV, 0, seed=0)
    with pytest.raises(ConfigError):
        ioc_envs.demonstrations(ENV, 2, seed=0, sigma_u=-0.1)
    with pytest.raises(ConfigError):
        ioc_envs.demonstrations(ENV, 2, seed=0, sigma_x0=float("nan"))
    with pytest.raises(ioc_envs.UnknownNameError):
        ioc_envs.demonstrations("ioc_envs/Nope-v0", 2, seed=0)


# ---------------------------------------------------------------------- misspecified demonstrator
@pytest.mark.parametrize("system", ["linear", "nonlinear"])
def test_receding_horizon_demonstrator_replans_a_short_window(system):
    p = ioc_envs.params(ENV, system=system)
    x0 = X0S[2]                                              # saturates |u| <= 1 at the start
    mpc, expert = p.misspecified_demonstrator().record(x0), p.expert().plan(x0)
    assert p.misspecified_demonstrator().steps == MPC_STEPS == 4
    window = ioc_envs.spec(ENV, system=system, horizon=MPC_STEPS - 1)   # N = 3: four inputs
    np.testing.assert_allclose(mpc.inputs[0], window.ocp.solve(THETA, x0).inputs[0], atol=1e-10)
    np.testing.assert_allclose(mpc.states, p.spec().rollout(x0, mpc.inputs), atol=1e-12)
    assert np.abs(mpc.inputs).max() <= 1.0 + 1e-12 and np.isclose(np.abs(mpc.inputs).max(), 1.0)
    # the closed loop rebuilt by a separate script: the module docstring's rule, solved with Opti/IPOPT
    np.testing.assert_allclose(mpc.inputs.ravel(), independent_mpc(system, x0), atol=1e-6)
    distance = np.linalg.norm(mpc.inputs - expert.inputs) / np.linalg.norm(expert.inputs)
    assert 0.01 < distance < 0.3
    # not a plan of (P2-2): the KKT conditions fail for the true theta, exactly where the expert's hold
    assert p.spec().ocp.kkt_residual(THETA, x0, mpc.inputs) > 1e-3
    assert p.spec().ocp.kkt_residual(THETA, x0, expert.inputs) < 1e-8


def independent_mpc(system, x0, theta=THETA, steps=MPC_STEPS, n_inputs=11):
    """The receding-horizon human written again: at step k plan h = min(steps, 11 - k) inputs from
    (x_k, u_{k-1}) for theta1 z1^2 + theta2 z2^2 + theta3 (v - v_prev)^2 + theta4 v^2 over the window's
    first h states (the increment to u_{k-1} counted from k = 1 on), |v| <= 1, apply the first input."""
    def step(z, v):
        return (z[0] + (1 - v ** 2) * z[1] if system == "nonlinear" else z[0] + z[1], z[1] + v)

    x, u_prev, inputs = np.asarray(x0, dtype=float), None, []
    for k in range(n_inputs):
        h = min(steps, n_inputs - k)
        opti = ca.Opti()
        v = opti.variable(h)
        z, cost = (x[0], x[1]), 0
        for j in range(h):
            cost += theta[0] * z[0] ** 2 + theta[1] * z[1] ** 2 + theta[3] * v[j] ** 2
            previous = v[j - 1] if j > 0 else u_prev
            if previous is not None:
                cost += theta[2] * (v[j] - previous) ** 2
            z = step(z, v[j])
        opti.subject_to(opti.bounded(-1, v, 1))
        opti.minimize(cost)
        opti.solver("ipopt", {"print_time": False}, {"print_level": 0, "sb": "yes", "tol": 1e-12})
        u_prev = float(np.atleast_1d(opti.solve().value(v))[0])
        inputs.append(u_prev)
        x = np.array(step(x, u_prev), dtype=float)
    return np.array(inputs)


@pytest.mark.parametrize("system", ["linear", "nonlinear"])
def test_receding_horizon_over_the_whole_task_is_the_expert(system):
    """Bellman: re-planning the remaining problem at every step reproduces the optimal plan."""
    p = ioc_envs.params(ENV, system=system)
    for x0 in X0S[1:3]:
        whole = RecedingHorizonDemonstrator(p, p.spec().horizon).record(x0)
        np.testing.assert_allclose(whole.inputs, p.expert().plan(x0).inputs, atol=1e-7)


def test_receding_horizon_needs_a_look_ahead_of_two():
    with pytest.raises(ConfigError, match=">= 2"):
        RecedingHorizonDemonstrator(ioc_envs.params(ENV), 1)
