"""Algorithm P4-1: projected gradient ascent on (P4-14) with backtracking.

.. code-block:: text

    1:  Q^0 = Q^c, R^0 = R^c, l = 1, i = 0
    2:  while l >= eps                                   (eps = 1e-8)
    3:      dQ, dR <- getGrad
    4:      while c(xi^i) - c(xi^i + l grad c) > -(l/2) |grad c|^2
    5:          l <- gamma l                             (gamma = 0.7)
    7:      Q = Q^i + l dQ;  R = R^i + l dR
    8:      Q^{i+1}, R^{i+1} <- project(Q, R)
    9:      l <- l / gamma^{n_alpha},  i <- i + 1        (n_alpha = 3)

Line 4 is evaluated at the projected trial point :math:`\\xi^+ = \\text{proj}(\\xi + l\\,d)`
(the objective is undefined off the cone), with :math:`(l/2)|\\nabla c|^2` written as
:math:`\\tfrac12\\langle\\nabla c, \\xi^+ - \\xi\\rangle` — the same number where the projection
is inactive and :math:`d = \\nabla c`, the Armijo condition of projected and preconditioned
gradient methods otherwise.  The gradient is restricted to the free entries of the
constraint sets (:mod:`.constraints`).

**Metric.**  With the plain gradient (``precondition=None``, the thesis' line 3) the step
is in the units of the entries; the gradient in :math:`q_{22}` (steering rate, variance
~1e-3) is ~1e6 times that in :math:`q_{11}` (acceleration, ~10), and on 30 min of data the
backtracking rejects every trial step down to :math:`l < 10^{-8}` from the common matrices
(measured: zero accepted steps).  :func:`curvature_preconditioner` divides the gradient by
an approximate curvature of (P4-14): for a Gaussian log-likelihood of T samples,
:math:`\\tfrac T2\\Sigma^{-1}\\otimes\\Sigma^{-1}` (the Fisher metric), plus a constant
:math:`\\kappa` for the quadratic priors (P4-12); in the eigenbasis
:math:`\\Sigma = V\\Lambda V^T` this operator is diagonal, so
:math:`d = V\\big[(V^TGV)_{ij} / (\\tfrac{T}{2\\lambda_i\\lambda_j} + \\kappa)\\big]V^T`, restricted
to the free entries again — an ascent direction; without priors :math:`l = 1` steps a
Gaussian log-likelihood to its sample covariance.

The loop ends when the backtracking drives :math:`l` below :math:`\\epsilon` (no ascent
left: ``converged``) or after ``max_iter`` accepted steps.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable

import numpy as np

from methods.kalman_inverse.constraints import CovarianceSet

__all__ = ["AscentResult", "projected_gradient_ascent", "curvature_preconditioner"]


@dataclasses.dataclass
class AscentResult:
    Q: np.ndarray
    R: np.ndarray
    value: float
    iterations: int
    converged: bool


def projected_gradient_ascent(objective: Callable, gradient: Callable, Q0: np.ndarray, R0: np.ndarray,
                              q_set: CovarianceSet, r_set: CovarianceSet, *, gamma: float = 0.7, n_alpha: int = 3,
                              eps: float = 1e-8, max_iter: int = 20000,
                              precondition: Callable | None = None) -> AscentResult:
    """Maximise ``objective(Q, R)`` over :math:`\\mathcal C_Q \\times \\mathcal C_R` (Algorithm P4-1).

    Parameters
    ----------
    objective, gradient : callable
        ``c(Q, R) -> float`` and ``(Q, R) -> (dQ, dR)``.
    Q0, R0 : ndarray
        Start (line 1: the common matrices), projected first.
    q_set, r_set : CovarianceSet
    gamma, n_alpha, eps : float, int, float
        Backtracking factor, growth exponent and final step of Algorithm P4-1.
    max_iter : int
        Cap on accepted steps.
    precondition : callable, optional
        ``(Q, R, dQ, dR) -> (dQ, dR)``, e.g. :func:`curvature_preconditioner`; ``None``: the plain gradient.
    """
    Q, R = q_set.project(Q0), r_set.project(R0)
    c, step, it = objective(Q, R), 1.0, 0
    while step >= eps and it < max_iter:
        dQ, dR = gradient(Q, R)
        gQ, gR = q_set.restrict(dQ), r_set.restrict(dR)
        if precondition is None:
            dQ, dR = gQ, gR
        else:
            dQ, dR = precondition(Q, R, gQ, gR)
            dQ, dR = q_set.restrict(dQ), r_set.restrict(dR)
        while step >= eps:
            Qn, Rn = q_set.project(Q + step * dQ), r_set.project(R + step * dR)
            ascent = np.sum(gQ * (Qn - Q)) + np.sum(gR * (Rn - R))
            cn = objective(Qn, Rn)
            if ascent > 0 and cn - c >= 0.5 * ascent:
                break
            step *= gamma
        if step < eps:
            break
        Q, R, c = Qn, Rn, cn
        step, it = step / gamma ** n_alpha, it + 1
    return AscentResult(Q, R, float(c), it, step < eps)


def _divide(S: np.ndarray, G: np.ndarray, half_count: float, kappa: float) -> np.ndarray:
    vals, vecs = np.linalg.eigh(S)
    return vecs @ ((vecs.T @ G @ vecs) / (half_count / np.outer(vals, vals) + kappa)) @ vecs.T


def curvature_preconditioner(count: int, kappa_q: float = 0.0, kappa_r: float = 0.0) -> Callable:
    """The preconditioner of the module docstring for T = ``count`` samples and prior curvatures."""
    half = 0.5 * count

    def precondition(Q, R, gQ, gR):
        return _divide(Q, gQ, half, kappa_q), _divide(R, gR, half, kappa_r)

    return precondition
