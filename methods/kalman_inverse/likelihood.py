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

__all__ = ["gaussian_logpdf", "kalman_mean", "loglik_p4_10", "loglik_p4_11", "loglik_constant_gamma", "loglik_time_varying",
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


class _GammaTerms:
    """:math:`\\Gamma_k = J_kQJ_k^T + R` for all k through the 2x2 matrices :math:`M_k = Q^{-1} +
    J_k^TR^{-1}J_k` (n_u = 2): :math:`\\Gamma_k^{-1} = R^{-1} - P_kM_k^{-1}P_k^T` with
    :math:`P_k = R^{-1}J_k` (Woodbury) and :math:`|\\Gamma_k| = |R||Q||M_k|` (determinant lemma), so
    a step costs a few multiplications instead of a factorisation; written out per input column
    (row-wise products and sums are far cheaper than stacked 4x4 LAPACK calls or einsum)."""

    def __init__(self, Q, R, J, e):
        if J.shape[2] != 2:
            raise ValueError("the closed forms of Variant I are written for two inputs")
        self.R_inv = np.linalg.inv(R)
        Q_inv = np.linalg.inv(Q)
        self.J = (J[:, :, 0], J[:, :, 1])
        self.P = (self.J[0] @ self.R_inv, self.J[1] @ self.R_inv)
        n00, n01, n11 = ((self.J[i] * self.P[j]).sum(axis=1) for i, j in ((0, 0), (0, 1), (1, 1)))
        self.N = (n00, n01, n11)
        m00, m01, m11 = Q_inv[0, 0] + n00, Q_inv[0, 1] + n01, Q_inv[1, 1] + n11
        det_M = m00 * m11 - m01 ** 2
        self.M_inv = (m11 / det_M, -m01 / det_M, m00 / det_M)
        b0, b1 = (self.P[0] * e).sum(axis=1), (self.P[1] * e).sum(axis=1)
        i00, i01, i11 = self.M_inv
        mb0, mb1 = i00 * b0 + i01 * b1, i01 * b0 + i11 * b1
        self.g = e @ self.R_inv - self.P[0] * mb0[:, None] - self.P[1] * mb1[:, None]     # Gamma^-1 e
        self.positive = bool(np.all(det_M > 0))
        with np.errstate(invalid="ignore", divide="ignore"):
            self.logdet = np.linalg.slogdet(R)[1] + np.linalg.slogdet(Q)[1] + np.log(det_M)
        self.quad = (e * self.g).sum(axis=1)

    def loglik(self, n_y: int) -> float:
        """:math:`\\sum_k \\log p(e_k|0,\\Gamma_k)`."""
        return float(-0.5 * np.sum(self.quad + self.logdet + n_y * math.log(2 * math.pi)))

    def gradients(self) -> tuple[np.ndarray, np.ndarray]:
        """:math:`\\sum_k J_k^TA_kJ_k` and :math:`\\sum_k A_k` with :math:`A_k = \\tfrac12(\\Gamma_k^{-1}e_ke_k^T\\Gamma_k^{-1} - \\Gamma_k^{-1})`."""
        (P0, P1), (i00, i01, i11), (n00, n01, n11) = self.P, self.M_inv, self.N
        T = len(P0)
        PMP = (P0 * i00[:, None]).T @ P0 + (P0 * i01[:, None]).T @ P1 + (P1 * i01[:, None]).T @ P0 \
            + (P1 * i11[:, None]).T @ P1
        A = 0.5 * (self.g.T @ self.g - (T * self.R_inv - PMP))
        Jg = np.stack([(self.J[0] * self.g).sum(axis=1), (self.J[1] * self.g).sum(axis=1)], axis=1)
        # J' Gamma^-1 J = N - N M^-1 N per step (2x2, symmetric)
        a00, a01, a11 = n00 * i00 + n01 * i01, n00 * i01 + n01 * i11, n01 * i01 + n11 * i11   # N M^-1
        c00, c01, c11 = n00 - (a00 * n00 + a01 * n01), n01 - (a00 * n01 + a01 * n11), n11 - (
            (n01 * i00 + n11 * i01) * n01 + a11 * n11)
        JGJ = np.array([[c00.sum(), c01.sum()], [c01.sum(), c11.sum()]])
        return 0.5 * (Jg.T @ Jg - JGJ), A


def kalman_mean(Q, R, J, e) -> np.ndarray:
    """:math:`\\hat u_k = K_ke_k = QJ_k^T\\Gamma_k^{-1}e_k` (P4-6d) for all k, rows (T, n_u), through the
    2x2 closed forms of :class:`_GammaTerms` (``kalman_gain``'s eigenproblem per step is not needed
    for the moderate :math:`J_k` of recorded drives)."""
    g = _GammaTerms(Q, R, J, e).g                                              # Gamma_k^-1 e_k
    return np.einsum("kab,ka->kb", J, g) @ Q


def loglik_time_varying(Q, R, J, stats: SampleCovariances, e: np.ndarray) -> float:
    """(P4-10) with the time-varying :math:`\\Gamma_k` (Variant I): the data terms from the sample
    covariances, :math:`\\log p(e_k|0,\\Gamma_k)` per step (:class:`_GammaTerms`)."""
    data = _data_terms(Q, R, stats)
    if not math.isfinite(data):
        return -math.inf
    terms = _GammaTerms(Q, R, J, e)
    return data - terms.loglik(e.shape[1]) if terms.positive else -math.inf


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
    JAJ, A = _GammaTerms(Q, R, J, e).gradients()                 # d log p(e_k|0,Gamma_k) / d Gamma_k summed
    dQ = _dcov(Q, stats.U, T) - JAJ
    dR = _dcov(R, 0.5 * (stats.V + stats.W), 2 * T) - A
    return dQ, dR
