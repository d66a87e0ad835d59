"""The shared Laplace log-likelihood (9): exact Gaussian value, gradient and Hessian, domain."""

import numpy as np
import pytest
from scipy.stats import multivariate_normal

from methods.laplace import laplace_factors, laplace_log_likelihood

P = 3


def _terms(rng, sizes):
    """Segments of different lengths: G random, H_k = B_k B_k^T (so A(theta) > 0 for theta > 0)."""
    terms = []
    for n in sizes:
        B = rng.standard_normal((P, n, n + 2))
        terms.append((rng.standard_normal((n, P)), B @ B.transpose(0, 2, 1) / n))
    return terms


@pytest.fixture
def terms():
    return _terms(np.random.default_rng(3), (4, 7, 1))


def test_value_is_the_log_density_of_the_local_gaussian(terms):
    """-1/2 g^T A^-1 g + 1/2 log det A - n/2 log 2 pi = log N(0; A^-1 g, A^-1) per segment."""
    theta = np.array([0.8, 1.3, 0.5])
    exact = 0.0
    for G, H in terms:
        A = np.tensordot(theta, H, 1)
        exact += multivariate_normal(np.linalg.solve(A, G @ theta), np.linalg.inv(A)).logpdf(np.zeros(len(G)))
    assert laplace_log_likelihood(theta, terms, order=0) == pytest.approx(exact, rel=1e-12)
    value, grad = laplace_log_likelihood(theta, terms, order=1)
    assert value == pytest.approx(exact, rel=1e-12)
    np.testing.assert_array_equal(grad, laplace_log_likelihood(theta, terms)[1])
    reused = laplace_log_likelihood(theta, terms, factors=laplace_factors(theta, terms))
    for a, b in zip(reused, laplace_log_likelihood(theta, terms)):
        np.testing.assert_array_equal(a, b)


@pytest.mark.parametrize("theta", [np.array([0.8, 1.3, 0.5]), np.array([2.0, 0.05, 0.3])])
def test_gradient_and_hessian_match_finite_differences(terms, theta):
    value, grad, hess = laplace_log_likelihood(theta, terms)
    h = 1e-6
    fd_grad, fd_hess = np.empty(P), np.empty((P, P))
    for k in range(P):
        step = h * np.eye(P)[k]
        plus, minus = laplace_log_likelihood(theta + step, terms), laplace_log_likelihood(theta - step, terms)
        fd_grad[k] = (plus[0] - minus[0]) / (2 * h)
        fd_hess[k] = (plus[1] - minus[1]) / (2 * h)
    np.testing.assert_allclose(grad, fd_grad, rtol=1e-6, atol=1e-7)
    np.testing.assert_allclose(hess, fd_hess, rtol=1e-5, atol=1e-6)
    np.testing.assert_array_equal(hess, hess.T)
    assert np.linalg.eigvalsh(hess).max() <= 1e-10 * np.abs(hess).max()   # concave on the domain


def test_outside_the_domain_is_none(terms):
    assert laplace_log_likelihood(np.array([-1.0, -1.0, -1.0]), terms) is None
    assert laplace_factors(np.array([-1.0, -1.0, -1.0]), terms) is None
    G, H = terms[0]
    singular = [(G, np.stack([np.diag([1.0, 1.0, 1.0, 1e-20])] * P))]
    assert laplace_log_likelihood(np.ones(P), singular, order=0) is None


def test_segments_without_free_inputs_contribute_nothing(terms):
    empty = (np.zeros((0, P)), np.zeros((P, 0, 0)))
    theta = np.array([0.8, 1.3, 0.5])
    for a, b in zip(laplace_log_likelihood(theta, terms + [empty]), laplace_log_likelihood(theta, terms)):
        np.testing.assert_array_equal(a, b)
