"""The remaining problem from step k and the exact expert as a feedback law (Expert.act)."""

import casadi as ca
import cvxpy as cp
import numpy as np
import pytest

import ioc_envs
from ioc_envs import DataError, Expert, Normalization, ProblemSpec
from ioc_envs.core.tail import tail_problem

ENV = "ioc_envs/ConstrainedLQ-v0"
X0S = [np.array([0.5, -0.3]), np.array([4.0, 0.5]), np.array([-3.0, -2.5])]  # the last two saturate


def acts_along_plan(expert, x0):
    """Expert.act at every observation of its own optimal trajectory from x0."""
    spec, plan = expert.problem, expert.plan(x0)
    obs = spec.observe(plan.states, plan.inputs)[:-1]
    return plan, np.array([expert.act(o) for o in obs])


@pytest.mark.parametrize("system", ["linear", "nonlinear"])
@pytest.mark.parametrize("x0", X0S)
def test_feedback_expert_reproduces_the_plan_from_k0(system, x0):
    """Bellman's principle: the optimal continuation from (x_k, u_{k-1}) is the plan's tail."""
    expert = ioc_envs.expert(ENV, system=system, theta=(2.0, 0.5, 3.0, 1.0))
    plan, acts = acts_along_plan(expert, x0)
    np.testing.assert_allclose(acts, plan.inputs, atol=1e-9)


def test_restarting_from_x_k_is_not_the_optimal_continuation():
    """The increment cost couples u_k to u_{k-1}: (P2-2) restarted at x_k answers differently."""
    expert = ioc_envs.expert(ENV, theta=(2.0, 0.5, 3.0, 1.0))
    plan = expert.plan(X0S[1])
    k = 3
    restarted = expert.plan(plan.states[k]).inputs[0]
    assert abs(restarted[0] - plan.inputs[k, 0]) > 1e-2
    obs = expert.problem.observation(plan.states[k], plan.inputs[k - 1], k)
    np.testing.assert_allclose(expert.act(obs), plan.inputs[k], atol=1e-12)


def test_feedback_expert_off_its_trajectory_solves_the_remaining_problem():
    """Off the expert's path the answer is the argmin of the remaining cost, checked by perturbation."""
    spec = ioc_envs.spec(ENV)
    theta = np.array([1.0, 1.0, 1.0, 1.0])
    expert = Expert(spec, theta)
    x, u_prev, k = np.array([0.7, -1.2]), np.array([0.4]), 4
    tail = tail_problem(spec, k)
    plan = tail.ocp.solve(theta, np.r_[x, u_prev])
    np.testing.assert_allclose(expert.act(spec.observation(x, u_prev, k)), plan.inputs[0])

    def remaining_cost(inputs):  # sum_{j>=k} stage costs incl. theta3 (v_k - u_{k-1})^2, no z_T term
        states = spec.rollout(x, inputs)
        u = np.r_[u_prev, inputs[:, 0]]
        return float(np.sum(states[:-1] ** 2) + np.sum(np.diff(u) ** 2) + np.sum(inputs ** 2))

    best = remaining_cost(plan.inputs)
    rng = np.random.default_rng(0)
    for _ in range(20):
        trial = np.clip(plan.inputs + 0.05 * rng.standard_normal(plan.inputs.shape), -1, 1)
        assert remaining_cost(trial) >= best - 1e-12
    # the remaining problem written again as a QP (P2-18a, |v| <= 1) and solved by cvxpy/Clarabel
    n = spec.horizon - k                                          # inputs v_k..v_N (horizon: 11 inputs)
    z, v = cp.Variable((n + 1, 2)), cp.Variable(n)
    cons = [z[0] == x, cp.abs(v) <= 1] + [z[j + 1] == cp.hstack([z[j, 0] + z[j, 1], z[j, 1] + v[j]]) for j in range(n)]
    cost = cp.sum_squares(z[:n]) + cp.sum_squares(cp.diff(cp.hstack([u_prev, v]))) + cp.sum_squares(v)
    cp.Problem(cp.Minimize(cost), cons).solve(solver=cp.CLARABEL, tol_gap_abs=1e-12, tol_gap_rel=1e-12, tol_feas=1e-12)
    np.testing.assert_allclose(plan.inputs.ravel(), v.value, atol=1e-6)   # Clarabel's accuracy, with margin


def test_stage_cost_spec_with_state_bounds():
    """A hand-built stage-cost spec with state bounds (NLP backend) gets the same guarantee."""
    spec = ProblemSpec.from_stage_cost(
        name="own-tail", n_x=2, n_u=1, horizon=8, dynamics=lambda x, u: ca.vertcat(x[0] + 0.5 * x[1], x[1] + 0.5 * u[0]),
        stage_features=lambda x, u: ca.vertcat(x[0] ** 2, x[1] ** 2, u[0] ** 2), param_names=("q1", "q2", "r"),
        normalization=Normalization.fix("r"), input_bounds=([-2.0], [2.0]),
        state_bounds=([-np.inf, -0.6], [np.inf, 0.6]), observe_previous_input=True, observe_time=True)
    expert = Expert(spec, np.array([1.0, 0.5, 0.2]))
    plan, acts = acts_along_plan(expert, np.array([2.0, 0.0]))
    assert np.isclose(np.abs(plan.states[1:, 1]).max(), 0.6)  # a state bound is active
    np.testing.assert_allclose(acts, plan.inputs, atol=1e-7)


def test_bad_observations_and_steps():
    expert = ioc_envs.expert(ENV)
    with pytest.raises(DataError, match="finite"):
        expert.act([0.0, np.nan, 0.0, 0.0])
    with pytest.raises(DataError, match="4 finite"):
        expert.act([0.0, 0.0])
    with pytest.raises(DataError, match="0 <= k"):
        expert.act([0.0, 0.0, 0.0, 1.0])  # k = T: the episode is over
    with pytest.raises(DataError, match="0 <= k"):
        tail_problem(expert.problem, -1)
    no_time = ProblemSpec(name="no-time", n_x=1, n_u=1, horizon=3, dynamics=lambda x, u: x + u,
                          features=lambda X, U: ca.sumsqr(U), param_names=("r",))
    with pytest.raises(DataError, match="elapsed time"):
        Expert(no_time, np.ones(1)).act([0.0])
