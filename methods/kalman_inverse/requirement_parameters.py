"""The personal requirement parameters θ^p (Algorithms P4-2 and P4-3) and the MAP combination (P4-18).

**Algorithm P4-2** (s, n_c given ε), with :math:`M = \\text{round}(0.01N)` of N samples:

.. code-block:: text

    1: s^p = med(A_x*) / med(A_y*),  A_x* = setmax_|.|(A_x, M), A_y* = setmax_|.|(A_y, M)
    2: a_max = med(A_c*),  A_c* = setmax_|.|(A_x u (s A_y), M)
    3: choose the smallest candidate exponent n_c0
    4: F_0 = setmax_{h^c}(A, M) using n_c0, n_c^p = n_c0
    5: do
    6:     C_0 = comfort levels of F_0 with n_c^p;  7: delta = med(C_0)
    8:     n_c^p <- n_c^p + 0.01
    9: while delta >= a_max

The text says "until the median comfort level is greater than or equal to a_max"; we follow
the algorithm's loop condition (issue 16): the comfort level :math:`c_\\theta` of (P4-16) (with
ε) falls as :math:`n_c` grows, so the loop raises :math:`n_c` while the coupled
accelerations :math:`\\mathcal F_0` still lie outside the level set :math:`a_{\\max}`.  The
smallest candidate is :data:`N_C0` = 0.5 (the smallest exponent of Figure P4-3); the loop
stops at :data:`N_C_MAX`.

**Algorithm P4-3** (:math:`d_{\\min}, t_s`): :math:`d^p_{\\min}` is the M-th smallest separation;
:math:`t^p_s` minimises (P4-20) over :math:`\\tilde t_s \\in [0, 10]` s in 0.01 s steps,

.. math::

    \\sum_{k\\in\\mathcal T}\\|r_k\\|^2 + \\sum_{k\\notin\\mathcal T}\\|r_k - a_0 - a_1 z_k\\|^2,\\quad
    r_k = u_k - K^r_ke^r_k,\\ z_k = d^p_{\\min} + \\tilde t_sv_{x,k} - d_k,\\
    \\mathcal T = \\{k : z_k \\le 0\\},

a least squares in :math:`a_0, a_1 \\in \\mathbb R^{n_u}` for each :math:`\\tilde t_s`, solved for all
candidates at once from masked sums.

**MAP combination** (P4-18): :math:`\\theta = \\frac{\\sigma_\\theta^2}{\\sigma_\\theta^2+1}\\theta^p +
\\frac{1}{\\sigma_\\theta^2+1}\\theta^c` with :math:`\\sigma_\\theta^2 = (T/T_{1/2})^2` (:mod:`.priors`).
"""

from __future__ import annotations

import numpy as np

from ioc_envs.envs.driving.requirements import EPSILON, comfort_level
from ioc_envs.errors import DataError

__all__ = ["sample_count", "comfort_parameters", "obstacle_parameters", "map_combination", "N_C0", "N_C_STEP",
           "N_C_MAX", "T_S_MAX", "T_S_STEP"]

N_C0, N_C_STEP, N_C_MAX = 0.5, 0.01, 10.0
T_S_MAX, T_S_STEP = 10.0, 0.01
_LOOP_CHUNK = 64


def sample_count(n: int) -> int:
    """:math:`M = \\text{round}(0.01N)`, at least 1."""
    return max(1, int(round(0.01 * n)))


def _top(values: np.ndarray, m: int) -> np.ndarray:
    return np.sort(values)[::-1][:m]


def comfort_parameters(ax, ay, *, eps: float = EPSILON) -> tuple[float, float]:
    """:math:`s^p, n^p_c` of Algorithm P4-2 from the accelerations (N,) of a drive.

    Raises
    ------
    DataError
        Without lateral or longitudinal acceleration (s undefined), or if the loop does not
        end below :data:`N_C_MAX`.
    """
    ax, ay = np.abs(np.asarray(ax, dtype=float)), np.abs(np.asarray(ay, dtype=float))
    m = sample_count(len(ax))
    top_x, top_y = np.median(_top(ax, m)), np.median(_top(ay, m))
    if not (top_x > 0 and top_y > 0):
        raise DataError("Algorithm P4-2 needs non-zero longitudinal and lateral accelerations")
    s = top_x / top_y                                                          # line 1
    a_max = np.median(_top(np.concatenate([ax, s * ay]), m))                   # line 2
    coupled = np.argsort(comfort_level(ax, ay, s, N_C0, eps)[0])[::-1][:m]     # lines 3-4
    ax_c, ay_c = ax[coupled][None, :], ay[coupled][None, :]
    n_c = N_C0
    while True:          # lines 5-9, _LOOP_CHUNK passes of the do-while at once
        # the loop's n_c, accumulated step by step as the do-while does (np.cumsum adds in order)
        grid = np.cumsum(np.r_[n_c, np.full(_LOOP_CHUNK, N_C_STEP)])
        level = np.median(comfort_level(ax_c, ay_c, s, grid[:-1, None], eps)[0], axis=1)
        ends = ~(level >= a_max)                  # pass i ends the loop with n_c = grid[i + 1] ...
        over = grid[1:] > N_C_MAX                 # ... or, not ending, raises past N_C_MAX
        stop = np.nonzero(ends | over)[0]
        if len(stop):
            if not ends[stop[0]]:
                raise DataError(f"Algorithm P4-2 did not end below n_c = {N_C_MAX}")
            return float(s), float(round(grid[stop[0] + 1], 10))
        n_c = grid[-1]


