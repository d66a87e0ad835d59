"""A projected Newton solver of the constant-Γ MAP problem (P4-13) of Variants II and III.

Variants II and III maximise, over :math:`(Q, R) \\in \\mathcal C_Q \\times \\mathcal C_R` (P4-13b),

.. math::

    c(Q, R) = \\ell(Q; \\hat U, T) + \\ell(R; \\tfrac12(\\hat V + \\hat W), 2T) - \\ell(\\Gamma; \\hat E, T)
              + \\log p(Q, R | Q^c, R^c),  \\qquad \\Gamma = \\bar JQ\\bar J^T + R,

with :math:`\\ell(\\Sigma; X, n) = -\\tfrac n2(\\text{tr}\\,\\Sigma^{-1}X + \\log|\\Sigma| + d\\log 2\\pi)`
(P4-10 with P4-2 and P4-15) and the prior (P4-12).  Algorithm P4-1 climbs this objective by
projected gradient steps (:mod:`.projected_gradient`) — hundreds of them, because the
structural belief (:math:`\\sigma_s^2 = 1/T`) and the likelihood have curvatures of very
different sizes.  The objective depends on the data only through constant-size statistics, so
its exact Hessian is small dense algebra, and Newton's method reaches the same maximiser in
about ten steps.

**Parameters.**  :math:`p` holds the free entries :math:`X_{ij}, i \\le j` of Q and R (the zero
patterns of :mod:`.constraints`: 2 + 7 numbers); :math:`\\text{vec}(X) = A_Xp` with a 0/1 matrix
:math:`A_X` that fills both :math:`(i,j)` and :math:`(j,i)`, and :math:`\\text{vec}(\\Gamma) =
(\\bar J\\otimes\\bar J)\\text{vec}(Q) + \\text{vec}(R)` (row-major vec).  With
:math:`P = \\Sigma^{-1}`, :math:`M = PXP`,

.. math::

    \\frac{\\partial\\ell}{\\partial\\text{vec}\\Sigma} = \\tfrac n2\\text{vec}(M - P), \\qquad
    \\frac{\\partial^2\\ell}{\\partial\\text{vec}\\Sigma^2} = \\tfrac n2\\big(P\\otimes P - P\\otimes M - M\\otimes P\\big)

(on symmetric directions), and the priors are quadratic in p.

**Constraints** :math:`X \\succeq \\epsilon_\\lambda I`: a projected Newton method in the manner of
Bertsekas (1982, "Projected Newton methods for optimization problems with simple
constraints"), with eigenvalues in place of bounds.  At p the eigenvalues of Q and R at the
floor (within :data:`ACTIVE_TOL`) whose increase the gradient opposes are *active*; with
:math:`X = \\sum_i\\lambda_iv_iv_i^T`, :math:`d\\lambda_i = v_i^TdXv_i = c_i^Tdp`.  The Newton step is taken
on the null space Z of the active :math:`c_i`, :math:`d = Z(-Z^T\\tilde HZ)^{-1}Z^Tg`, where
:math:`\\tilde H` is the Hessian of the Lagrangian — :math:`\\nabla^2c + \\sum_i\\mu_i\\nabla^2\\lambda_i`, with the
multipliers :math:`\\mu_i \\ge 0` of :math:`g + \\sum_i\\mu_ic_i = 0` (least squares) and the eigenvalue
curvature of :meth:`ConstantGammaProblem.floors`, without which steps that rotate a floored
eigenvector overshoot — with its (Jacobi-scaled) eigenvalues replaced by
:math:`-\\max(|\\lambda|,\\delta)` — the objective is not concave everywhere, and the curvature of a
floor the objective presses on (up to ~1e20 at :math:`r_{11} \\to \\epsilon_\\lambda`) would drown the
others without the scaling.  The step follows the projected arc :math:`\\text{proj}(p + td)` (the
projection of Algorithm P4-1, :mod:`.constraints`) with t halved until the Armijo condition
:math:`c^+ - c \\ge 10^{-4}\\,g^T(p^+ - p)` of Algorithm P4-1's projected form holds.  A run is
``converged`` when the Newton decrement :math:`\\tfrac12 g^Td` falls below :data:`DECREMENT_TOL` · T
(the objective is a sum of T terms): no ascent is left on the active face, and the active floors are held by the
gradient's sign (the KKT conditions).  Tests compare the maximiser with Algorithm P4-1 run to
convergence and with :func:`scipy.optimize.minimize` on the same objective.
"""

