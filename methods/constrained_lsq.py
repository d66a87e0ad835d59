"""Linear least squares with linear inequality constraints (LSI), exactly, via LDP and NNLS.

.. math::

    \\min_x \\; \\tfrac12 \\|E x - f\\|_2^2 \\quad \\text{s.t.} \\quad G x \\ge h

with :math:`E` of full column rank.  This is the step problem of a constrained Gauss–Newton
method (:mod:`methods.kkt_ml.subproblem`): a handful of unknowns and a few dozen linearised constraints,
where a dense direct method is exact and takes microseconds.

Algorithm (Lawson & Hanson, *Solving Least Squares Problems*, ch. 23): with the QR
factorisation :math:`E = QR` and :math:`z = Rx - Q^Tf`, the LSI problem becomes the
least-distance problem (LDP) :math:`\\min \\|z\\|` s.t. :math:`\\tilde G z \\ge \\tilde h`
with :math:`\\tilde G = GR^{-1}`, :math:`\\tilde h = h - \\tilde G Q^T f`.  Its solution follows
from one non-negative least-squares problem,
:math:`u = \\arg\\min_{u \\ge 0} \\|[\\tilde G^T; \\tilde h^T] u - e_{n+1}\\|`: with the residual
:math:`\\rho`, the LDP is infeasible iff :math:`\\rho = 0`, and otherwise
:math:`z = -\\rho_{1:n}/\\rho_{n+1}` with constraint multipliers
:math:`\\nu = u / (-\\rho_{n+1}) \\ge 0` (:math:`z = \\tilde G^T \\nu`), which are also the
multipliers of the LSI problem.
"""

from __future__ import annotations

import numpy as np
from scipy.linalg import solve_triangular
from scipy.optimize import nnls

from ioc_envs import SolveError
from methods.numerics import numerical_rank

__all__ = ["solve_lsi"]


def solve_lsi(E: np.ndarray, f: np.ndarray, G: np.ndarray, h: np.ndarray, *,
              triangular: bool = False) -> tuple[np.ndarray, np.ndarray]:
    """Minimise :math:`\\tfrac12\\|Ex - f\\|^2` subject to :math:`Gx \\ge h`.

    Parameters
    ----------
    E : ndarray, shape (m, n)
        Full column rank by the rank rule of :mod:`methods.numerics` (add a
        Levenberg–Marquardt block :math:`\\sqrt\\mu I` if needed).
    triangular : bool
        ``E`` is square and upper triangular (e.g. a Cholesky factor): the QR step is skipped.
    f : ndarray, shape (m,)
    G : ndarray, shape (q, n)
    h : ndarray, shape (q,)

    Returns
    -------
    x : ndarray, shape (n,)
        The unique minimiser.
    nu : ndarray, shape (q,)
        Non-negative multipliers: :math:`E^T(Ex - f) = G^T\\nu`, :math:`\\nu^T(Gx - h) = 0`.

    Raises
    ------
    SolveError
        ``status="infeasible"`` if no x satisfies :math:`Gx \\ge h`; ``"failed"`` if ``E`` is
        rank deficient or NNLS does not converge.
    """
    n = E.shape[1]
    if triangular:
        R, f1 = E, f
    else:
        Q, R = np.linalg.qr(E)
        f1 = Q.T @ f
    if numerical_rank(R) < n:   # the rank rule of methods.numerics
        raise SolveError("LSI: E is rank deficient", "failed")
    if len(h) == 0:
        return solve_triangular(R, f1, check_finite=False), np.zeros(0)
    Gt = solve_triangular(R, G.T, trans="T", check_finite=False).T  # G R^{-1}
    ht = h - Gt @ f1
    if (ht <= 0).all():  # z = 0, i.e. the unconstrained minimiser, is feasible
        return solve_triangular(R, f1, check_finite=False), np.zeros(len(h))
    A = np.vstack([Gt.T, ht[None, :]])
    b = np.zeros(n + 1)
    b[n] = 1.0
    try:
        u = nnls(A, b, maxiter=50 * (len(h) + n) + 50)[0]
    except RuntimeError as exc:
        raise SolveError(f"LSI: NNLS did not converge: {exc}", "failed") from None
    rho = A @ u - b
    denom = -rho[n]  # = 1 - ht^T u, in (0, 1]
    if denom <= 1e-12:
        raise SolveError("LSI: the linear constraints are infeasible", "infeasible")
    z = rho[:n] / denom  # = -rho[:n] / rho[n] = Gt^T nu
    return solve_triangular(R, z + f1, check_finite=False), u / denom
