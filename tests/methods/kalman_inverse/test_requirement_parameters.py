"""Algorithms P4-2 and P4-3 and (P4-18) against independent references (level sets written out,
a per-candidate least squares loop, a numerical maximiser)."""

import numpy as np
import pytest
from scipy.optimize import brentq, minimize_scalar

from ioc_envs.envs.driving.requirements import comfort_level
from ioc_envs.errors import DataError
from methods.kalman_inverse.requirement_parameters import (
    T_S_STEP,
    _pinv_2x2,
    comfort_parameters,
    map_combination,
    obstacle_parameters,
    sample_count,
)


def _level_set(s, n_c, a, eps, count=2001):
    """Points (a_x, a_y) >= 0 with c_theta(a_x, a_y) = a."""
    def c(ax, ay):
        return comfort_level(ax, ay, s, n_c, eps)[0]

    ax_max = brentq(lambda x: c(x, 0.0) - a, 0.0, 2 * a)
    ax = np.linspace(0.0, ax_max, count)
    ay = np.array([brentq(lambda y: c(x, y) - a, 0.0, 2 * a / s) if x < ax_max else 0.0 for x in ax])
    return ax, ay


def test_comfort_parameters_recover_a_level_set_without_eps():
    ax, ay = _level_set(2.0, 0.9, 3.0, 1e-12)
    s, n_c = comfort_parameters(ax, ay, eps=1e-12)
    assert s == pytest.approx(2.0, rel=0.01)
    assert n_c == pytest.approx(0.9, abs=0.03)      # the 0.01 grid, the median of the M largest


def test_comfort_loop_condition_by_bisection():
    """n_c^p is the first grid point (from 0.5 in 0.01 steps) where the median comfort level of the
    coupled set falls below a_max, plus one step (the do-while of Algorithm P4-2)."""
    rng = np.random.default_rng(0)
    ax, ay = np.abs(rng.normal(0, 1.5, 4000)), np.abs(rng.normal(0, 0.8, 4000))
    s, n_c = comfort_parameters(ax, ay)
    m = sample_count(4000)
    s_ref = np.median(np.sort(ax)[-m:]) / np.median(np.sort(ay)[-m:])
    a_max = np.median(np.sort(np.r_[ax, s_ref * ay])[-m:])
    coupled = np.argsort(comfort_level(ax, ay, s_ref, 0.5, 0.01)[0])[-m:]
    level = lambda n: np.median(comfort_level(ax[coupled], ay[coupled], s_ref, n, 0.01)[0]) - a_max  # noqa: E731
    crossing = brentq(level, 0.5, 10.0)
    first = 0.5 + 0.01 * np.ceil((crossing - 0.5) / 0.01 - 1e-9)
    assert s == pytest.approx(s_ref, rel=1e-12)
    assert n_c == pytest.approx(first + 0.01, abs=1e-9)


def _do_while(ax, ay, s, a_max, coupled):
    """Lines 5-9 of Algorithm P4-2 as printed: one pass per n_c (None: no end below 10)."""
    n_c = 0.5
    while True:
        level = np.median(comfort_level(ax[coupled], ay[coupled], s, n_c, 0.01)[0])
        n_c += 0.01
        if not level >= a_max:
            return round(n_c, 10)
        if n_c > 10.0:
            return None


def test_comfort_loop_equals_the_printed_do_while():
    """The batched passes give the do-while's n_c bit for bit, and raise where it runs past 10
    (clipped accelerations: the coupled set never falls below a_max)."""
    rng = np.random.default_rng(2)
    raised = 0
    for trial in range(12):
        n = int(rng.integers(100, 3000))
        ax, ay = np.abs(rng.normal(0, rng.uniform(0.3, 3), n)), np.abs(rng.normal(0, rng.uniform(0.3, 3), n))
        if trial % 4 == 0:
            ax = np.minimum(ax, 0.8)
        m = sample_count(n)
        s = np.median(np.sort(ax)[-m:]) / np.median(np.sort(ay)[-m:])
        a_max = np.median(np.sort(np.r_[ax, s * ay])[-m:])
        coupled = np.argsort(comfort_level(ax, ay, s, 0.5, 0.01)[0])[::-1][:m]
        expected = _do_while(ax, ay, s, a_max, coupled)
        if expected is None:
            raised += 1
            with pytest.raises(DataError, match="did not end"):
                comfort_parameters(ax, ay)
        else:
            assert comfort_parameters(ax, ay) == (s, expected)
    assert 0 < raised < 12