from __future__ import annotations

import math

import numpy as np

from methods.kalman_inverse.constraints import CovarianceSet
from methods.kalman_inverse.priors import Prior
from methods.kalman_inverse.projected_gradient import AscentResult
from methods.kalman_inverse.statistics import SampleCovariances

__all__ = ["ConstantGammaProblem", "newton_ascent", "ACTIVE_TOL", "ARMIJO", "DECREMENT_TOL"]

#: an eigenvalue within this of the floor counts as at the floor
ACTIVE_TOL = 1e-9
ARMIJO = 1e-4
DECREMENT_TOL = 1e-10
_LOG_2PI = math.log(2 * math.pi)


def _basis(free: np.ndarray) -> np.ndarray:
    """:math:`A` with :math:`\\text{vec}(X) = Ap` for the free entries :math:`i \\le j` of a symmetric pattern."""
    n = len(free)
    rows, cols = np.nonzero(np.triu(free))
    A = np.zeros((n * n, len(rows)))
    A[rows * n + cols, np.arange(len(rows))] = 1.0
    A[cols * n + rows, np.arange(len(rows))] = 1.0
    return A


class ConstantGammaProblem:
    """The objective :math:`c(p)` of the module docstring with its gradient and Hessian.

    Parameters
    ----------
    stats : SampleCovariances
        :math:`\\hat U, \\hat V, \\hat W, \\hat E` and T.
    J_bar : ndarray, shape (n_y, n_u)
        The constant :math:`\\bar J` of :math:`\\Gamma`.
    prior : Prior
        The beliefs (P4-12) (variances None: off).
    q_set, r_set : CovarianceSet
        :math:`\\mathcal C_Q, \\mathcal C_R`.
    """

    def __init__(self, stats: SampleCovariances, J_bar: np.ndarray, prior: Prior, q_set: CovarianceSet,
                 r_set: CovarianceSet):
        self.stats, self.prior, self.sets = stats, prior, (q_set, r_set)
        self.n_u, self.n_y = len(q_set.free), len(r_set.free)
        self.A_Q, self.A_R = _basis(q_set.free), _basis(r_set.free)
        self._upper = [np.nonzero(np.triu(cset.free)) for cset in (q_set, r_set)]
        self.m_Q = self.A_Q.shape[1]
        K = np.kron(J_bar, J_bar)
        self.L_Gamma = np.hstack([K @ self.A_Q, self.A_R])                     # vec(Gamma) = L p
        self.L_Q = np.hstack([self.A_Q, np.zeros((self.n_u ** 2, self.A_R.shape[1]))])
        self.L_R = np.hstack([np.zeros((self.n_y ** 2, self.m_Q)), self.A_R])
        # the three Gaussian terms as one stack of n_y x n_y matrices, Q padded with the identity
        # (zero second moment: the padding adds nothing but a constant, removed by `dims`)
        n = self.n_y
        pad = np.zeros((n * n, self.n_u ** 2))
        pad[(np.arange(self.n_u)[:, None] * n + np.arange(self.n_u)).ravel(), np.arange(self.n_u ** 2)] = 1.0
        L_stack = np.stack([pad @ self.L_Q, self.L_R, self.L_Gamma])                  # (3, n^2, m)
        L_stack_T = np.ascontiguousarray(np.swapaxes(L_stack, 1, 2))
        self.L_flat = L_stack.reshape(3 * n * n, -1)                # vec of the whole stack = L_flat p
        self.L_flat_T = np.ascontiguousarray(self.L_flat.T)
        m = self.L_Gamma.shape[1]
        # the symmetric directions E_a (3, m, n, n) of each term: d stack_k / d p_a
        self.directions = L_stack_T.reshape(3, m, n, n)
        self.moments = np.zeros((3, n, n))
        self.moments[0, :self.n_u, :self.n_u] = stats.U
        self.moments[1], self.moments[2] = 0.5 * (stats.V + stats.W), stats.E
        self.padding = np.zeros((3, n, n))
        self.padding[0] = np.diag(np.r_[np.zeros(self.n_u), np.ones(n - self.n_u)])
        # c = l(Q; U, T) + l(R; S, 2T) - l(Gamma; E, T): signed halves of the counts, and the dimensions
        self.halves = np.array([0.5, 1.0, -0.5]) * stats.count
        self.dims = np.array([self.n_u, n, n])
        self.weighted_directions = np.ascontiguousarray(                      # (m, 3 n^2): h_k vec(E_a) per term
            (self.halves[:, None, None] * L_stack_T).transpose(1, 0, 2).reshape(m, -1))
        # the prior is quadratic in p: 1/2 p'Hp + b'p + k, from t_c = L_c p - vec(Q^c, R^c), t_s = B p
        self.prior_hess, self.prior_lin, self.prior_const = np.zeros((m, m)), np.zeros(m), 0.0
        if prior.sigma_c2 is not None:
            L_c = np.vstack([self.L_Q, self.L_R])
            common = np.concatenate([prior.Q_common.ravel(), prior.R_common.ravel()])
            self.prior_hess -= L_c.T @ L_c / prior.sigma_c2
            self.prior_lin += L_c.T @ common / prior.sigma_c2
            self.prior_const -= common @ common / (2 * prior.sigma_c2)
        if prior.sigma_s2 is not None:
            B_s = self.L_Gamma - 2 * self.L_R                                 # vec(J Q J' - R) = B p
            self.prior_hess -= B_s.T @ B_s / prior.sigma_s2

    def pack(self, Q: np.ndarray, R: np.ndarray) -> np.ndarray:
        """p from (Q, R) (the free entries, i <= j)."""
        return np.concatenate([Q[self._upper[0]], R[self._upper[1]]])

    def unpack(self, p: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        return (self.A_Q @ p[:self.m_Q]).reshape(self.n_u, self.n_u), (self.A_R @ p[self.m_Q:]).reshape(self.n_y,
                                                                                                      self.n_y)

    def evaluate(self, p: np.ndarray, *, derivatives: bool = True):
        """:math:`c(p)` and, with ``derivatives``, its gradient and Hessian in p; None off the cones."""
        n = self.n_y
        stack = (self.L_flat @ p).reshape(3, n, n) + self.padding
        try:
            chol = np.linalg.cholesky(stack)
        except np.linalg.LinAlgError:
            return None
        P = np.linalg.inv(stack)
        logdet = 2 * np.log(np.diagonal(chol, axis1=1, axis2=2)).sum(axis=1)
        terms = (P * self.moments).sum(axis=(1, 2)) + logdet + self.dims * _LOG_2PI
        prior_grad = self.prior_hess @ p + self.prior_lin
        value = float(-self.halves @ terms + 0.5 * (prior_grad + self.prior_lin) @ p + self.prior_const)
        if not derivatives:
            return value
        M = P @ self.moments @ P
        h = self.halves[:, None, None]
        grad = self.L_flat_T @ (h * (M - P)).ravel() + prior_grad
        # vec(E_a)'(P (x) P - P (x) M - M (x) P)vec(E_b) = <E_a, P E_b (P - 2M)> for symmetric E_a, E_b
        Y = P[:, None] @ self.directions @ (P - 2 * M)[:, None]                # (3, m, n, n)
        hess = self.weighted_directions @ Y.transpose(1, 0, 2, 3).reshape(len(p), -1).T + self.prior_hess
        return value, grad, hess

    def project(self, p: np.ndarray) -> np.ndarray:
        """The projection of Algorithm P4-1 (line 8, :mod:`.constraints`) in p."""
        return self.project_spectra(p)[0]

    def project_spectra(self, p: np.ndarray) -> tuple[np.ndarray, list[tuple[np.ndarray, np.ndarray]]]:
        """:meth:`project`, and the eigenvalues and eigenvectors of the projected Q and R (for :meth:`floors`)."""
        (Q, *spectrum_Q), (R, *spectrum_R) = (cset.project_spectrum(X) for cset, X in zip(self.sets, self.unpack(p)))
        return self.pack(Q, R), [spectrum_Q, spectrum_R]

    def floors(self, p: np.ndarray, grad: np.ndarray, tol: float,
               spectra: list[tuple[np.ndarray, np.ndarray]]) -> tuple[np.ndarray, list[np.ndarray]]:
        """The active floors of the module docstring: rows :math:`c_i` with :math:`d\\lambda_i = c_i^Tdp`,
        shape (k, m), and the Hessians :math:`\\nabla^2\\lambda_i` in p,
        :math:`2\\sum_{j}(v_j^TE_av_i)(v_j^TE_bv_i)/(\\lambda_i - \\lambda_j)` over the eigenvalues j above
        the floor (:math:`E_a` the symmetric basis matrix of parameter a).  ``spectra``: the
        eigensystems of Q and R at p (from the :meth:`project_spectra` that produced p)."""
        normals, curvatures, offset = [], [], 0
        for (vals, vecs), cset, (rows, cols) in zip(spectra, self.sets, self._upper):
            at_floor = vals <= cset.eps + tol
            for i in np.nonzero(at_floor)[0]:
                v = vecs[:, i]
                normal = np.where(rows == cols, 1.0, 2.0) * v[rows] * v[cols]
                if grad[offset:offset + len(rows)] @ (v[rows] * v[cols]) >= 0:
                    continue                                   # c would raise lambda_i: not held
                row = np.zeros_like(p)
                row[offset:offset + len(rows)] = normal
                # v_j' E_a v_i for E_a = e_r e_c' + e_c e_r' (halved on the diagonal)
                W = vecs[rows, :] * v[cols, None] + vecs[cols, :] * v[rows, None]
                W[rows == cols] *= 0.5
                above = ~at_floor
                block = 2 * (W[:, above] / (vals[i] - vals[above])) @ W[:, above].T
                curvature = np.zeros((len(p), len(p)))
                curvature[offset:offset + len(rows), offset:offset + len(rows)] = block
                normals.append(row)
                curvatures.append(curvature)
            offset += len(rows)
        return np.array(normals).reshape(-1, len(p)), curvatures


def _newton_direction(grad: np.ndarray, hess: np.ndarray, normals: np.ndarray) -> np.ndarray:
    """The Newton direction :math:`Z(-Z^T\\tilde HZ)^{-1}Z^Tg` on the null space Z of the active floors'
    normals, with the eigenvalues of the Jacobi-scaled reduced Hessian replaced by
    :math:`-\\max(|\\lambda|, \\delta)` (the objective is not concave everywhere)."""
    if len(normals):
        q, _ = np.linalg.qr(normals.T, mode="complete")
        Z = q[:, len(normals):]
        H, g = Z.T @ hess @ Z, Z.T @ grad
    else:
        Z, H, g = None, hess, grad
    diag = np.abs(np.diag(H))
    scale = 1.0 / np.sqrt(np.where(diag > 0, diag, 1.0))
    vals, vecs = np.linalg.eigh(0.5 * (H + H.T) * np.outer(scale, scale))
    vals = np.maximum(np.abs(vals), 1e-12 * max(1.0, np.abs(vals).max()))
    d = scale * (vecs @ ((vecs.T @ (scale * g)) / vals))
    return d if Z is None else Z @ d


def newton_ascent(problem: ConstantGammaProblem, Q0: np.ndarray, R0: np.ndarray, *,
                  max_iter: int = 200) -> AscentResult:
    """Maximise :math:`c` over :math:`\\mathcal C_Q \\times \\mathcal C_R` from (Q0, R0) (module docstring).

    Parameters
    ----------
    problem : ConstantGammaProblem
    Q0, R0 : ndarray
        Start (the common matrices), projected first.
    max_iter : int
        Cap on the Newton steps.

    Returns
    -------
    AscentResult
        ``iterations`` counts Newton steps; ``converged``: the Newton decrement fell below
        :data:`DECREMENT_TOL` · T.
    """
    p, spectra = problem.project_spectra(problem.pack(Q0, R0))
    converged, it = False, 0
    value, grad, hess = problem.evaluate(p)
    while it < max_iter:
        normals, curvatures = problem.floors(p, grad, ACTIVE_TOL, spectra)
        if len(normals):                 # the Lagrangian's Hessian: multipliers from grad + C' mu = 0
            multipliers = np.maximum(np.linalg.lstsq(normals.T, -grad, rcond=None)[0], 0.0)
            hess = hess + sum(m * H for m, H in zip(multipliers, curvatures))
        d = _newton_direction(grad, hess, normals)
        if 0.5 * float(grad @ d) <= DECREMENT_TOL * problem.stats.count:
            converged = True
            break
        t = 1.0
        while t > 1e-12:
            trial, trial_spectra = problem.project_spectra(p + t * d)
            ascent = float(grad @ (trial - p))
            new = problem.evaluate(trial) if ascent > 0 else None    # with the derivatives the next step needs
            if new is not None and new[0] - value >= ARMIJO * ascent:
                break
            t *= 0.5
        else:
            break                        # no ascent along the projected Newton arc
        p, spectra, it = trial, trial_spectra, it + 1
        value, grad, hess = new
    Q, R = problem.unpack(p)
    return AscentResult(Q, R, float(value), it, converged)
