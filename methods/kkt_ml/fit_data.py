"""The data of one kkt-ml fit: the noise model (P2-3) and the parameter cone on the unit sphere.

Math
----
**Noise model (P2-3).**  A demonstration is the optimum :math:`V` of (P2-2) from the nominal
initial state :math:`z(0)`, recorded with noise: :math:`x(0) \\sim \\mathcal N(z(0), \\Sigma_0)`
(P2-3a) and :math:`U \\sim \\mathcal N(V, \\Sigma)` (P2-3b), :math:`\\Sigma` block diagonal with
blocks :math:`\\Sigma^u_k`.  Up to constants the log-likelihoods are

.. math::

    \\log p(V | U, \\Sigma) = -\\tfrac12 \\|U - V\\|^2_{\\Sigma^{-1}}, \\qquad
    \\log p(z(0) | x(0), \\Sigma_0) = -\\tfrac12 \\|x(0) - z(0)\\|^2_{\\Sigma_0^{-1}} ,

written as residuals :math:`L_u(V - U)` and :math:`L_0(z(0) - x(0))` with information factors
:math:`L^TL = \\Sigma^{-1}`.  Several demonstrations share :math:`\\theta`; each has its own
:math:`V_d` (and :math:`z_d(0)`), and their log-likelihoods add.

**The sphere.**  The likelihood is invariant to the scale of :math:`\\theta` (so is :math:`V`).
Fixing one parameter, as P2 §6.1 does (:math:`\\theta_4 = 1`), would send the others to
infinity whenever the maximum lies on :math:`\\theta_4 = 0`, which happens for weak signals;
θ is therefore optimised on the unit sphere within the cone of admissible parameters: the
spec's lower bounds made homogeneous with its normalisation :math:`c^T\\theta = v`,
:math:`v\\theta_j - l_j c^T\\theta \\ge 0`, :math:`c^T\\theta \\ge 0`, and its PSD blocks,
:math:`\\lambda_{\\min}(Q_b(\\theta)) \\ge 0` (homogeneous as well).  The smallest eigenvalue
:math:`\\lambda_0` of :math:`Q_b(\\theta) = \\sum_i \\theta_i E_{b,i}`, with eigenvectors
:math:`v_0, v_1, \\dots`, has the derivatives (for a simple :math:`\\lambda_0`)

.. math::

    \\frac{\\partial\\lambda_0}{\\partial\\theta_i} = v_0^TE_{b,i}v_0, \\qquad
    \\frac{\\partial^2\\lambda_0}{\\partial\\theta_i\\partial\\theta_k} =
    2\\sum_{j \\ge 1} \\frac{(v_j^TE_{b,i}v_0)(v_j^TE_{b,k}v_0)}{\\lambda_0 - \\lambda_j} ,

concave, so the PSD cone is convex.  The unknowns are :math:`y = (\\theta[, z(0)])`; steps in θ
are tangent to the sphere and every point is retracted onto it.
"""

from __future__ import annotations

import dataclasses

import numpy as np
from scipy.linalg import solve_triangular

from ioc_envs import ConfigError, ProblemSpec

__all__ = ["FitData", "information_factor"]


def information_factor(cov, block: int, n_blocks: int, what: str) -> np.ndarray:
    """Matrix L with :math:`L^TL = \\Sigma^{-1}` for Σ given per block or in full.

    ``cov`` is a (block, block) covariance repeated on the diagonal (:math:`\\Sigma^u_k`, the
    same for every k) or the full (block * n_blocks)² matrix.
    """
    cov = np.asarray(cov, dtype=float)
    n = block * n_blocks
    if cov.shape == (block, block):
        cov = np.kron(np.eye(n_blocks), cov)
    if cov.shape != (n, n) or not np.isfinite(cov).all() or not np.allclose(cov, cov.T):
        raise ConfigError(f"{what} must be a symmetric ({block}, {block}) or ({n}, {n}) matrix, got "
                          f"shape {cov.shape}")
    try:
        chol = np.linalg.cholesky(cov)
    except np.linalg.LinAlgError:
        raise ConfigError(f"{what} must be positive definite") from None
    return solve_triangular(chol, np.eye(n), lower=True)  # Σ = K K^T  =>  Σ^{-1} = K^{-T} K^{-1}


