"""The stationarity map of the relaxed KKT program (P1-12): residual, cost scale and the exact polish of ``shortest-path``.

Math
----
For fixed activity the program (P1-12) is a *linear* least-squares problem.  Its residual,
the input gradient of the Lagrangian (P1-8) with the states eliminated (:func:`condense`), is
affine in the unknowns

.. math::

    r = M_\\eta \\eta + M_\\nu \\nu + M_\\lambda \\lambda + M_w w + r_0 ,
    \\qquad \\theta = \\theta_0 + E\\eta \\;\\; \\text{(the normalisation)},

and the active set fixes the inequalities: multipliers :math:`\\lambda_{i,j} = 0` outside a set
S (P1-10b), subgradients on their bound :math:`w_{i,k} = s_{i,k}(D^T\\theta)_k` or free inside
it, parameters on their lower bound or free.  An interior-point solver (Clarabel) stops where
its *scaled* duality gap is small; on badly conditioned segments (smallest singular value of
the stationarity map 1e-7 relative to the largest) that is far from the minimiser: the
residual stays at 1e-5 while the data allow 1e-15, and θ is off by tens of percent.  The
polish is a primal active-set method started at the conic solution (made exactly feasible):

1. on the current activity it solves the equality-constrained least-squares problem exactly
   (dense SVD with columns scaled to unit norm, the rank rule of :mod:`methods.numerics`),
   as the least change from the current point and, among equivalent costs (null directions
   of the parameters, e.g. the pendulum's telescoping cross term), the least-norm θ;
   multipliers and subgradients that act on one stage's equations only are projected out
   stage by stage, so the dense part has the parameters, the end-point multipliers and the
   few multipliers of state-dependent rows as columns;
2. it steps towards that minimiser as far as the inequalities allow — a multiplier reaching
   0 leaves the free set, a subgradient reaching :math:`\\pm(D^T\\theta)_k` goes to its bound, a
   parameter reaching its lower bound is fixed there — and repeats; the residual never
   increases;
3. at a full step it checks dual feasibility: a multiplier held at zero whose gradient
   :math:`\\partial\\tfrac12\\|r\\|^2/\\partial\\lambda_{i,j}` is negative (increasing it would
   lower the residual) is freed, and the method continues.

A full step without such a multiplier is the minimiser of the convex program on its
activity (the KKT conditions hold; subgradients on their bound and parameters on their lower
bound keep the activity the conic solution gave them), and :func:`polish` returns it with
``certified = True``.  So is a full step whose residual is at the round-off floor,
:math:`\\|r\\| \\le` :data:`ROUNDOFF` :math:`\\cdot S` with :math:`S` the size of the products the
equations sum (:func:`_term_size`): the objective is a norm, and a feasible point where it
vanishes to round-off is a minimiser whatever its activity; there the gradients of step 3
are round-off too, and freeing multipliers on them only cycles through degenerate steps
(15 chain corrections of ManipulationChain-v0: residual 1e-15, then thirty steps of length 0).

A PSD block (:math:`Q \\succeq 0`) that would be left stops the method short of it,
uncertified: the cone is not an activity it handles.  The method is then run again from the
conic solution without the cone; where that run certifies a point inside the cone, it is the
minimiser of the program with the cone too (the cone is inactive there).  The conic solution's
activity can lead out of the cone while the program's minimiser is inside it: ManipulationChain-v0's
subject 3 (cheap directions of R at 9e-8, cost terms 1e-6 of the products they are made of)
leaves Clarabel at a residual of 1e-10 with spurious multipliers, whose activity's minimiser
has an indefinite R; through the cone the polish reaches the truth to 1e-9.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from ioc_envs import ProblemSpec
from ioc_envs.core.stages import condense
from methods.normalised import normalised_parametrisation
from methods.numerics import min_norm_solve, null_space, range_basis

__all__ = ["Polished", "constraint_forces", "cost_scale", "polish", "residual_norm"]

#: largest dense stationarity matrix (rows x columns) the polish assembles
MAX_DENSE_ENTRIES = 20_000_000
#: active-set changes before the polish gives up
MAX_ROUNDS = 30
#: a residual at most this fraction of the size of the equations' terms (:func:`_term_size`) is
#: round-off: the minimum of the norm (noise-free chain corrections: 2e-15 at sizes 0.1 to 1)
ROUNDOFF = 1e-11


@dataclasses.dataclass(frozen=True)
class Polished:
    """Outcome of :func:`polish`.

    Attributes
    ----------
    theta : ndarray, shape (p,)
    per_segment : list of (lambda, w, nu)
        Multipliers (e, n_rows), subgradients (e, n_kinks) and end costate (n,) per segment.
    residual : float
        :math:`\\|r\\|_2` over all segments.
    certified : bool
        Primal and dual feasible on its active set, PSD blocks included (module docstring).
    rounds : int
        Active-set changes made.
    cone_stop : bool
        Stopped short of its activity's minimiser by a PSD block.
    """

    theta: np.ndarray
    per_segment: list
    residual: float
    certified: bool
    rounds: int
    cone_stop: bool = False


@dataclasses.dataclass
class _Activity:
    """Active set of one segment: which multipliers are free, which subgradients sit on a bound."""

    free_lam: np.ndarray      # (e, n_rows) bool
    kink_sign: np.ndarray     # (e, n_k): 0 free inside the bound, +-1 on the bound +-beta


def _scaled_columns(M: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    norms = np.linalg.norm(M, axis=0)
    norms = np.where(norms > 0, norms, 1.0)
    return M / norms, norms


def _lsq(M: np.ndarray, b: np.ndarray, rtol: float) -> np.ndarray:
    """Minimum-norm solution of M x ~ b with unit-norm columns (units of the unknowns do not matter)."""
    if M.shape[1] == 0:
        return np.zeros(0)
    scaled, norms = _scaled_columns(M)
    return min_norm_solve(scaled, b, rtol=rtol) / norms


class _SegmentSystem:
    """The affine stationarity map of one segment for one active set (module docstring)."""

    def __init__(self, seg, act: _Activity, Theta: np.ndarray, end_point: bool):
        t, e, n, m = seg.terms, seg.steps, seg.fx.shape[2], seg.fu.shape[2]
        self.e, self.m, self.seg = e, m, seg
        q = Theta.shape[1]
        # shared columns: [constant | free eta]; subgradients on a bound are s * D_k^T theta
        X = seg.fx.transpose(0, 2, 1) @ Theta
        U = seg.fu.transpose(0, 2, 1) @ Theta
        on_bound = np.argwhere(act.kink_sign != 0)
        for i, k in on_bound:
            coef = act.kink_sign[i, k] * (t.D[:, k] @ Theta)
            X[i] += np.outer(t.cx[i, k], coef)
            U[i] += np.outer(t.cu[i, k], coef)
        end = seg.terminal.T @ Theta if not end_point else np.zeros((n, q))
        self.shared = condense(t.A, t.B, X, U, end)
        # own columns: nu, then multipliers and subgradients of rows that act through the states
        lam_items = [(i, j, seg.gx[i, j], seg.gu[i, j]) for i, j in np.argwhere(act.free_lam)]
        kink_items = [(i, k, t.cx[i, k], t.cu[i, k]) for i, k in np.argwhere(seg.kinks & (act.kink_sign == 0))]
        self.spread = [("lam", i, j) for i, j, gx, _ in lam_items if np.any(gx)] + \
                      [("w", i, k) for i, k, cx, _ in kink_items if np.any(cx)]
        self.local = [("lam", i, j, gu) for i, j, gx, gu in lam_items if not np.any(gx)] + \
                     [("w", i, k, cu) for i, k, cx, cu in kink_items if not np.any(cx)]
        n_nu = n if end_point else 0
        q_own = n_nu + len(self.spread)
        Xo, Uo, end_o = np.zeros((e, n, q_own)), np.zeros((e, m, q_own)), np.zeros((n, q_own))
        end_o[:, :n_nu] = np.eye(n)[:, :n_nu]
        for col, (kind, i, j) in enumerate(self.spread, start=n_nu):
            gx, gu = (seg.gx[i, j], seg.gu[i, j]) if kind == "lam" else (t.cx[i, j], t.cu[i, j])
            Xo[i, :, col], Uo[i, :, col] = gx, gu
        self.own = condense(t.A, t.B, Xo, Uo, end_o)
        self.n_nu = n_nu
        # stage-wise projectors that remove the local columns
        self.local_basis = {}
        for i in {item[1] for item in self.local}:
            G = np.array([item[3] for item in self.local if item[1] == i]).T
            self.local_basis[i] = range_basis(G)

    def project_local(self, M: np.ndarray) -> np.ndarray:
        out = M.reshape(self.e, self.m, -1).copy()
        for i, basis in self.local_basis.items():
            out[i] -= basis @ (basis.T @ out[i])
        return out.reshape(M.shape)

    def size(self) -> int:
        return self.shared.shape[0] * (self.shared.shape[1] + self.own.shape[1])


def residual_norm(segments, per_segment, theta: np.ndarray, end_point: bool) -> float:
    """:math:`\\|\\nabla_U\\bar{\\mathcal L}\\|_2` of (P1-12) at given θ, multipliers, subgradients, ν."""
    return float(np.sqrt(sum(np.sum(_residual(seg, lam, w, nu, theta, end_point) ** 2)
                             for seg, (lam, w, nu) in zip(segments, per_segment))))


def _residual(seg, lam, w, nu, theta, end_point) -> np.ndarray:
    t = seg.terms
    X = seg.fx.transpose(0, 2, 1) @ theta + np.einsum("ejn,ej->en", seg.gx, lam) + np.einsum("ekn,ek->en", t.cx, w)
    U = seg.fu.transpose(0, 2, 1) @ theta + np.einsum("ejm,ej->em", seg.gu, lam) + np.einsum("ekm,ek->em", t.cu, w)
    end = nu if end_point else seg.terminal.T @ theta
    return condense(t.A, t.B, X[:, :, None], U[:, :, None], end[:, None])[:, 0]


def polish(spec: ProblemSpec, segments, per_segment, theta: np.ndarray, end_point: bool, *,
           rtol: float, weights: np.ndarray) -> Polished | None:
    """Solve (P1-12) exactly on the active set of a conic solution (module docstring).

    A primal active-set method started at the conic solution: every iterate is feasible and
    the residual never increases.

    Parameters
    ----------
    spec : ProblemSpec
        The fitted spec (stage form for a spec with one).
    segments : list of shortest-path segments
        Stage terms, rows and activity masks per segment.
    per_segment : list of (lambda, w, nu)
        The conic solution's multipliers, subgradients and end costates.
    theta : ndarray, shape (p,)
        The conic solution's parameters.
    end_point : bool
        Free end costate ν (shortest path) or the terminal gradient (finite horizon).
    rtol : float
        Rank rule of the least-squares solves.
    weights : ndarray, shape (p,)
        :math:`\\sum_i w_i\\theta_i^2` is the norm that picks one of equivalent costs.

    Returns
    -------
    Polished or None
        None if the dense system would exceed :data:`MAX_DENSE_ENTRIES`.
    """
    theta0, E, _ = normalised_parametrisation(spec)
    lower = spec.lower_bounds()
    # a lower bound is handled for a parameter that is a coordinate of eta (all of them for the
    # built-in specs); others are only checked
    coordinate = {i: int(np.flatnonzero(E[i])[0]) for i in range(len(theta))
                  if np.count_nonzero(E[i]) == 1 and np.isfinite(lower[i])}
    floor = ROUNDOFF * _term_size(segments, theta)
    out = _active_set(spec, segments, _start(segments, per_segment, theta, lower, coordinate), theta0, E, lower,
                      coordinate, end_point, rtol, weights, floor, cone=True)
    if out is None or not out.cone_stop:
        return out
    # stopped by the PSD cone: the conic activity's minimiser may leave it while the program's
    # does not (R of ManipulationChain-v0's subject 3 has eigenvalues 9e-8); the run that passes
    # through the cone counts where it certifies a point inside it
    free = _active_set(spec, segments, _start(segments, per_segment, theta, lower, coordinate), theta0, E, lower,
                       coordinate, end_point, rtol, weights, floor, cone=False)
    return free if free is not None and free.certified and _psd(spec, free.theta) else out


def _start(segments, per_segment, theta, lower, coordinate):
    """The conic solution made exactly feasible (it is so to the solver's tolerance), and its activity.

    Returns ``(theta, per_segment, activities, fixed_eta)``.
    """
    scale = max(1.0, float(np.abs(theta).max()))
    tol = 1e-9 * scale
    theta = np.where(np.isfinite(lower), np.maximum(theta, lower), theta)
    beta = segments[0].terms.D.T @ theta
    current = [(np.maximum(lam, 0.0) * seg.active, np.clip(w, -beta, beta) * seg.kinks, np.asarray(nu, float))
               for seg, (lam, w, nu) in zip(segments, per_segment)]
    fixed_eta = {coordinate[i] for i in coordinate if theta[i] <= lower[i] + tol}
    acts = []
    for seg, (lam, w, _) in zip(segments, current):
        lam_scale = max(1.0, float(lam.max(initial=0.0)))
        sign = np.where(np.abs(w) >= beta[None, :] - 1e-7 * scale, np.sign(w), 0.0)
        sign = np.where(beta[None, :] <= tol, 1.0, sign) * seg.kinks
        acts.append(_Activity(seg.active & (lam > 1e-7 * lam_scale), sign))
    return theta, current, acts, fixed_eta


def _active_set(spec, segments, start, theta0, E, lower, coordinate, end_point, rtol, weights, floor, *,
                cone: bool) -> Polished | None:
    """Steps 1-3 of the module docstring from ``start`` (:func:`_start`); ``cone``: PSD blocks stop a step."""
    theta, current, acts, fixed_eta = start
    for rounds in range(MAX_ROUNDS):
        target = _solve(segments, acts, theta0, E, weights, theta, current, fixed_eta, end_point, rtol)
        if target is None:
            return None
        alpha, blocking = _step_length(spec, segments, acts, (theta, current), target, lower, coordinate,
                                       fixed_eta, cone)
        theta, current = _between((theta, current), target, alpha)
        if blocking is _PSD_BLOCKS:
            return Polished(theta, current, residual_norm(segments, current, theta, end_point), False, rounds, True)
        if blocking is not None:
            blocking()
            continue
        res = residual_norm(segments, current, theta, end_point)
        if res <= floor or not _enter_violating(segments, acts, current, theta, end_point, res):
            return Polished(theta, current, res, True, rounds)
    return Polished(theta, current, residual_norm(segments, current, theta, end_point), False, rounds)


def _term_size(segments, theta: np.ndarray) -> float:
    """:math:`\\|\\,|\\nabla_u\\phi|^T|\\theta|\\,\\|_2` over all stages: the size of the products the
    stationarity equations sum before they cancel, the scale of their round-off (a subject whose
    inputs lie in cheap directions of R has cost terms 1e-6 of it)."""
    return float(np.sqrt(sum(np.sum((np.abs(seg.fu).transpose(0, 2, 1) @ np.abs(theta)) ** 2) for seg in segments)))


def _between(start, target, alpha):
    """The point ``start + alpha (target - start)`` of two solutions (theta, per-segment triples)."""
    (th0, seg0), (th1, seg1) = start, target
    mix = [tuple(a + alpha * (b - a) for a, b in zip(s0, s1)) for s0, s1 in zip(seg0, seg1)]
    return th0 + alpha * (th1 - th0), mix


def _step_length(spec, segments, acts, start, target, lower, coordinate, fixed_eta, cone):
    """Largest feasible fraction of the step to ``target`` and the activity change at the block.

    Returns ``(alpha, blocking)`` with ``blocking`` None for a full step, :data:`_PSD_BLOCKS`
    if a PSD block stops it (only with ``cone``), else a callable that puts the blocking
    inequality into the active set.
    """
    (th0, seg0), (th1, seg1) = start, target
    alpha, blocking = 1.0, None

    def shorter(a0, a1, action):
        """Fraction where a0 + t (a1 - a0) reaches 0 from a0 >= 0 (the blocking one wins)."""
        nonlocal alpha, blocking
        if a1 < 0:
            t = max(0.0, a0) / (a0 - a1) if a0 > a1 else 0.0
            if t < alpha:
                alpha, blocking = t, action
    for i, c in coordinate.items():
        if c not in fixed_eta:
            shorter(th0[i] - lower[i], th1[i] - lower[i], lambda c=c: fixed_eta.add(c))
    D = segments[0].terms.D
    b0, b1 = D.T @ th0, D.T @ th1
    for act, seg, (lam0, w0, _), (lam1, w1, _) in zip(acts, segments, seg0, seg1):
        for i, j in np.argwhere(act.free_lam & (lam1 < 0)):
            shorter(lam0[i, j], lam1[i, j], lambda a=act, i=i, j=j: a.free_lam.__setitem__((i, j), False))
        for i, k in np.argwhere(seg.kinks & (act.kink_sign == 0)):
            for s in (1.0, -1.0):      # s w <= beta
                shorter(b0[k] - s * w0[i, k], b1[k] - s * w1[i, k],
                        lambda a=act, i=i, k=k, s=s: a.kink_sign.__setitem__((i, k), s))
    if cone and not _psd(spec, th0 + alpha * (th1 - th0)):
        lo, hi = 0.0, alpha       # the PSD cone blocks: no activity to add, stop short of it
        for _ in range(40):
            mid = 0.5 * (lo + hi)
            lo, hi = (mid, hi) if _psd(spec, th0 + mid * (th1 - th0)) else (lo, mid)
        alpha, blocking = lo, _PSD_BLOCKS
    return alpha, blocking


#: the step to the active-set minimiser leaves a PSD block (not an activity the polish handles)
_PSD_BLOCKS = "psd"


def _psd(spec, theta) -> bool:
    return all(np.linalg.eigvalsh(Qm).min() >= -1e-10 * max(1.0, np.abs(Qm).max())
               for Qm in spec.psd_matrices(theta).values())


def _solve(segments, acts, theta0, E, weights, theta, current, fixed_eta, end_point, rtol):
    """Least-squares minimiser for the activity ``acts``, the least change from ``(theta, current)``.

    Returns ``(theta, per_segment)``, or None if the system is too large.
    """
    eta = np.linalg.lstsq(E, theta - theta0, rcond=None)[0]
    free = [c for c in range(E.shape[1]) if c not in fixed_eta]
    fixed = sorted(fixed_eta)
    Theta = np.column_stack([theta0 + E[:, fixed] @ eta[fixed], E[:, free]])
    systems = [_SegmentSystem(seg, act, Theta, end_point) for seg, act in zip(segments, acts)]
    if sum(s.size() for s in systems) > MAX_DENSE_ENTRIES:
        return None
    blocks = []
    for s, (lam, w, nu) in zip(systems, current):
        shared, own = s.project_local(s.shared), s.project_local(s.own)
        basis = range_basis(_scaled_columns(own)[0]) if own.shape[1] else np.zeros((len(own), 0))
        own_now = np.r_[nu[: s.n_nu], [(lam if kind == "lam" else w)[i, j] for kind, i, j in s.spread]]
        blocks.append((shared - basis @ (basis.T @ shared), shared, own, own_now))
    S = np.vstack([b[0] for b in blocks])
    z = np.r_[1.0, eta[free]]
    z[1:] += _lsq(S[:, 1:], -(S @ z), rtol)
    # equivalent costs (null directions of S, e.g. the pendulum's telescoping cross term):
    # the least-norm theta among them, as the estimator reports (PSD blocks as matrices)
    N = null_space(_scaled_columns(S[:, 1:])[0], rtol=rtol) / _scaled_columns(S[:, 1:])[1][:, None]
    if N.shape[1]:
        Dn = E[:, free] @ N
        th = theta0 + E[:, fixed] @ eta[fixed] + E[:, free] @ z[1:]
        z[1:] -= N @ np.linalg.solve(Dn.T @ (weights[:, None] * Dn), Dn.T @ (weights * th))
    eta = eta.copy()
    eta[free] = z[1:]
    theta = theta0 + E @ eta
    beta = segments[0].terms.D.T @ theta
    out = []
    for s, act, (lam_now, w_now, _), (_, shared, own, own_now) in zip(systems, acts, current, blocks):
        own_val = own_now + _lsq(own, -(shared @ z + own @ own_now), rtol)
        r = (s.shared @ z + s.own @ own_val).reshape(s.e, s.m)
        lam, w = np.zeros(s.seg.values.shape), np.zeros(s.seg.kinks.shape)
        for (kind, i, j), v in zip(s.spread, own_val[s.n_nu:]):
            (lam if kind == "lam" else w)[i, j] = v
        for i in s.local_basis:
            items = [item for item in s.local if item[1] == i]
            G = np.array([item[3] for item in items]).T
            now = np.array([(lam_now if kind == "lam" else w_now)[i, j] for kind, _, j, _ in items])
            for (kind, _, j, _), v in zip(items, now + _lsq(G, -(r[i] + G @ now), rtol)):
                (lam if kind == "lam" else w)[i, j] = v
        on = act.kink_sign != 0
        w[on] = (act.kink_sign * beta[None, :])[on]
        nu = own_val[: s.n_nu] if end_point else np.zeros(s.seg.terminal.shape[1])
        out.append((lam, w, nu))
    return theta, out


def _enter_violating(segments, acts, out, theta, end_point, res) -> bool:
    """Free the multipliers held at zero whose increase lowers the residual (in place)."""
    if res == 0.0:
        return False
    entered = False
    for seg, act, (lam, w, nu) in zip(segments, acts, out):
        held = np.argwhere(seg.active & ~act.free_lam)
        if not len(held):
            continue
        r = _residual(seg, lam, w, nu, theta, end_point)
        t, n, m, q = seg.terms, seg.fx.shape[2], seg.fu.shape[2], len(held)
        X, U = np.zeros((seg.steps, n, q)), np.zeros((seg.steps, m, q))
        X[held[:, 0], :, np.arange(q)] = seg.gx[held[:, 0], held[:, 1]]
        U[held[:, 0], :, np.arange(q)] = seg.gu[held[:, 0], held[:, 1]]
        cols = condense(t.A, t.B, X, U, np.zeros((n, q)))
        bad = cols.T @ r < -1e-8 * np.linalg.norm(cols, axis=0) * res
        if bad.any():
            act.free_lam[held[bad, 0], held[bad, 1]] = True
            entered = True
    return entered


def cost_scale(segments, per_segment, theta: np.ndarray, end_point: bool) -> float:
    """The size of the cost's terms in the stationarity equations, :math:`S` of the scaled (P1-11).

    .. math::

        S = \\sum_{\\text{segments}} \\sum_i \\big\\|\\partial_u \\ell_i\\big\\|
            + \\big\\|B_i^T p_{i+1}\\big\\| ,

    the input gradient of the stage cost (with its subgradients) and the costate term at every
    stage: what a constraint's multipliers balance in :math:`\\nabla_{u_i}\\bar{\\mathcal L} = 0`.
    It scales with θ (and the costates with it), so :math:`\\Lambda_j / S` does not.
    """
    total = 0.0
    for seg, (lam, w, nu) in zip(segments, per_segment):
        t = seg.terms
        X = seg.fx.transpose(0, 2, 1) @ theta + np.einsum("ejn,ej->en", seg.gx, lam) + np.einsum("ekn,ek->en", t.cx, w)
        U = seg.fu.transpose(0, 2, 1) @ theta + np.einsum("ekm,ek->em", t.cu, w)
        end = nu if end_point else seg.terminal.T @ theta
        _, P = condense(t.A, t.B, X[:, :, None], U[:, :, None], end[:, None], costates=True)
        push = np.einsum("enm,en->em", t.B, P[1:, :, 0])
        total += float(np.linalg.norm(U, axis=1).sum() + np.linalg.norm(push, axis=1).sum())
    return total


def constraint_forces(segments, per_segment, theta: np.ndarray, end_point: bool) -> np.ndarray:
    """Per constraint row, its multipliers' force beyond the fit's local misfit: the numerator of the scaled (P1-11).

    .. math::

        F_j = \\sum_{\\text{segments}} \\sum_i \\big(\\lambda_{i,j}\\,\\|\\nabla\\bar C_j(z_i)\\| - \\rho_i\\big)_+ ,

    :math:`\\rho_i` the larger stationarity violation :math:`\\|\\nabla_{u_k}\\bar{\\mathcal L}\\|` the fit leaves at
    the nearest *free* stages k before and after i — stages where no multiplier and no subgradient
    acts, so that nothing absorbs the misfit there (0 without such a stage).  A multiplier
    :math:`\\lambda_{i,j} \\ge 0` is a free variable of the least squares (P1-12) at its stage: where the
    fit is inexact (a misspecified model, e.g. the finite-horizon method on segments of an
    infinite-horizon demonstration) it takes up the misfit at an active candidate point just as
    the residual shows it at the stages around.  Only force in excess of that misfit is evidence
    that the constraint binds; on exact fits :math:`\\rho_i` is round-off and :math:`F_j` the force
    of every multiplier.

    Returns
    -------
    ndarray, shape (n_rows,)
    """
    total = 0.0
    for seg, (lam, w, nu) in zip(segments, per_segment):
        misfit = np.linalg.norm(_residual(seg, lam, w, nu, theta, end_point).reshape(seg.steps, -1), axis=1)
        force = lam * np.linalg.norm(np.concatenate([seg.gx, seg.gu], axis=2), axis=2)
        free = np.flatnonzero(~(force > 0).any(axis=1) & ~seg.kinks.any(axis=1))
        after = np.searchsorted(free, np.arange(seg.steps))          # the first free stage >= i, and the last < i
        rho = np.zeros(seg.steps)
        if len(free):
            rho = np.maximum(np.where(after < len(free), misfit[free[np.minimum(after, len(free) - 1)]], 0.0),
                             np.where(after > 0, misfit[free[np.maximum(after - 1, 0)]], 0.0))
        total = total + np.maximum(force - rho[:, None], 0.0).sum(axis=0)
    return np.asarray(total)
