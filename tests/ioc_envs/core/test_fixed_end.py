"""The fixed-end shortest-path solver (P1-3) against cvxpy on a linear-quadratic problem."""

import casadi as ca
import cvxpy as cp
import numpy as np
import pytest

from ioc_envs import DataError, Normalization, ProblemSpec, SolveError
from ioc_envs.core.fixed_end import FixedEndSolver

A = np.array([[1.0, 0.1], [0.0, 1.0]])
B = np.array([[0.0], [0.1]])
THETA = np.array([2.0, 0.5, 1.0])        # q1 x1^2 + q2 x2^2 + r u^2
N = 12


def double_integrator() -> ProblemSpec:
    return ProblemSpec.from_stage_cost(
        name="double-integrator", n_x=2, n_u=1, horizon=N, dynamics=lambda x, u: ca.mtimes(ca.DM(A), x)
        + ca.mtimes(ca.DM(B), u), stage_features=lambda x, u: ca.vertcat(x[0] ** 2, x[1] ** 2, u[0] ** 2),
        param_names=("q1", "q2", "r"), normalization=Normalization.fix("r"))


def reference(x0, x_end, fixed, P=None, p=None):
    """(P1-3) of the same problem as a QP in cvxpy (an independent second solver)."""
    X, U = cp.Variable((N + 1, 2)), cp.Variable((N, 1))
    cons = [X[0] == x0] + [X[i + 1] == A @ X[i] + B @ U[i] for i in range(N)]
    cons += [X[N, j] == x_end[j] for j in fixed]
    if P is not None:
        # stage 0: only rows with an input coefficient are imposed (the state is given there)
        cons += [P @ cp.hstack([X[i], U[i]]) <= p for i in range(1, N)]
        cons += [P[k] @ cp.hstack([X[0], U[0]]) <= p[k] for k in range(len(p)) if P[k, 2] != 0]
    cost = sum(THETA[0] * cp.square(X[i, 0]) + THETA[1] * cp.square(X[i, 1]) + THETA[2] * cp.square(U[i, 0])
               for i in range(N))
    cp.Problem(cp.Minimize(cost), cons).solve(solver=cp.CLARABEL)
    return X.value, U.value


def test_fixed_end_matches_the_qp():
    spec, x0, x_end = double_integrator(), np.array([1.0, 0.0]), np.array([-0.5, 0.2])
    plan = FixedEndSolver(spec, N, fixed=(0, 1)).solve(3.0 * THETA, x0, x_end)     # the scale does not matter
    X, U = reference(x0, x_end, (0, 1))
    assert plan.status == "optimal"
    np.testing.assert_allclose(plan.states, X, atol=1e-6)
    np.testing.assert_allclose(plan.inputs, U, atol=1e-6)
    np.testing.assert_allclose(plan.states[-1], x_end, atol=1e-9)


def test_bounds_rows_and_free_end():
    spec, x0, x_end = double_integrator(), np.array([1.0, 0.0]), np.array([0.5, 0.0])
    # u <= 0.2 (an input bound, imposed at stage 0 too) and x2 >= -0.5 (a state bound, not at the given x0)
    P, p = np.array([[0.0, 0.0, 1.0], [0.0, -1.0, 0.0]]), np.array([0.2, 0.5])
    X, U = reference(x0, x_end, (0,), P, p)
    plan = FixedEndSolver(spec, N, fixed=(0,)).solve(THETA, x0, x_end, bounds=([-np.inf, -0.5, -np.inf],
                                                                            [np.inf, np.inf, 0.2]))
    np.testing.assert_allclose(plan.states, X, atol=1e-6)
    assert np.isclose(plan.states[1:N, 1].min(), -0.5, atol=1e-6)            # the state bound is active
    # a general row -(x2 + 0.1 u) <= 0.45 (with an input coefficient: imposed at stage 0), void padding to 4 rows
    P, p, x_end = np.array([[0.0, -1.0, -0.1]]), np.array([0.45]), np.array([0.6, 0.0])
    plan = FixedEndSolver(spec, N, fixed=(0,), max_rows=4).solve(THETA, x0, x_end, P, p)
    X, U = reference(x0, x_end, (0,), P, p)
    # x2 at the free end is moved only by the last input, which the row holds at 0 to the QP's accuracy (1e-4)
    np.testing.assert_allclose(plan.states[:N], X[:N], atol=1e-6)
    assert np.isclose((P @ np.vstack([plan.states[:N].T, plan.inputs.T])).max(), 0.45, atol=1e-6)   # active
    free = FixedEndSolver(spec, N).solve(THETA, x0)
    X, U = reference(x0, x0, ())
    np.testing.assert_allclose(free.inputs, U, atol=1e-6)


def test_bad_input_and_unreachable_end():
    spec = double_integrator()
    solver = FixedEndSolver(spec, N, fixed=(0, 1), max_rows=1)
    with pytest.raises(DataError):
        solver.solve(THETA, [1.0, 0.0], [np.nan, 0.0])
    with pytest.raises(DataError):
        solver.solve(THETA, [1.0, 0.0], [0.0, 0.0], np.zeros((2, 3)), np.zeros(2))    # over the row budget
    with pytest.raises(DataError):
        solver.solve(THETA, [1.0, 0.0], [0.0, 0.0], bounds=([1.0, 0.0, 0.0], [0.0, 0.0, 0.0]))   # lower > upper
    with pytest.raises(DataError):
        FixedEndSolver(spec, N, fixed=(2,))
    # |u| <= 0.01 cannot bring the state from 1 to 0 in 12 steps
    with pytest.raises(SolveError):
        solver.solve(THETA, [1.0, 0.0], [0.0, 0.0], np.array([[0.0, 0.0, -1.0]]), np.array([0.01]))
