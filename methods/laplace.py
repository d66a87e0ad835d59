"""The Laplace log-likelihood of locally optimal data, shared by ``ml-finite-horizon`` and ``maxent-local``.

Math
----
A cost (or negative reward) :math:`J_\\theta(U)` linear in θ is expanded to second order
around each demonstrated input sequence :math:`U^d`, with gradient and Hessian

.. math::

    g_d = \\nabla_U J_\\theta(U^d) = G_d\\theta, \\qquad
    A_d = \\nabla^2_U J_\\theta(U^d) = \\textstyle\\sum_k \\theta_k H_{d,k} ,

so that the Gaussian integral of :math:`\\exp(-J_\\theta)` gives the log-likelihood (P1 §3.1
[18]; eq. (9) of thesis chapter IV [41])

.. math::

    \\ell(\\theta) = \\sum_d -\\tfrac12\\, g_d^T A_d^{-1} g_d + \\tfrac12 \\log\\det A_d
        - \\tfrac{n_d}{2}\\log 2\\pi ,                                                 \\tag{9}

defined where every :math:`A_d \\succ 0`.  With :math:`s = A^{-1}g` and
:math:`Z_k = G_{:,k} - H_k s` (one demonstration):

.. math::

    \\partial_{\\theta_k}\\ell = -G_{:,k}^T s + \\tfrac12 s^T H_k s
        + \\tfrac12\\operatorname{tr}(A^{-1}H_k), \\qquad
    \\partial^2_{\\theta_k\\theta_l}\\ell = -Z_k^T A^{-1} Z_l
        - \\tfrac12\\operatorname{tr}(A^{-1}H_k A^{-1}H_l) .

Both terms of the Hessian are negative semidefinite: :math:`\\ell` is concave in θ on
:math:`\\{A_d \\succ 0\\}` (a matrix-fractional term and a log-determinant).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from scipy.linalg import solve_triangular

__all__ = ["laplace_factors", "laplace_log_likelihood"]

#: a Cholesky factor whose smallest diagonal entry is below this fraction of its largest is
#: treated as singular (outside the domain)
SINGULAR = 1e-7


def laplace_factors(theta: np.ndarray, terms: Sequence[tuple[np.ndarray, np.ndarray]]):
    """Cholesky factors of every :math:`A_d(\\theta)`, or None outside the domain of (9).

    Pass them to :func:`laplace_log_likelihood` to evaluate it (and later its derivatives at
    the same ``theta``) without factorising again.
    """
    theta = np.asarray(theta, dtype=float)
    factors = []
    for G, H in terms:
        if len(G) == 0:       # nothing to integrate over
            factors.append(None)
            continue
        try:
            L = np.linalg.cholesky(np.tensordot(theta, H, 1))
        except np.linalg.LinAlgError:
            return None
        diag = np.diag(L)
        if not diag.min() > SINGULAR * diag.max():
            return None
        factors.append(L)
    return factors


def laplace_log_likelihood(theta: np.ndarray, terms: Sequence[tuple[np.ndarray, np.ndarray]], order: int = 2,
                           factors=None):
    """(9) summed over demonstrations, with its gradient and Hessian in ``theta``.

    Parameters
    ----------
    theta : ndarray, shape (p,)
    terms : sequence of (G, H)
        Per demonstration, ``G`` of shape (n_d, p) and ``H`` of shape (p, n_d, n_d) (symmetric
        slices), restricted to the inputs the likelihood integrates over; ``n_d`` may differ.
    order : {0, 1, 2}
        Return the value only (0), ``(value, gradient)`` (1) or ``(value, gradient, hessian)`` (2).
    factors : list, optional
        :func:`laplace_factors` at ``theta``, if already computed.

    Returns
    -------
    float or tuple or None
        None where some :math:`A_d(\\theta)` is not (numerically) positive definite.
    """
    theta = np.asarray(theta, dtype=float)
    if factors is None:
        factors = laplace_factors(theta, terms)
        if factors is None:
            return None
    p = len(theta)
    value, grad, hess = 0.0, np.zeros(p), np.zeros((p, p))
    for (G, H), L in zip(terms, factors):
        if L is None:
            continue
        g = G @ theta
        z = solve_triangular(L, g, lower=True)
        value += -0.5 * z @ z + np.log(np.diag(L)).sum() - 0.5 * len(g) * np.log(2 * np.pi)
        if order == 0:
            continue
        L_inv = solve_triangular(L, np.eye(len(g)), lower=True)
        A_inv = L_inv.T @ L_inv
        s = A_inv @ g
        hs = H @ s                                                     # (p, n): H_k s
        grad += -(G.T @ s) + 0.5 * hs @ s + 0.5 * np.einsum("vw,kwv->k", A_inv, H)
        if order == 1:
            continue
        Z = G.T - hs                                                   # (p, n)
        M = A_inv @ H                                                  # (p, n, n): A^-1 H_k
        hess += -(Z @ A_inv @ Z.T) - 0.5 * np.einsum("kij,lji->kl", M, M)
    if order == 0:
        return value
    if order == 1:
        return value, grad
    return value, grad, 0.5 * (hess + hess.T)
