"""The likelihood of driving data under the stochastic driver model: (P4-10) = (P4-11).

With :math:`e_k = y_k - h_\\theta(f(x_{k-1}), 0)`, :math:`J_k = H_kG_k + D_k`,
:math:`w_k = e_k - J_ku_k`, the slack :math:`v_k = y_k - h_\\theta(x_k, u_k)` (P4-4) and
:math:`\\Gamma_k = J_kQJ_k^T + R` (P4-6e), Theorem 1 states

.. math::

    \\log p(x_{0:T}, y_{0:T} | Q, R)
      &= \\sum_k \\log p(u_k | \\hat u_k, \\Sigma_k) + \\log p(v_k | 0, R)               \\tag{P4-11} \\\\
      &= \\sum_k \\log p(u_k|0,Q) + \\log p(v_k|0,R) + \\log p(w_k|0,R) - \\log p(e_k|0,\\Gamma_k)  \\tag{P4-10}

with :math:`\\hat u_k = K_ke_k`, :math:`\\Sigma_k = (I - K_kJ_k)Q` (Lemma 1).  The form (P4-10)
separates the data from Q and R: three terms are Gaussian log-densities of data that do not
depend on Q, R, whose gradients need only the sample covariances (P4-2); the last one needs
:math:`\\Gamma_k` per step (P4-1) — Variant I — or, with :math:`\\Gamma_k \\approx \\Gamma`
(Variants II, III), the sample covariance of :math:`e_k` too (P4-15).

Gradients are with respect to the symmetric matrices (entry (a, b) of
:math:`\\partial c/\\partial Q` is the derivative along the symmetric direction), from
:math:`\\partial \\log p(x|0,\\Sigma)/\\partial\\Sigma = \\tfrac12(\\Sigma^{-1}xx^T\\Sigma^{-1} - \\Sigma^{-1})`.
"""

from __future__ import annotations

import math

import numpy as np

from methods.kalman_inverse.statistics import SampleCovariances

__all__ = ["gaussian_logpdf", "loglik_p4_10", "loglik_p4_11", "loglik_constant_gamma", "loglik_time_varying",
           "grad_time_varying", "grad_constant_gamma"]


def gaussian_logpdf(x: np.ndarray, cov: np.ndarray) -> np.ndarray:
    """:math:`\\log p(x_k | 0, \\Sigma_k)` for rows x (T, n) and covariances (n, n) or (T, n, n)."""
    x = np.asarray(x, dtype=float)
    chol = np.linalg.cholesky(cov)
    z = np.linalg.solve(chol, x[..., None])[..., 0] if chol.ndim == 3 else np.linalg.solve(chol, x.T).T
    logdet = 2 * np.log(np.diagonal(chol, axis1=-2, axis2=-1)).sum(axis=-1)
    return -0.5 * (np.sum(z ** 2, axis=-1) + logdet + x.shape[-1] * math.log(2 * math.pi))


def loglik_p4_11(Q, R, u, v, e, J) -> float:
    """(P4-11): :math:`\\sum_k \\log p(u_k|K_ke_k, (I-K_kJ_k)Q) + \\log p(v_k|0,R)` (Variant I's model)."""
    Jt = np.swapaxes(J, -1, -2)
    Gamma = J @ Q @ Jt + R
    K = np.swapaxes(np.linalg.solve(Gamma, J @ Q), -1, -2)
    Sigma = Q - K @ J @ Q
    Sigma = 0.5 * (Sigma + np.swapaxes(Sigma, -1, -2))
    u_hat = np.einsum("kab,kb->ka", K, e)
    return float(gaussian_logpdf(u - u_hat, Sigma).sum() + gaussian_logpdf(v, R).sum())


def loglik_p4_10(Q, R, u, v, e, J) -> float:
    """(P4-10) with the time-varying :math:`\\Gamma_k` (equal to (P4-11) by Theorem 1)."""
    w = e - np.einsum("kab,kb->ka", J, u)
    Gamma = J @ Q @ np.swapaxes(J, -1, -2) + R
    return float(gaussian_logpdf(u, Q).sum() + gaussian_logpdf(v, R).sum() + gaussian_logpdf(w, R).sum()
                 - gaussian_logpdf(e, Gamma).sum())


