import cvxpy as cp
import numpy as np
import pytest

from ioc_envs import SolveError
from methods.constrained_lsq import least_violation, solve_lsi, solve_lsi_working_set
from methods.kkt_ml.subproblem import Subproblem


@pytest.mark.parametrize("seed", range(5))
def test_working_set_gives_the_full_solution(seed):
    """Many rows, few of them active: the same minimiser and KKT multipliers as all rows at once
    (solve_lsi) and as cvxpy."""
    rng = np.random.default_rng(seed)
    n, q = 6, 400
    E = np.triu(rng.standard_normal((n, n))) + 3 * np.eye(n)
    f, G = rng.standard_normal(n), rng.standard_normal((q, n))
    h = -rng.random(q) * 3.0                      # x = 0 feasible; the far rows are slack
    x, nu = solve_lsi_working_set(E, f, G, h, triangular=True, initial=np.zeros(q, dtype=bool), direct=0)
    x_full, nu_full = solve_lsi(E, f, G, h, triangular=True)
    np.testing.assert_allclose(x, x_full, rtol=1e-10, atol=1e-12)
    np.testing.assert_allclose(nu, nu_full, rtol=1e-8, atol=1e-10)
    y = cp.Variable(n)
    cp.Problem(cp.Minimize(0.5 * cp.sum_squares(E @ y - f)), [G @ y >= h]).solve(solver=cp.CLARABEL)
    np.testing.assert_allclose(x, y.value, atol=1e-6)
    assert (G @ x - h >= -1e-12).all() and (nu >= 0).all()
    np.testing.assert_allclose(E.T @ (E @ x - f), G.T @ nu, atol=1e-9)  # stationarity


def test_working_set_reports_infeasibility():
    G = np.array([[1.0], [-1.0], [0.5]])
    with pytest.raises(SolveError) as exc:
        solve_lsi_working_set(np.eye(1), np.zeros(1), G, np.array([1.0, 0.0, -10.0]), triangular=True)
    assert exc.value.status == "infeasible"


def test_restoration_step_equals_the_problem_with_a_slack_per_row():
    """The restoration step (slacks eliminated) against the problem with a slack per row (cvxpy), 300 rows."""
    rng = np.random.default_rng(3)
    n, q, mu = 5, 300, 1e-3
    C, c = rng.standard_normal((q, n)), rng.random(q) * 5.0
    c[:4] = [-1.0, -0.5, -2.0, -0.1]               # a few violated rows
    step = Subproblem._restoration(C, c, mu)
    w = 1.0 / np.linalg.norm(C, axis=1)
    d, s = cp.Variable(n), cp.Variable(q)
    cp.Problem(cp.Minimize(0.5 * cp.sum_squares(s) + 0.5 * mu * cp.sum_squares(d)),
               [cp.multiply(w, c + C @ d) + s >= 0, s >= 0]).solve(solver=cp.CLARABEL)
    np.testing.assert_allclose(step, d.value, atol=1e-6)


@pytest.mark.parametrize("seed, m", [(0, 1e-8), (1, 1e-4), (2, 1.0), (3, 1e-6)])
def test_least_violation_equals_the_slack_problem(seed, m):
    """The finite Newton method against the slack form solved by cvxpy, on an inconsistent
    system of the size of a P2 restoration step (3 unknowns, 30 rows), and its optimality
    condition G^T min(0, Gx - h) + m x = 0."""
    rng = np.random.default_rng(seed)
    n, q = 3, 30
    G, h = rng.standard_normal((q, n)), rng.standard_normal(q) + 0.5
    G[1], h[1] = -G[0], -h[0] + 1.0               # rows 0 and 1 contradict each other
    x = least_violation(G, h, m)
    d, s = cp.Variable(n), cp.Variable(q)
    cp.Problem(cp.Minimize(0.5 * cp.sum_squares(s) + 0.5 * m * cp.sum_squares(d)),
               [G @ d + s >= h, s >= 0]).solve(solver=cp.CLARABEL, tol_gap_abs=1e-12, tol_gap_rel=1e-12,
                                               tol_feas=1e-12)
    np.testing.assert_allclose(x, d.value, atol=1e-6)
    np.testing.assert_allclose(G.T @ np.minimum(0.0, G @ x - h) + m * x, 0.0, atol=1e-12)


def test_least_violation_of_a_consistent_system_is_zero_violation():
    """Rows that x = 0 satisfies: the minimiser is x = 0."""
    G = np.array([[1.0, 0.0], [0.0, 1.0]])
    np.testing.assert_array_equal(least_violation(G, np.array([-1.0, -2.0]), 1e-3), 0.0)