def obstacle_parameters(d, v, residual) -> tuple[float, float, float] | None:
    """:math:`d^p_{\\min}, t^p_s` of Algorithm P4-3 and the cost (P4-20a), or None without any OV.

    Parameters
    ----------
    d : array_like, shape (N,)
        Separations (``inf`` where no OV is relevant).
    v : array_like, shape (N,)
        Longitudinal velocities.
    residual : array_like, shape (N, n_u)
        :math:`r_k = u_k - K^r_ke^r_k` of the traffic-free model.
    """
    d, v, r = np.asarray(d, float), np.asarray(v, float), np.asarray(residual, float)
    finite = np.isfinite(d)
    if not finite.any():
        return None
    m = sample_count(len(d))
    d_min = float(np.sort(d[finite])[:m].max())                                # line 1
    grid = np.arange(0.0, T_S_MAX + T_S_STEP / 2, T_S_STEP)
    # k is traffic-affected (not in T, P4-20b) iff z_k = d_min + t v_k - d_k > 0: for v_k > 0 iff
    # t > tau_k = (d_k - d_min)/v_k, so the sums of the least squares are prefix sums in tau order;
    # the few steps standing or reversing (v_k <= 0) are added with a dense mask
    ahead, other = finite & (v > 0), finite & (v <= 0)
    gap, vv, rr = d[ahead] - d_min, v[ahead], r[ahead]
    order = np.argsort(gap / vv)
    tau, gap, vv, rr = (gap / vv)[order], gap[order], vv[order], rr[order]

    def prefix(x):
        return np.concatenate([np.zeros((1,) + x.shape[1:]), np.cumsum(x, axis=0)])

    count = np.searchsorted(tau, grid, side="left")           # tau_k < t
    sums = [prefix(x)[count] for x in (np.ones_like(vv), vv, gap, vv ** 2, vv * gap, gap ** 2, rr,
                                       vv[:, None] * rr, gap[:, None] * rr)]
    if other.any():
        go, vo, ro = d[other] - d_min, v[other], r[other]
        mask = (grid[:, None] * vo[None, :] - go[None, :] > 0).astype(float)       # (n_grid, n_other)
        for i, x in enumerate((np.ones_like(vo), vo, go, vo ** 2, vo * go, go ** 2, ro, vo[:, None] * ro,
                               go[:, None] * ro)):
            sums[i] = sums[i] + mask @ x
    s1, sv, sg, svv, svg, sgg, sr, svr, sgr = sums
    t = grid
    sz, szz = t * sv - sg, t ** 2 * svv - 2 * t * svg + sgg      # sums of z and z^2 over the affected steps
    szr = t[:, None] * svr - sgr
    normal = np.stack([np.stack([s1, sz], -1), np.stack([sz, szz], -1)], -2)
    rhs = np.stack([sr, szr], -2)
    coef = np.einsum("gij,gjk->gik", _pinv_2x2(normal), rhs)
    cost = np.sum(r ** 2) - np.einsum("gik,gik->g", coef, rhs)   # (P4-20a): least squares residual
    best = int(np.argmin(cost))
    return d_min, float(grid[best]), float(cost[best])


def _pinv_2x2(A: np.ndarray) -> np.ndarray:
    """Pseudo-inverses of symmetric positive semidefinite 2x2 matrices (g, 2, 2): the explicit inverse
    where :math:`\\det A/\\text{tr}(A)^2` (about :math:`\\lambda_2/\\lambda_1`) exceeds 1e-10, ``np.linalg.pinv``
    (the SVD) for the rest (no or one affected value of z on a candidate)."""
    det = A[:, 0, 0] * A[:, 1, 1] - A[:, 0, 1] * A[:, 1, 0]
    regular = det > 1e-10 * (A[:, 0, 0] + A[:, 1, 1]) ** 2
    inverse = np.empty_like(A)
    a, b, c, d = (A[regular, i, j] / det[regular] for i, j in ((0, 0), (0, 1), (1, 0), (1, 1)))
    inverse[regular] = np.stack([np.stack([d, -b], -1), np.stack([-c, a], -1)], -2)
    if not regular.all():
        inverse[~regular] = np.linalg.pinv(A[~regular])
    return inverse


def map_combination(theta_p, theta_c, sigma2: float) -> np.ndarray:
    """(P4-18b): :math:`\\frac{\\sigma^2}{\\sigma^2+1}\\theta^p + \\frac1{\\sigma^2+1}\\theta^c`."""
    theta_p, theta_c = np.asarray(theta_p, float), np.asarray(theta_c, float)
    return sigma2 / (sigma2 + 1) * theta_p + theta_c / (sigma2 + 1)
