"""The projected Newton ascent shared by the likelihood-based estimators."""

import cvxpy as cp
import numpy as np

from methods.projected_newton import maximise


def concave_quadratic(M, a):
    return lambda y: (-0.5 * (y - a) @ M @ (y - a), -M @ (y - a), -M)


def test_box_constrained_concave_quadratic_matches_an_independent_solve():
    rng = np.random.default_rng(0)
    R = rng.standard_normal((5, 5))
    M, a = R @ R.T + 0.1 * np.eye(5), 2.0 * rng.standard_normal(5)
    lower, upper = np.array([0.0, -np.inf, 0.0, -1.0, -np.inf]), np.array([np.inf, 0.5, np.inf, 1.0, np.inf])
    result = maximise(concave_quadratic(M, a), np.zeros(5), lower, upper)
    y = cp.Variable(5)
    cons = [y[i] >= lower[i] for i in range(5) if np.isfinite(lower[i])] + \
           [y[i] <= upper[i] for i in range(5) if np.isfinite(upper[i])]
    cp.Problem(cp.Minimize(0.5 * cp.quad_form(y - a, M)), cons).solve(solver=cp.CLARABEL)
    assert result.converged and result.rejected == 0
    np.testing.assert_allclose(result.y, y.value, atol=1e-7)
    assert np.all(result.y >= lower) and np.all(result.y <= upper)


def test_points_outside_the_domain_are_rejected():
    quadratic = concave_quadratic(np.eye(2), np.array([3.0, 1.0]))
    restricted = lambda y: None if y[0] >= 1.0 else quadratic(y)  # noqa: E731  (domain y0 < 1)
    result = maximise(restricted, np.zeros(2), np.full(2, -np.inf), np.full(2, np.inf))
    assert result.rejected > 0 and 0.99 < result.y[0] < 1.0
    assert result.value > quadratic(np.zeros(2))[0]
    # sup over the open domain y0 < 1 is -(1 - 3)^2 / 2 = -2, approached as y -> (1, 1) and not attained:
    # no maximiser exists, so the solver must not report convergence (its decrement stays > 0)
    assert not result.converged and result.decrement > 1e-3 and result.value < -2.0
    assert maximise(restricted, np.array([2.0, 0.0]), np.full(2, -np.inf), np.full(2, np.inf)) is None


def test_indefinite_hessians_are_damped_to_an_ascent_direction():
    # f = -(y0^2 - 1)^2 - y1^2 has an indefinite Hessian at y0 = 0.3; the maximiser is y0 = 1
    def f(y):
        return (-(y[0] ** 2 - 1) ** 2 - y[1] ** 2, np.array([-4 * y[0] * (y[0] ** 2 - 1), -2 * y[1]]),
                np.diag([-12 * y[0] ** 2 + 4, -2.0]))
    result = maximise(f, np.array([0.3, 0.5]), np.full(2, -np.inf), np.full(2, np.inf))
    assert result.converged
    np.testing.assert_allclose(result.y, [1.0, 0.0], atol=1e-8)
