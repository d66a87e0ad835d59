"""The sparse shooting solver: exactness against an independent convex solve, certificate, specs."""

import casadi as ca
import cvxpy as cp
import numpy as np
import pytest

from ioc_envs import Normalization, ProblemSpec, SolveError, SpecError
from ioc_envs.core.infinite_horizon import InfiniteHorizonSpec
from ioc_envs.core.shooting import ShootingSolver, kkt_residual, rows_per_stage

A = np.array([[1.0, 0.1], [0.0, 1.0]])
B = np.array([0.0, 0.1])
THETA = np.array([1.0, 0.5, 0.8, 1.0])          # q1, q2, r (weight of |u|), R (u^2)
N = 40


def user_spec(**kwargs) -> ProblemSpec:
    """A user's double integrator with an L1 input cost, input and state bounds and g(x, u) <= 0."""
    return ProblemSpec.from_stage_cost(
        name="l1-double-integrator", n_x=2, n_u=1, horizon=N, dt=0.1,
        dynamics=lambda x, u: ca.vertcat(x[0] + 0.1 * x[1], x[1] + 0.1 * u[0]),
        stage_features=lambda x, u: ca.vertcat(x[0] ** 2, x[1] ** 2, ca.fabs(u[0]), u[0] ** 2),
        param_names=("q1", "q2", "r", "R"), normalization=Normalization.fix("R"),
        input_bounds=([-3.0], [3.0]), state_bounds=([-np.inf, -1.2], [np.inf, np.inf]),
        constraints=lambda x, u: ca.vertcat(-x[0] - 0.5 * u[0] - 2.5), **kwargs)


def independent_plan(x0, theta=THETA):
    """The same problem as a convex program in cvxpy/Clarabel (states as variables)."""
    x, u = cp.Variable((N + 1, 2)), cp.Variable(N)
    cons = [x[0] == x0, cp.abs(u) <= 3, x[1:, 1] >= -1.2, -x[:N, 0] - 0.5 * u - 2.5 <= 0]
    cons += [x[k + 1] == A @ x[k] + B * u[k] for k in range(N)]
    cost = (theta[0] * cp.sum_squares(x[:N, 0]) + theta[1] * cp.sum_squares(x[:N, 1])
            + theta[2] * cp.norm1(u) + theta[3] * cp.sum_squares(u))
    cp.Problem(cp.Minimize(cost), cons).solve(solver=cp.CLARABEL, tol_gap_abs=1e-12, tol_gap_rel=1e-12,
                                              tol_feas=1e-12)
    return u.value


@pytest.mark.parametrize("x0", [np.array([2.0, 0.0]), np.array([-3.0, 2.0]), np.array([0.05, -0.02])])
def test_shooting_solver_is_exact(x0):
    spec = user_spec()
    plan = ShootingSolver(spec, N).solve(THETA, x0)
    np.testing.assert_allclose(plan.inputs.ravel(), independent_plan(x0), atol=1e-6)
    assert kkt_residual(spec, THETA, x0, plan.inputs) < 1e-9
    u = plan.inputs.ravel()
    zero, on_bound = np.abs(u) < 1e-12, np.abs(u) == 3.0
    assert plan.multipliers.shape == (N * rows_per_stage(spec),) == (spec.condensed.n_g,)
    positive = [label for label, lam in zip(spec.condensed.constraint_labels, plan.multipliers) if lam > 1e-9]
    assert len([lab for lab in positive if lab.startswith("u0")]) == on_bound.sum()
    if np.abs(x0).max() < 0.1:
        assert zero.all()          # small states sit in the dead zone of r|u|: u = 0 exactly


def test_certificate_is_independent_of_the_solver():
    spec, x0 = user_spec(), np.array([2.0, 0.0])
    u = independent_plan(x0)
    assert kkt_residual(spec, THETA, x0, u, active_tol=1e-7, kink_tol=1e-7) < 1e-6
    assert kkt_residual(spec, THETA, x0, u + 1e-3) > 1e-4


