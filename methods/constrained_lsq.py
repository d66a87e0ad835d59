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

**Least violation.**  Where :math:`Gx \\ge h` is inconsistent, :func:`least_violation` minimises

.. math::

    F(x) = \\tfrac12 \\|\\min(0, Gx - h)\\|_2^2 + \\tfrac12 m \\|x\\|_2^2, \\qquad m > 0,

the slack problem :math:`\\min \\tfrac12\\|s\\|^2 + \\tfrac12 m\\|x\\|^2` s.t. :math:`Gx + s \\ge h,
s \\ge 0` with the slacks eliminated (:math:`s = \\max(0, h - Gx)`).  :math:`F` is strongly
convex and piecewise quadratic with a continuous gradient :math:`G^T\\min(0, Gx - h) + mx`; the
finite Newton method (Mangasarian, *A finite Newton method for classification*, Optim. Methods
Softw. 17, 2002) minimises the quadratic of the rows violated at the iterate and takes the exact
line search along that step; the iterate is the minimiser once the Newton point violates
exactly the rows it was computed from.  The unknowns are the n of x, not the n + q of
(x, s): the restoration step of :mod:`methods.kkt_ml.subproblem` has 3 unknowns and some 30 rows.
"""

from __future__ import annotations

import numpy as np
from scipy.linalg import solve_triangular
from scipy.optimize import nnls

from ioc_envs import SolveError
from methods.numerics import numerical_rank

__all__ = ["least_violation", "solve_lsi", "solve_lsi_working_set"]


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


def solve_lsi_working_set(E: np.ndarray, f: np.ndarray, G: np.ndarray, h: np.ndarray, *, triangular: bool = False,
                          initial: np.ndarray | None = None, direct: int = 64) -> tuple[np.ndarray, np.ndarray]:
    """:func:`solve_lsi` on a working set of the rows of :math:`Gx \\ge h`, for many constraints
    of which few matter (the linearised inactive constraints of a long horizon).

    The rows ``initial`` (boolean mask) are solved first; rows the solution violates (beyond
    round-off) join the working set and the problem is solved again, until the solution
    satisfies every row.  Exact: the objective is strictly convex, so the minimiser over the
    larger region of a working set that lies in the full region is the full problem's
    minimiser, and its multipliers, zero outside the working set, satisfy the full KKT
    conditions.  Infeasibility of a working set proves infeasibility of the whole.

    With at most ``direct`` rows (a few dozen, e.g. the P2 problems) all of them are solved at
    once: there the repeated solves cost more than the rows they leave out.

    Returns and raises as :func:`solve_lsi`.
    """
    if len(h) <= direct:
        return solve_lsi(E, f, G, h, triangular=triangular)
    work = np.zeros(len(h), dtype=bool) if initial is None else np.array(initial, dtype=bool)
    while True:
        x, nu_work = solve_lsi(E, f, G[work], h[work], triangular=triangular)
        slack = G @ x - h
        roundoff = 16 * np.finfo(float).eps * (np.abs(G) @ np.abs(x) + np.abs(h))
        violated = ~work & (slack < -roundoff)
        if not violated.any():
            nu = np.zeros(len(h))
            nu[work] = nu_work
            return x, nu
        work |= violated


def _exact_line_search(a: np.ndarray, b: np.ndarray, slope0: float, curvature: float) -> float:
    """Minimiser t >= 0 of :math:`\\tfrac12\\|\\min(0, a + tb)\\|^2 + \\tfrac12 m\\|x + td\\|^2`.

    ``slope0 + t curvature`` is the derivative of the second term (m x^Td and m d^Td).  The
    derivative of the whole is piecewise linear and nondecreasing in t with breaks at
    :math:`t_i = -a_i/b_i`; the root is found on the piece where it changes sign.
    """
    breaks = -a / np.where(b != 0.0, b, np.inf)
    breaks = np.unique(breaks[breaks > 0.0])
    ends = np.concatenate([[0.0], breaks])
    # slope and curvature on each piece (t_k, t_{k+1}): rows violated just after t_k
    mid = np.concatenate([ends[:-1] + 0.5 * np.diff(ends), [ends[-1] + 1.0]])
    on = (a[None, :] + mid[:, None] * b[None, :]) < 0.0
    intercept = slope0 + on @ (a * b)
    gain = curvature + on @ (b * b)
    with np.errstate(divide="ignore", invalid="ignore"):
        roots = -intercept / gain
    upper = np.concatenate([breaks, [np.inf]])
    inside = (roots <= upper) & (gain > 0.0)
    k = int(np.argmax(inside))            # the first piece that holds its root (φ' nondecreasing)
    return float(min(max(roots[k], ends[k]), upper[k]))


def least_violation(G: np.ndarray, h: np.ndarray, m: float, *, max_iter: int | None = None) -> np.ndarray:
    """Minimiser x of :math:`\\tfrac12\\|\\min(0, Gx - h)\\|^2 + \\tfrac12 m\\|x\\|^2` (module docstring).

    Parameters
    ----------
    G : ndarray, shape (q, n)
    h : ndarray, shape (q,)
    m : float
        Positive weight of :math:`\\|x\\|^2` (strong convexity: the minimiser is unique).
    max_iter : int, optional
        Newton steps (default q + 50; the method terminates finitely, in a few steps here).

    Raises
    ------
    SolveError
        ``status="failed"`` if the Newton iteration has not terminated within ``max_iter``.
    """
    q, n = G.shape
    x = np.zeros(n)
    scale = np.abs(G).sum(axis=1)
    for _ in range(q + 50 if max_iter is None else max_iter):
        a = G @ x - h
        rows = a < 0.0
        G_s = G[rows]
        newton = np.linalg.solve(G_s.T @ G_s + m * np.eye(n), G_s.T @ h[rows])
        a_new = G @ newton - h
        roundoff = 16 * np.finfo(float).eps * (scale * np.abs(newton).max(initial=0.0) + np.abs(h))
        if not ((rows & (a_new > roundoff)) | (~rows & (a_new < -roundoff))).any():
            return newton                   # the rows violated at the Newton point are those it used
        d = newton - x
        b = G @ d
        x = x + _exact_line_search(a, b, m * float(x @ d), m * float(d @ d)) * d
    raise SolveError(f"least violation: the finite Newton method did not terminate in {max_iter or q + 50} steps",
                     "failed")