def test_obstacle_parameters_find_the_switch_of_a_ramp():
    rng = np.random.default_rng(1)
    T, d_min, t_s = 3000, 7.0, 4.0
    v = rng.uniform(8, 14, T)
    d = np.where(rng.random(T) < 0.6, rng.uniform(5, 120, T), np.inf)
    z = d_min + t_s * v - d
    residual = 0.05 * rng.standard_normal((T, 2))
    affected = np.isfinite(d) & (z > 0)
    residual[affected] += np.outer(z[affected], [-0.3, 0.01]) + [-0.5, 0.0]
    # d_min^p is the M-th smallest separation by construction of the algorithm; use that one
    d_min_p, t_s_p, cost = obstacle_parameters(d, v, residual)
    assert d_min_p == pytest.approx(np.sort(d[np.isfinite(d)])[sample_count(T) - 1])
    # reference: a least squares per candidate with numpy's lstsq
    best = None
    for t in np.arange(0.0, 10.0 + 1e-9, T_S_STEP)[::10]:
        zz = d_min_p + t * v - d
        mask = np.isfinite(d) & (zz > 0)
        total = np.sum(residual[~mask] ** 2)
        if mask.any():
            X = np.column_stack([np.ones(mask.sum()), zz[mask]])
            coef = np.linalg.lstsq(X, residual[mask], rcond=None)[0]
            total += np.sum((residual[mask] - X @ coef) ** 2)
        best = min(best or (np.inf, 0), (total, t))
    assert abs(t_s_p - best[1]) <= 0.1 and cost <= best[0] + 1e-6
    assert t_s_p == pytest.approx(t_s + (d_min - d_min_p) / v.mean(), abs=0.3)


def test_map_combination_maximises_the_product_of_gaussians():
    theta_p, theta_c, sigma2 = np.array([2.0, 0.9, 6.0, 3.0]), np.array([1.0, 1.0, 8.0, 5.0]), 0.64
    combined = map_combination(theta_p, theta_c, sigma2)
    for i in range(4):
        ref = minimize_scalar(lambda t: (t - theta_p[i]) ** 2 + (t - theta_c[i]) ** 2 / sigma2).x
        assert combined[i] == pytest.approx(ref, abs=1e-6)
    assert np.allclose(map_combination(theta_p, theta_c, 0.0), theta_c)
    assert np.allclose(map_combination(theta_p, theta_c, 1.0), 0.5 * (theta_p + theta_c))   # T = T_1/2


def test_obstacle_cost_with_standing_and_reversing_steps_matches_lstsq():
    rng = np.random.default_rng(2)
    T = 800
    v = np.where(rng.random(T) < 0.1, rng.uniform(-2, 0, T), rng.uniform(5, 14, T))
    v[:5] = 0.0
    d = rng.uniform(2, 80, T)
    residual = rng.standard_normal((T, 2))
    d_min_p, t_s_p, cost = obstacle_parameters(d, v, residual)
    zz = d_min_p + t_s_p * v - d
    mask = zz > 0
    X = np.column_stack([np.ones(mask.sum()), zz[mask]])
    coef = np.linalg.lstsq(X, residual[mask], rcond=None)[0]
    expected = np.sum(residual[~mask] ** 2) + np.sum((residual[mask] - X @ coef) ** 2)
    assert cost == pytest.approx(expected, rel=1e-9)


def test_pinv_2x2_equals_the_svd_pseudo_inverse():
    """Regular, nearly singular, rank-one and zero normal matrices of (P4-20)'s least squares."""
    rng = np.random.default_rng(7)
    X = rng.normal(size=(40, 5, 2))
    A = np.einsum("gki,gkj->gij", X, X)
    v = rng.normal(size=(10, 2))
    rank_one = np.einsum("gi,gj->gij", v, v)
    near = rank_one + 1e-9 * np.eye(2)
    A = np.concatenate([A, rank_one, near, np.zeros((3, 2, 2))])
    # condition numbers up to ~1e9 (``near``): both agree to cond * machine epsilon
    np.testing.assert_allclose(_pinv_2x2(A), np.linalg.pinv(A), rtol=1e-6, atol=1e-12)