def test_negative_weight_on_an_absolute_value_is_refused():
    with pytest.raises(SolveError, match="negative weight") as info:
        ShootingSolver(user_spec(), 10).solve(np.array([1.0, 1.0, -0.5, 1.0]), np.zeros(2))
    assert info.value.status == "nonconvex"


def test_infinite_horizon_spec_plans_windows():
    spec = InfiniteHorizonSpec(
        name="ih", n_x=2, n_u=1, horizon=20, tail=60, dt=0.1,
        dynamics=lambda x, u: ca.vertcat(x[0] + 0.1 * x[1], x[1] + 0.1 * u[0]),
        stage_features=lambda x, u: ca.vertcat(x[0] ** 2, x[1] ** 2, u[0] ** 2),
        param_names=("q1", "q2", "R"), normalization=Normalization.fix("R"))
    theta, x0 = np.array([1.0, 1.0, 1.0]), np.array([1.0, 0.0])
    window = spec.ocp.solve(theta, x0)
    full = ShootingSolver(spec, 80).solve(theta, x0)
    assert window.inputs.shape == (20, 1) and window.backend == "shooting"
    np.testing.assert_allclose(window.inputs, full.inputs[:20], atol=1e-12)
    with pytest.raises(SpecError, match="tail"):
        InfiniteHorizonSpec(name="bad", n_x=1, n_u=1, horizon=5, tail=0, dynamics=lambda x, u: x + u,
                            stage_features=lambda x, u: ca.vertcat(u[0] ** 2), param_names=("R",))


def test_single_term_fit_is_the_bounded_least_squares_solution():
    """The closed form kkt_residual uses for one term per stage agrees with BVLS."""
    from scipy.optimize import lsq_linear

    from ioc_envs.core.shooting import _bounded_fit
    rng = np.random.default_rng(3)
    for lo, hi in [(0.0, np.inf), (-0.3, 0.3), (-np.inf, np.inf), (0.0, 0.1)]:
        for _ in range(20):
            L, r = rng.standard_normal((2, 1)), rng.standard_normal(2)
            expected = lsq_linear(L, -r, bounds=([lo], [hi]), method="bvls", tol=1e-14).x
            np.testing.assert_allclose(_bounded_fit(L, r, [lo], [hi]), expected, rtol=1e-12, atol=1e-15)
    L, r = rng.standard_normal((3, 2)), rng.standard_normal(3)     # several terms: BVLS itself
    np.testing.assert_array_equal(_bounded_fit(L, r, [0, 0], [1, 1]),
                                  lsq_linear(L, -r, bounds=([0, 0], [1, 1]), method="bvls", tol=1e-14).x)


def test_both_backends_check_inputs_and_name_solver_statuses_alike():
    from ioc_envs import DataError
    from ioc_envs.core.plan import ipopt_status
    spec = user_spec()
    for solve in (spec.ocp.solve, ShootingSolver(spec, N).solve):
        with pytest.raises(DataError, match="expected theta of length 4 and x0 of length 2"):
            solve(THETA[:3], [0.0, 0.0])
    assert [ipopt_status(s) for s in ("Maximum_Iterations_Exceeded", "Diverging_Iterates", "Restoration_Failed")] \
        == ["max_iter", "unbounded", "failed"]


def test_the_abs_split_is_computed_once_per_spec(monkeypatch):
    import ioc_envs.core.nonsmooth as nonsmooth
    from ioc_envs.core.stages import stage_functions
    calls, split_abs = [], nonsmooth.split_abs
    monkeypatch.setattr(nonsmooth, "split_abs", lambda *a, **k: calls.append(a) or split_abs(*a, **k))
    spec = user_spec(description="fresh")
    assert spec.ocp.backend == "shooting" and stage_functions(spec).split is spec.abs_split
    assert len(calls) == 1 and spec.abs_split.n_kinks == 1
