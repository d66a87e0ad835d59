"""The constraint sets :math:`\\mathcal C_Q, \\mathcal C_R` of (P4-13b) and the projection of Algorithm P4-1.

P4 §10.1: Q diagonal, :math:`Q = Q^T \\succeq \\epsilon_\\lambda I`, :math:`R = R^T \\succeq
\\epsilon_\\lambda I` with :math:`\\epsilon_\\lambda = 10^{-3}`, and :math:`r_{12} = r_{13} = r_{14} = 0`
(the centerline requirement independent of the others).  The projection (line 8 of
Algorithm P4-1) symmetrises, sets the structural zeros and clips the eigenvalues,
:math:`\\text{proj}(X) = V\\text{diag}(\\max(\\epsilon_\\lambda, \\lambda_i))V^T`.  A pattern of zeros
that makes the matrix block diagonal is kept by the eigenvalue clipping, so for these sets
the composition is the Euclidean projection onto the intersection.
"""

from __future__ import annotations

import dataclasses
import functools

import numpy as np

__all__ = ["CovarianceSet", "EPS_LAMBDA", "q_set", "r_set"]

EPS_LAMBDA = 1e-3


@dataclasses.dataclass(frozen=True, eq=False)
class CovarianceSet:
    """Symmetric matrices with a fixed zero pattern and eigenvalues at least ``eps``.

    Parameters
    ----------
    free : ndarray of bool, shape (n, n)
        Symmetric mask of the entries that may be non-zero.
    eps : float
        Smallest eigenvalue :math:`\\epsilon_\\lambda`.
    """

    free: np.ndarray
    eps: float = EPS_LAMBDA

    @functools.cached_property
    def diagonal(self) -> bool:
        """Whether the pattern allows the diagonal only (then the projection clips the diagonal)."""
        return not (self.free & ~np.eye(len(self.free), dtype=bool)).any()

    def project(self, X: np.ndarray) -> np.ndarray:
        return self.project_spectrum(X)[0]

    def project_spectrum(self, X: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The projection of X and its eigenvalues and eigenvectors (the clipped spectrum)."""
        if self.diagonal:
            vals = np.maximum(np.diag(X), self.eps)
            return np.diag(vals), vals, np.eye(len(vals))
        X = np.where(self.free, 0.5 * (X + X.T), 0.0)
        vals, vecs = np.linalg.eigh(X)
        vals = np.maximum(vals, self.eps)
        return (vecs * vals) @ vecs.T, vals, vecs

    def restrict(self, G: np.ndarray) -> np.ndarray:
        """A gradient restricted to the free entries (the tangent space of the zero pattern)."""
        return np.where(self.free, G, 0.0)


def q_set(n_u: int = 2) -> CovarianceSet:
    """:math:`\\mathcal C_Q`: diagonal, :math:`\\succeq \\epsilon_\\lambda I`."""
    return CovarianceSet(np.eye(n_u, dtype=bool))


def r_set(n_y: int = 4) -> CovarianceSet:
    """:math:`\\mathcal C_R`: :math:`r_{1j} = 0` for j > 1, :math:`\\succeq \\epsilon_\\lambda I`."""
    free = np.ones((n_y, n_y), dtype=bool)
    free[0, 1:] = free[1:, 0] = False
    return CovarianceSet(free)