def _stat_loglik(cov: np.ndarray, second_moment: np.ndarray, count: float) -> float:
    """:math:`\\sum_k \\log p(x_k|0,\\Sigma)` from :math:`\\hat X = \\frac1T\\sum x_kx_k^T` (P4-2); -inf off the cone."""
    try:
        chol = np.linalg.cholesky(cov)
    except np.linalg.LinAlgError:
        return -math.inf
    inv_chol = np.linalg.inv(chol)
    quad = np.sum((inv_chol @ second_moment) * inv_chol)          # trace(Sigma^-1 X)
    logdet = 2 * np.sum(np.log(np.diag(chol)))
    return -0.5 * count * (quad + logdet + len(cov) * math.log(2 * math.pi))


def loglik_constant_gamma(Q, R, J_bar, stats: SampleCovariances) -> float:
    """(P4-10) with :math:`\\Gamma_k \\approx \\Gamma = \\bar JQ\\bar J^T + R` from the sample covariances."""
    return _data_terms(Q, R, stats) - _stat_loglik(J_bar @ Q @ J_bar.T + R, stats.E, stats.count)


def loglik_time_varying(Q, R, J, stats: SampleCovariances, e: np.ndarray) -> float:
    """(P4-10) with the time-varying :math:`\\Gamma_k` (Variant I): the data terms from the sample
    covariances, :math:`\\log p(e_k|0,\\Gamma_k)` per step."""
    Gamma = J @ Q @ np.swapaxes(J, -1, -2) + R
    try:
        return _data_terms(Q, R, stats) - float(gaussian_logpdf(e, Gamma).sum())
    except np.linalg.LinAlgError:
        return -math.inf


def _data_terms(Q, R, stats: SampleCovariances) -> float:
    """The three terms of (P4-10) in u, v, w (P4-2)."""
    T = stats.count
    return _stat_loglik(Q, stats.U, T) + _stat_loglik(R, 0.5 * (stats.V + stats.W), 2 * T)


def _dcov(cov: np.ndarray, second_moment: np.ndarray, count: int) -> np.ndarray:
    """Gradient of :math:`\\sum_k \\log p(x_k|0,\\Sigma)` w.r.t. Σ: :math:`\\frac T2(\\Sigma^{-1}\\hat X\\Sigma^{-1} - \\Sigma^{-1})`."""
    inv = np.linalg.inv(cov)
    return 0.5 * count * (inv @ second_moment @ inv - inv)


def grad_constant_gamma(Q, R, J_bar, stats: SampleCovariances) -> tuple[np.ndarray, np.ndarray]:
    """:math:`\\partial/\\partial Q` and :math:`\\partial/\\partial R` of :func:`loglik_constant_gamma` (P4-2)."""
    T = stats.count
    A = -_dcov(J_bar @ Q @ J_bar.T + R, stats.E, T)
    dQ = _dcov(Q, stats.U, T) + J_bar.T @ A @ J_bar
    dR = _dcov(R, 0.5 * (stats.V + stats.W), 2 * T) + A
    return dQ, dR


def grad_time_varying(Q, R, J, stats: SampleCovariances, e: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Gradient of (P4-10) with the time-varying :math:`\\Gamma_k` (P4-1): the data terms from the
    sample covariances, the :math:`\\Gamma_k` term summed over the steps (Variant I)."""
    T = stats.count
    Gamma_inv = np.linalg.inv(J @ Q @ np.swapaxes(J, -1, -2) + R)
    g = np.einsum("kab,kb->ka", Gamma_inv, e)
    A = 0.5 * (np.einsum("ka,kb->kab", g, g) - Gamma_inv)         # d log p(e_k|0,Gamma_k) / d Gamma_k
    dQ = _dcov(Q, stats.U, T) - np.einsum("kia,kij,kjb->ab", J, A, J)
    dR = _dcov(R, 0.5 * (stats.V + stats.W), 2 * T) - A.sum(axis=0)
    return dQ, dR
