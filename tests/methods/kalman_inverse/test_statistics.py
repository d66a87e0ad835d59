"""Variant III's recursive statistics equal the batch sample covariances; the projection of (P4-13b)."""

import numpy as np

from methods.kalman_inverse.constraints import EPS_LAMBDA, q_set, r_set
from methods.kalman_inverse.statistics import SampleCovariances


def test_recursive_equals_batch():
    rng = np.random.default_rng(0)
    u, v, w, e = rng.normal(size=(500, 2)), rng.normal(size=(500, 4)), rng.normal(size=(500, 4)), rng.normal(size=(500, 4))
    batch, recursive = SampleCovariances.batch(u, v, w, e), SampleCovariances.empty(2, 4)
    for k in range(500):
        recursive.update(u[k], v[k], w[k], e[k])
    for name in "UVWE":
        assert np.allclose(getattr(recursive, name), getattr(batch, name), rtol=1e-12, atol=1e-14)
    assert recursive.count == 500
    assert recursive.stored_numbers == 2 ** 2 + 3 * 4 ** 2 + 1       # O(3 n_y^2 + n_u^2), Table P4-1


def test_merging_blocks_equals_the_step_by_step_recursion():
    rng = np.random.default_rng(2)
    rows = [rng.normal(size=(300, n)) for n in (2, 4, 4, 4)]
    stepwise, merged = SampleCovariances.empty(2, 4), SampleCovariances.empty(2, 4)
    for k in range(300):
        stepwise.update(*(x[k] for x in rows))
    for block in (slice(0, 1), slice(1, 120), slice(120, 300)):          # drives of 1, 119 and 180 steps
        merged.merge(SampleCovariances.batch(*(x[block] for x in rows)))
    assert merged.count == stepwise.count == 300
    for name in "UVWE":
        assert np.allclose(getattr(merged, name), getattr(stepwise, name), rtol=1e-12, atol=1e-14)


def test_projection_sets_the_zero_pattern_and_clips_eigenvalues():
    rng = np.random.default_rng(1)
    A = rng.normal(size=(4, 4))
    P = r_set().project(A @ A.T - 3 * np.eye(4))
    assert np.allclose(P[0, 1:], 0) and np.allclose(P, P.T)
    assert np.linalg.eigvalsh(P).min() >= EPS_LAMBDA - 1e-12
    Qp = q_set().project(np.array([[2.0, 0.7], [0.7, -1.0]]))
    assert np.allclose(Qp, np.diag([2.0, EPS_LAMBDA]))
    # already admissible: unchanged
    M = np.diag([0.1, 2.0, 3.0, 4.0])
    assert np.allclose(r_set().project(M), M)
