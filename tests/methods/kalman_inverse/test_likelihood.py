"""Lemma 1, Theorem 1 and the gradients of (P4-10), against scipy densities and finite differences."""

import numpy as np
import pytest
from scipy.stats import multivariate_normal

from ioc_envs.envs.driving.drivers import COMMON, DRIVERS, kalman_gain
from methods.kalman_inverse.likelihood import (
    grad_constant_gamma,
    grad_time_varying,
    kalman_mean,
    loglik_constant_gamma,
    loglik_p4_10,
    loglik_p4_11,
    loglik_time_varying,
)
from methods.kalman_inverse.statistics import SampleCovariances
from tests.methods.kalman_inverse.model_data import model_data

Q, R = DRIVERS["driver1"].Q, DRIVERS["driver1"].R


def test_lemma_1_on_random_steps():
    """p(u|K e, Sigma) = p(u|0,Q) p(w|0,R) / p(e|0,Gamma) at arbitrary u, e, J (scipy densities)."""
    rng = np.random.default_rng(3)
    for _ in range(5):
        J, u, e = rng.normal(size=(4, 2)), rng.normal(size=2), rng.normal(size=4)
        gamma = J @ Q @ J.T + R
        K = Q @ J.T @ np.linalg.inv(gamma)
        sigma = (np.eye(2) - K @ J) @ Q
        left = multivariate_normal(K @ e, 0.5 * (sigma + sigma.T)).logpdf(u)
        right = (multivariate_normal(np.zeros(2), Q).logpdf(u) + multivariate_normal(np.zeros(4), R).logpdf(e - J @ u)
                 - multivariate_normal(np.zeros(4), gamma).logpdf(e))
        assert left == pytest.approx(right, rel=1e-10)


def test_theorem_1_p4_10_equals_p4_11():
    u, v, w, e, J = model_data(Q, R, 200, seed=0)
    assert loglik_p4_10(Q, R, u, v, e, J) == pytest.approx(loglik_p4_11(Q, R, u, v, e, J), rel=1e-11)
    stats = SampleCovariances.batch(u, v, w, e)
    assert loglik_time_varying(Q, R, J, stats, e) == pytest.approx(loglik_p4_10(Q, R, u, v, e, J), rel=1e-11)


def test_the_package_gain_is_p4_6d():
    rng = np.random.default_rng(1)
    J = rng.normal(size=(3, 4, 2))
    gamma, K, sigma = kalman_gain(J, Q, R)
    for k in range(3):
        g = J[k] @ Q @ J[k].T + R
        assert np.allclose(gamma[k], g)
        assert np.allclose(K[k], Q @ J[k].T @ np.linalg.inv(g))
        assert np.allclose(sigma[k], (np.eye(2) - K[k] @ J[k]) @ Q)


def test_kalman_mean_is_k_e_of_p4_6d():
    """The closed-form K_k e_k equals Q J_k' Gamma_k^-1 e_k written out per step (n_y = 3 and 4)."""
    rng = np.random.default_rng(4)
    for n in (3, 4):
        J, e = rng.normal(size=(50, n, 2)) * 3.0, rng.normal(size=(50, n))
        Rn = R[:n, :n]
        got = kalman_mean(Q, Rn, J, e)
        for k in range(50):
            np.testing.assert_allclose(got[k], Q @ J[k].T @ np.linalg.solve(J[k] @ Q @ J[k].T + Rn, e[k]),
                                       rtol=1e-10, atol=1e-12)


def _symmetric_directions(n, rng):
    A = rng.normal(size=(n, n))
    return A + A.T


@pytest.mark.parametrize("variant", ["time-varying", "constant"])
def test_gradients_against_central_differences(variant):
    u, v, w, e, J = model_data(Q, R, 300, seed=2)
    stats, J_bar = SampleCovariances.batch(u, v, w, e), J.mean(axis=0)
    Q0, R0 = COMMON.Q, COMMON.R
    if variant == "time-varying":
        f, grad = (lambda A, B: loglik_time_varying(A, B, J, stats, e)), grad_time_varying(Q0, R0, J, stats, e)
    else:
        f, grad = (lambda A, B: loglik_constant_gamma(A, B, J_bar, stats)), grad_constant_gamma(Q0, R0, J_bar, stats)
    rng, h = np.random.default_rng(0), 1e-6
    for _ in range(3):
        dQ, dR = 1e-3 * _symmetric_directions(2, rng), _symmetric_directions(4, rng)
        numeric = (f(Q0 + h * dQ, R0 + h * dR) - f(Q0 - h * dQ, R0 - h * dR)) / (2 * h)
        assert np.sum(grad[0] * dQ) + np.sum(grad[1] * dR) == pytest.approx(numeric, rel=1e-6)


def test_constant_gamma_is_exact_for_constant_J():
    J_const = np.broadcast_to(np.random.default_rng(0).normal(size=(4, 2)), (100, 4, 2)).copy()
    u, v, w, e, J = model_data(Q, R, 100, seed=4, J=J_const)
    stats = SampleCovariances.batch(u, v, w, e)
    assert loglik_constant_gamma(Q, R, J_const[0], stats) == pytest.approx(loglik_p4_10(Q, R, u, v, e, J), rel=1e-11)
