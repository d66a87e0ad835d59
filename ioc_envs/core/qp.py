"""Exact primal active-set solver for small strictly convex box-constrained QPs.

.. math::

    \\min_x \\tfrac12 x^T H x + f^T x \\quad \\text{s.t.} \\quad l \\le x \\le u

This is the expert's QP for linear dynamics, quadratic cost and input bounds (P2-2 with
P2-18a).  For the tens of variables of the thesis problems a dense active-set method is
exact to machine precision (active bounds are met exactly, which the active-set rule of
Method 1 relies on) and runs in microseconds, far below the overhead of a modelling layer.

Algorithm (Nocedal & Wright, *Numerical Optimization*, Alg. 16.3 specialised to bounds):
start from the projection of the unconstrained minimiser, minimise over the free variables
with the others fixed at their bounds, step to the first blocking bound, and release the
bound with the most negative multiplier once the subspace minimiser is reached.
"""

from __future__ import annotations

import numpy as np

from ioc_envs.errors import SolveError

__all__ = ["solve_box_qp"]


def solve_box_qp(H: np.ndarray, f: np.ndarray, lb: np.ndarray, ub: np.ndarray,
                 *, max_iter: int | None = None, tol: float = 1e-12):
    """Solve a strictly convex box-constrained QP exactly.

    Parameters
    ----------
    H : ndarray, shape (n, n)
        Symmetric positive definite Hessian.
    f : ndarray, shape (n,)
        Linear term.
    lb, ub : ndarray, shape (n,)
        Bounds (``±inf`` allowed), ``lb <= ub``.
    max_iter : int, optional
        Iteration cap, default ``10 * n + 10``.
    tol : float
        Relative tolerance on multipliers and step lengths.

    Returns
    -------
    x : ndarray, shape (n,)
        Minimiser; variables at a bound equal it exactly.
    mu : ndarray, shape (n,)
        Bound multipliers, positive at an active upper bound and negative at an active lower
        bound, so that ``H x + f + mu = 0``.
    iterations : int

    Raises
    ------
    SolveError
        ``status="nonconvex"`` if ``H`` is not positive definite, ``"nonfinite"`` if ``H`` or
        ``f`` holds NaN or infinity, ``"max_iter"`` on the cap.
    """
    n = len(f)
    if not (np.isfinite(H).all() and np.isfinite(f).all()):
        raise SolveError("QP data are not finite (NaN or inf in the Hessian or linear term)", "nonfinite")
    try:
        np.linalg.cholesky(H)
    except np.linalg.LinAlgError:
        raise SolveError("QP Hessian is not positive definite (nonconvex parameters?)", "nonconvex") from None
    x = np.clip(np.linalg.solve(H, -f), lb, ub)
    at_lo, at_hi = x <= lb, x >= ub
    scale = 1.0 + np.abs(f).max(initial=0.0)
    for it in range(max_iter or 10 * n + 10):
        free = ~(at_lo | at_hi)
        x_target = x.copy()
        if free.any():
            rhs = -(f[free] + H[np.ix_(free, ~free)] @ x[~free])
            x_target[free] = np.linalg.solve(H[np.ix_(free, free)], rhs)
        step = x_target - x
        if np.abs(step).max(initial=0.0) <= tol * (1.0 + np.abs(x).max(initial=0.0)):
            grad = H @ x + f
            mult = np.where(at_lo, grad, np.where(at_hi, -grad, np.inf))  # must be >= 0
            j = int(np.argmin(mult))
            if mult[j] >= -tol * scale:
                return x, -grad * ~free, it
            at_lo[j] = at_hi[j] = False
            continue
        # ratio test: longest feasible step along `step`, blocking bound becomes active
        with np.errstate(divide="ignore", invalid="ignore"):
            alpha = np.where(step > 0, (ub - x) / step, np.where(step < 0, (lb - x) / step, np.inf))
        alpha[~free] = np.inf
        j = int(np.argmin(alpha))
        if alpha[j] >= 1.0:
            x = x_target
        else:
            x = x + alpha[j] * step
            if step[j] > 0:
                x[j], at_hi[j] = ub[j], True
            else:
                x[j], at_lo[j] = lb[j], True
    raise SolveError(f"box QP did not converge in {max_iter or 10 * n + 10} iterations", "max_iter")
