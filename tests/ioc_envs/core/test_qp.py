"""The exact box-QP solver against an independent solver."""

import cvxpy as cp
import numpy as np
import pytest

from ioc_envs.core.qp import solve_box_qp
from ioc_envs.errors import SolveError


@pytest.mark.parametrize("seed", range(20))
def test_matches_cvxpy_and_meets_bounds_exactly(seed):
    rng = np.random.default_rng(seed)
    n = 12
    L = rng.standard_normal((n, n))
    H = L @ L.T + 0.1 * np.eye(n)
    f = 5 * rng.standard_normal(n)
    lb, ub = -np.ones(n), np.ones(n)
    lb[0] = -np.inf
    x, mu, _ = solve_box_qp(H, f, lb, ub)
    v = cp.Variable(n)
    problem = cp.Problem(cp.Minimize(0.5 * cp.quad_form(v, H) + f @ v), [v[1:] >= lb[1:], v <= ub])
    problem.solve(solver=cp.CLARABEL, tol_gap_abs=1e-12, tol_gap_rel=1e-12, tol_feas=1e-12)
    np.testing.assert_allclose(x, v.value, atol=1e-6)
    np.testing.assert_allclose(H @ x + f + mu, 0, atol=1e-10)  # stationarity with bound multipliers
    at_bound = (x == lb) | (x == ub)
    assert np.all(mu[~at_bound] == 0)
    assert np.all(mu[x == ub] >= 0) and np.all(mu[x == lb] <= 0)


def test_nonconvex_hessian_is_reported():
    with pytest.raises(SolveError) as info:
        solve_box_qp(np.diag([1.0, -1.0]), np.zeros(2), -np.ones(2), np.ones(2))
    assert info.value.status == "nonconvex"


@pytest.mark.parametrize("bad", ["H", "f"])
def test_nonfinite_data_are_reported_not_iterated_on(bad):
    H, f = np.eye(2), np.ones(2)
    if bad == "H":
        H[1, 1] = np.nan
    else:
        f[0] = np.inf
    with pytest.raises(SolveError) as err:
        solve_box_qp(H, f, -np.ones(2), np.ones(2))
    assert err.value.status == "nonfinite"
