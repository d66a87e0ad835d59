"""Linear least squares with lower bounds, exactly: min ||A w + b||^2 s.t. w >= lower.

Variables with a finite lower bound are shifted to non-negative ones and solved by
Lawson–Hanson NNLS (:func:`scipy.optimize.nnls`, an exact active-set method); variables
without a bound are eliminated first by projecting onto the orthogonal complement of their
columns (their range and minimum-norm solution follow the rank rule of :mod:`methods.numerics`).
For the few dozen unknowns of a KKT relaxation this is exact and takes microseconds, unlike a
general-purpose conic solver.
"""

from __future__ import annotations

import numpy as np
from scipy.optimize import nnls

from ioc_envs import SolveError
from methods.numerics import min_norm_solve, range_basis

__all__ = ["solve_bounded_lsq"]


def solve_bounded_lsq(A: np.ndarray, b: np.ndarray, lower: np.ndarray) -> np.ndarray:
    """Minimise :math:`\\|A w + b\\|_2^2` subject to :math:`w \\ge l` (``l_i = -inf`` allowed).

    Parameters
    ----------
    A : ndarray, shape (m, n)
    b : ndarray, shape (m,)
    lower : ndarray, shape (n,)

    Returns
    -------
    ndarray, shape (n,)
        A minimiser (the minimum-norm one in the unbounded block if it is rank deficient).

    Raises
    ------
    SolveError
        If NNLS does not converge (``status="max_iter"``).
    """
    bounded = np.isfinite(lower)
    free = ~bounded
    w = np.zeros(A.shape[1])
    rhs = b + A[:, bounded] @ lower[bounded]
    A_b, A_f = A[:, bounded], A[:, free]
    # orthonormal basis of range(A_f); projecting it out eliminates the free variables
    basis = range_basis(A_f)
    if bounded.any():
        A_p, rhs_p = A_b - basis @ (basis.T @ A_b), rhs - basis @ (basis.T @ rhs)
        try:
            shift = nnls(A_p, -rhs_p, maxiter=50 * A.shape[1] + 50)[0]
        except RuntimeError as exc:
            raise SolveError(f"NNLS did not converge: {exc}", "max_iter") from None
        w[bounded] = lower[bounded] + shift
    if free.any():
        w[free] = -min_norm_solve(A_f, b + A_b @ w[bounded])
    return w