@dataclasses.dataclass
class FitData:
    """Recorded inputs and initial states, the information factors and the parameter cone."""

    U: np.ndarray    # (D, n_v) recorded inputs
    x0: np.ndarray   # (D, n_x) recorded initial states
    L_u: np.ndarray  # L_u^T L_u = Σ^{-1}
    L_0: np.ndarray | None  # L_0^T L_0 = Σ_0^{-1} (Method 3), else None
    cone: np.ndarray  # (q, p): admissible parameters form the cone cone @ theta >= 0 ...
    psd: list[np.ndarray] = dataclasses.field(default_factory=list)  # ... and E_b of lambda_min(Q_b) >= 0

    @classmethod
    def from_demos(cls, problem: ProblemSpec, demos, input_cov, x0_cov, owner: str) -> FitData:
        """The data of ``demos`` with input noise ``input_cov`` and, for Method 3, ``x0_cov``
        (None for Method 2); ``owner`` names the estimator in configuration errors."""
        norm, names = problem.normalization, problem.param_names
        c = norm.coefficients(names)
        lower = problem.lower_bounds()
        # theta_j >= l_j on the normalisation c^T theta = v, made homogeneous: v theta_j - l_j c^T theta >= 0
        cone = [norm.value * np.eye(len(names))[j] - lower[j] * c for j in np.flatnonzero(np.isfinite(lower))]
        cone = np.array(cone + [c])
        cone /= np.linalg.norm(cone, axis=1, keepdims=True)
        L_u = information_factor(input_cov, problem.n_u, problem.horizon, f"{owner}: input_cov")
        L_0 = None if x0_cov is None else information_factor(x0_cov, problem.n_x, 1, f"{owner}: x0_cov")
        U = np.stack([u.reshape(-1) for _, u in demos])
        x0 = np.stack([x[0] for x, _ in demos])
        index = {name: i for i, name in enumerate(names)}
        psd = []
        for _, matrix in problem.psd_blocks:   # E_b[i] = dQ_b/dtheta_i
            E_b = np.zeros((len(names), len(matrix), len(matrix)))
            for a, row in enumerate(matrix):
                for b, name in enumerate(row):
                    E_b[index[name], a, b] = 1.0
            psd.append(E_b)
        return cls(U, x0, L_u, L_0, cone, psd)

    @property
    def n_demos(self) -> int:
        return len(self.U)

    @property
    def estimate_x0(self) -> bool:
        return self.L_0 is not None

    @property
    def n_params(self) -> int:
        return self.cone.shape[1]

    def z0(self, y: np.ndarray) -> np.ndarray:
        """Initial states (D, n_x) at y: the estimated ones (Method 3) or the recorded ones."""
        return y[self.n_params:].reshape(self.x0.shape) if self.estimate_x0 else self.x0

    def tangent_basis(self, y: np.ndarray) -> np.ndarray:
        """Orthonormal basis (p, p - 1) of the tangent space theta^⊥ of the sphere at y.

        The last p - 1 columns of the Householder reflection that maps e_1 to ±theta/|theta|.
        """
        theta = y[: self.n_params] / np.linalg.norm(y[: self.n_params])
        v = theta.copy()
        v[0] += 1.0 if theta[0] >= 0 else -1.0
        return (np.eye(len(v)) - 2.0 * np.outer(v, v) / (v @ v))[:, 1:]

    def to_tangent(self, M: np.ndarray, basis: np.ndarray) -> np.ndarray:
        """A Jacobian M (., n_y) in the tangent coordinates (xi, z0) with d theta = basis @ xi."""
        return np.hstack([M[:, : self.n_params] @ basis, M[:, self.n_params:]])

    def psd_terms(self, theta: np.ndarray) -> tuple[np.ndarray, np.ndarray, list[np.ndarray]]:
        """λ_min of every PSD block at θ, its gradients (n_blocks, p) and Hessians (p, p) (module docstring).

        Eigenvalues closer than round-off to λ_0 contribute no curvature (λ_0 is not
        differentiable there; its gradient is then one of its supergradients).
        """
        values, grads, hessians = [], [], []
        for E_b in self.psd:
            lam, vec = np.linalg.eigh(np.tensordot(theta, E_b, 1))
            a = np.einsum("aj,iab,b->ji", vec, E_b, vec[:, 0])        # a[j, i] = v_j^T E_i v_0
            gap = lam[0] - lam[1:]
            keep = gap < -1e-12 * max(np.abs(lam).max(), 1e-300)
            values.append(lam[0])
            grads.append(a[0])
            hessians.append(2.0 * (a[1:][keep].T / gap[keep]) @ a[1:][keep])
        return np.array(values), np.array(grads).reshape(-1, self.n_params), hessians

    def admissible(self, theta: np.ndarray, tol: float = 0.0) -> bool:
        """θ in the cone (lower bounds and PSD blocks) up to ``tol``."""
        return bool((self.cone @ theta >= -tol).all() and (self.psd_terms(theta)[0] >= -tol).all())

    def retract(self, y: np.ndarray) -> np.ndarray:
        """Rescale the theta block to unit norm (V and the likelihood do not change)."""
        p = self.n_params
        return np.concatenate([y[:p] / np.linalg.norm(y[:p]), y[p:]])

