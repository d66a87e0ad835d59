"""Sparse forward solver for stage-cost problems (the windows of the infinite horizon, P1-2).

**N-step problem.**  For a spec with stage features :math:`\\phi = h + D|c|`
(:mod:`ioc_envs.core.nonsmooth`), :class:`ShootingSolver` solves

.. math::

    \\min_{X, U, a} \\; \\sum_{i=0}^{N-1} \\theta^T\\big(h(x_i, u_i) + D a_i\\big)
        + \\theta^T\\phi_T(x_N)
    \\quad \\text{s.t.} \\quad x_{i+1} = f(x_i, u_i), \\;\\; -a_i \\le c(x_i, u_i) \\le a_i, \\;\\;
    g(x_i, u_i) \\le 0, \\;\\; \\text{input and state bounds}, \\;\\; x_0 = x(0),

the smooth epigraph form of the nonsmooth problem (exact when :math:`\\beta = D^T\\theta \\ge 0`,
which makes :math:`a_i = |c(x_i, u_i)|` at the optimum), in multiple-shooting form so that the
NLP is sparse and its cost grows linearly in N.  IPOPT finds the solution; an active-set
Newton iteration on the KKT system then polishes it to round-off, so that active bounds and
kinks (:math:`c = 0`) hold exactly.  :func:`kkt_residual` certifies a plan independently
of the solver (stage derivatives, condensed stationarity with the best multipliers and
subgradients).

Infinite-horizon problems (P1-2) are solved in windows of this solver by
:mod:`ioc_envs.core.infinite_horizon`.
"""

from __future__ import annotations

import collections
import warnings
from typing import TYPE_CHECKING

import casadi as ca
import numpy as np
from scipy.optimize import lsq_linear
from scipy.sparse import bmat, diags
from scipy.sparse.linalg import MatrixRankWarning, spsolve

from ioc_envs.core.condensed import _call, _column
from ioc_envs.core.plan import Plan, check_theta_x0, ipopt_status
from ioc_envs.core.stages import bound_rows, bound_values, condense, stage_functions
from ioc_envs.errors import SolveError

if TYPE_CHECKING:
    from ioc_envs.core.problem import ProblemSpec

__all__ = ["ShootingSolver", "kkt_residual", "rows_per_stage", "total_features"]

def rows_per_stage(spec: ProblemSpec) -> int:
    """Number of stacked constraint rows per stage in the order of :mod:`ioc_envs.core.condensed`."""
    n_s = stage_functions(spec).n_stage_constraints
    return len(bound_rows(spec.input_bounds)) + n_s + len(bound_rows(spec.state_bounds))


class ShootingSolver:
    """The N-step problem of the module docstring for one spec and one N.

    Parameters
    ----------
    spec : ProblemSpec
        A spec with stage features.
    steps : int
        Number of inputs N.
    """

    def __init__(self, spec: ProblemSpec, steps: int):
        self.spec, self.steps = spec, int(steps)
        self.stages = stage_functions(spec)
        split = self.stages.split
        n, m, N, nk = spec.n_x, spec.n_u, self.steps, split.n_kinks
        X, U, Aux = ca.SX.sym("X", n, N + 1), ca.SX.sym("U", m, N), ca.SX.sym("a", nk, N)
        theta = ca.SX.sym("theta", spec.n_params)
        w = ca.vertcat(ca.vec(X), ca.vec(U), ca.vec(Aux))
        self._n_w = w.numel()
        self._x_part, self._u_part = slice(0, n * (N + 1)), slice(n * (N + 1), n * (N + 1) + m * N)
        self._a_part = slice(self._u_part.stop, self._n_w)
        x_now = X[:, :N]
        cost = ca.dot(theta, ca.sum2(split.smooth.map(N)(x_now, U)) + ca.mtimes(split.D, ca.sum2(Aux)))
        if spec.terminal_features is not None:
            cost += ca.dot(theta, _column(_call(spec.terminal_features, (X[:, N],), "terminal_features"),
                                          "terminal_features", spec.n_params))
        kinks = split.kinks.map(N)(x_now, U)
        rows = [ca.vec(X[:, 1:] - spec.condensed.step.map(N)(x_now, U)), ca.vec(Aux - kinks), ca.vec(Aux + kinks)]
        self._n_dyn, self._n_epi, self._n_s = n * N, nk * N, self.stages.n_stage_constraints
        if self._n_s:
            xs, us = ca.SX.sym("x", n), ca.SX.sym("u", m)
            general = ca.Function("g", [xs, us], [_column(spec.constraints(xs, us), "constraints")])
            rows.append(ca.vec(general.map(N)(x_now, U)))
        g = ca.vertcat(*rows)
        opts = {"print_time": False, "ipopt.print_level": 0, "ipopt.sb": "yes", "ipopt.tol": 1e-10,
                "ipopt.bound_relax_factor": 0.0, "ipopt.max_iter": 1000, "ipopt.mu_strategy": "adaptive"}
        self._nlp = ca.nlpsol("shooting", "ipopt", {"x": w, "p": theta, "f": cost, "g": g}, opts)
        self._kkt = _NLPDerivatives(self._nlp)
        n_epi2 = 2 * self._n_epi
        self._lbg = np.concatenate([np.zeros(self._n_dyn + n_epi2), np.full(self._n_s * N, -np.inf)])
        self._ubg = np.concatenate([np.zeros(self._n_dyn), np.full(n_epi2, np.inf), np.zeros(self._n_s * N)])

    def _bounds(self, theta, x0):
        spec, N, n = self.spec, self.steps, self.spec.n_x
        lo, hi = np.full(self._n_w, -np.inf), np.full(self._n_w, np.inf)
        xlo, xhi = lo[self._x_part].reshape(N + 1, n), hi[self._x_part].reshape(N + 1, n)
        xlo[0] = xhi[0] = x0
        if spec.state_bounds is not None:
            xlo[1:], xhi[1:] = spec.state_bounds
        lo[self._x_part], hi[self._x_part] = xlo.ravel(), xhi.ravel()
        if spec.input_bounds is not None:
            lo[self._u_part] = np.tile(spec.input_bounds[0], N)
            hi[self._u_part] = np.tile(spec.input_bounds[1], N)
        beta = self.stages.split.D.T @ theta
        if (beta < 0).any():
            raise SolveError(f"{spec.name}: theta puts negative weight {beta} on absolute values; "
                             "such problems are nonconvex in their kinks and not supported", "nonconvex")
        # a >= |c| implies a >= 0 (a bound on a would make kinks degenerate); weightless
        # absolute values get a = 0 and their epigraph rows are dropped
        weightless = np.tile(beta == 0, N)
        lo[self._a_part] = np.where(weightless, 0.0, -np.inf)
        hi[self._a_part] = np.where(weightless, 0.0, np.inf)
        lbg, ubg = self._lbg.copy(), self._ubg.copy()
        epi = slice(self._n_dyn, self._n_dyn + 2 * self._n_epi)
        lbg[epi] = np.where(np.tile(weightless, 2), -np.inf, 0.0)
        return lo, hi, lbg, ubg

    def solve(self, theta, x0, *, initial_guess=None) -> Plan:
        """Optimal N-step plan from ``x0``; multipliers in the row order of :mod:`ioc_envs.core.condensed`.

        Parameters
        ----------
        theta : array_like, shape (p,)
        x0 : array_like, shape (n_x,)
        initial_guess : Plan or array_like of shape (N, n_u), optional
            A plan (its states and inputs, padded with zeros) or starting inputs (states
            rolled out from them); default: states at the origin, zero inputs.

        Raises
        ------
        SolveError
            IPOPT fails, or theta puts negative weight on an absolute value.
        """
        theta, x0 = check_theta_x0(self.spec, theta, x0)
        lo, hi, lbg, ubg = self._bounds(theta, x0)
        sol = self._nlp(x0=np.clip(self._guess(x0, initial_guess), lo, hi), p=theta, lbx=lo, ubx=hi,
                        lbg=lbg, ubg=ubg)
        ret = self._nlp.stats()["return_status"]
        status = ipopt_status(ret)
        if status not in ("optimal", "optimal_inaccurate"):
            raise SolveError(f"{self.spec.name}: IPOPT returned {ret}", status)
        w, lam_g, lam_x = (np.asarray(sol[k], dtype=float).ravel() for k in ("x", "lam_g", "lam_x"))
        polished = _polish(self._kkt, theta, w, lam_g, lam_x, lo, hi, lbg, ubg)
        if polished is None:
            status = "optimal_inaccurate"
        else:
            w, lam_g, lam_x = polished
        return self._plan(theta, w, lam_g, lam_x, status)

    def _guess(self, x0, initial_guess) -> np.ndarray:
        """Starting point: a plan's states and inputs, rolled-out inputs, or the origin.

        Without a guess the states start at the origin (after ``x0``) with zero inputs — the
        lifted multiple-shooting start that suits regulation problems: IPOPT needs a few
        dozen iterations from it, against hundreds from an unstable open-loop rollout.
        """
        N, n, m = self.steps, self.spec.n_x, self.spec.n_u
        states, inputs = np.zeros((N + 1, n)), np.zeros((N, m))
        if isinstance(initial_guess, Plan):
            k = min(N, len(initial_guess.inputs))
            inputs[:k], states[: k + 1] = initial_guess.inputs[:k], initial_guess.states[: k + 1]
        elif initial_guess is not None:
            inputs = np.asarray(initial_guess, dtype=float).reshape(N, m)
            rolled = self.spec.rollout(x0, inputs)
            if np.isfinite(rolled).all():
                states = rolled
        states[0] = x0
        if self.spec.input_bounds is not None:
            inputs = np.clip(inputs, *self.spec.input_bounds)
        aux = np.abs(np.asarray(self.stages.split.kinks(states[:-1].T, inputs.T), dtype=float))
        return np.concatenate([states.ravel(), inputs.ravel(), aux.T.ravel()])

    def _plan(self, theta, w, lam_g, lam_x, status) -> Plan:
        spec, N, n, m = self.spec, self.steps, self.spec.n_x, self.spec.n_u
        states, inputs = w[self._x_part].reshape(N + 1, n), w[self._u_part].reshape(N, m)
        blocks = []
        for bounds, lam in ((spec.input_bounds, lam_x[self._u_part].reshape(N, m)), (None, None),
                            (spec.state_bounds, lam_x[self._x_part].reshape(N + 1, n)[1:])):
            if lam is None:   # general stage constraints sit between the two kinds of bounds
                blocks.append(np.maximum(lam_g[self._n_dyn + 2 * self._n_epi:].reshape(N, self._n_s), 0.0))
                continue
            blocks += [np.maximum(sign * lam[:, [j]], 0.0) for j, sign in bound_rows(bounds)]
        multipliers = np.hstack(blocks).ravel()
        cost = float(theta @ total_features(spec, states, inputs))
        return Plan(inputs, states, multipliers, cost, status, "shooting")


def total_features(spec: ProblemSpec, states: np.ndarray, inputs: np.ndarray) -> np.ndarray:
    """:math:`\\sum_i\\phi(x_i, u_i)` (+ terminal features) of a trajectory, vectorised."""
    stages = stage_functions(spec)
    split = stages.split
    h = np.asarray(split.smooth(states[:-1].T, inputs.T), dtype=float).sum(axis=1)
    c = np.abs(np.asarray(split.kinks(states[:-1].T, inputs.T), dtype=float)).sum(axis=1)
    return h + split.D @ c + stages.terminal_features(states[-1])


# ---------------------------------------------------------------------- polish
class _NLPDerivatives:
    """Derivatives of the Lagrangian ``L = f + lam^T g`` from the NLP solver's own functions."""

    def __init__(self, nlp: ca.Function):
        self._grad = nlp.get_function("nlp_grad")
        self._jac = nlp.get_function("nlp_jac_g")
        self._hess = nlp.get_function("nlp_hess_l")

    def first(self, w, theta, lam) -> tuple[np.ndarray, np.ndarray]:
        """``(grad_w L, g)``."""
        out = self._grad(w, theta, 1.0, lam)
        return np.asarray(out[2], dtype=float).ravel(), np.asarray(out[1], dtype=float).ravel()

    def second(self, w, theta, lam):
        """``(J_g, hess_w L)`` as scipy sparse matrices (CSR)."""
        upper = self._hess(w, theta, 1.0, lam).sparse()   # the solver keeps the upper triangle
        return self._jac(w, theta)[1].sparse().tocsr(), (upper + upper.T - diags(upper.diagonal())).tocsr()


def _polish(kkt, theta, w, lam_g, lam_x, lo, hi, lbg, ubg, *, set_changes: int = 40):
    """Active-set Newton on the NLP's KKT conditions, starting from IPOPT's point.

    The active set (variables at a bound, inequality rows at a bound, all equality rows) is
    read from IPOPT's multipliers and values; Newton solves stationarity in the free
    variables together with the active rows as equalities.  Then, as in a primal-dual
    active-set method, *every* bound whose multiplier has the wrong sign is released at once
    (IPOPT leaves a state that settles next to its bound within its tolerance of it over
    hundreds of stages, all of them wrong-signed once fixed there), else every violated one
    is added; the point returned satisfies the KKT conditions on its active set, however it
    was reached.  The end of a saturated arc moves by one stage per change (a correction of
    ManipulationChain-v0 needed 9; before it the rate limits of its first 1.2 s sat 1e-9 to
    1e-8 inside their bounds, unpolished), hence up to 40 changes.  Returns ``(w, lam_g, lam_x)`` in CasADi's sign convention, or None if it
    does not converge.
    """
    scale = 1.0 + np.abs(kkt.first(w, theta, np.zeros(len(lbg)))[0]).max()
    g = kkt.first(w, theta, lam_g)[1]
    tol_x, tol_l = 1e-8 * (1.0 + np.abs(w)), 1e-8 * scale
    at_lo = (lo == hi) | (np.isfinite(lo) & ((w <= lo + tol_x) | (lam_x < -tol_l)))
    at_hi = ~at_lo & np.isfinite(hi) & ((w >= hi - tol_x) | (lam_x > tol_l))
    tol_g = 1e-8 * (1.0 + np.abs(g))
    r_lo = (lbg == ubg) | (np.isfinite(lbg) & ((g <= lbg + tol_g) | (lam_g < -tol_l)))
    r_hi = ~r_lo & np.isfinite(ubg) & ((g >= ubg - tol_g) | (lam_g > tol_l))
    for _ in range(set_changes):
        out = _newton(kkt, theta, w, lam_g, lo, hi, lbg, ubg, at_lo, at_hi, r_lo, r_hi, scale)
        if out is None:
            return None
        w, lam_g, lam_x, g = out
        sign_tol = 1e-9 * scale
        wrong = np.concatenate([np.where(at_hi & (lo != hi), -lam_x, 0.0), np.where(at_lo & (lo != hi), lam_x, 0.0),
                                np.where(r_hi & (lbg != ubg), -lam_g, 0.0), np.where(r_lo & (lbg != ubg), lam_g, 0.0)])
        if wrong.max() > sign_tol:
            _set_entries((at_hi, at_lo, r_hi, r_lo), wrong > sign_tol, False)
            continue
        free, inactive = ~(at_lo | at_hi), ~(r_lo | r_hi)
        violation = np.concatenate([np.where(free, lo - w, 0.0), np.where(free, w - hi, 0.0),
                                    np.where(inactive, lbg - g, 0.0), np.where(inactive, g - ubg, 0.0)])
        violation_tol = 1e-10 * (1.0 + np.abs(np.concatenate([w, w, g, g]))).max()
        if violation.max() > violation_tol:
            _set_entries((at_lo, at_hi, r_lo, r_hi), violation > violation_tol, True)
            continue
        return w, lam_g, lam_x
    return None


def _set_entries(masks, selected: np.ndarray, value: bool) -> None:
    """Set the entries of the concatenation of ``masks`` where ``selected`` is true (in place)."""
    start = 0
    for mask in masks:
        part = selected[start: start + len(mask)]
        mask[part] = value
        start += len(mask)


def _newton(kkt, theta, w, lam_g, lo, hi, lbg, ubg, at_lo, at_hi, r_lo, r_hi, scale, iters: int = 12):
    """Newton's method on (grad_free L = 0, active rows at their bounds) for a fixed active set."""
    w = np.where(at_lo, lo, np.where(at_hi, hi, w))
    free, act = ~(at_lo | at_hi), r_lo | r_hi
    target = np.where(r_lo, lbg, ubg)[act]
    lam = np.where(act, lam_g, 0.0)
    best = np.inf
    for _ in range(iters):
        grad, g = kkt.first(w, theta, lam)
        res = np.concatenate([grad[free], g[act] - target])
        err = np.abs(res).max(initial=0.0)
        if err <= 1e-13 * scale or err >= best:
            break
        best = err
        jac, hess = kkt.second(w, theta, lam)
        J, H = jac[act][:, free], hess[free][:, free]
        with warnings.catch_warnings():
            warnings.simplefilter("error", MatrixRankWarning)
            try:
                step = spsolve(bmat([[H, J.T], [J, None]], format="csc"), -res)
            except MatrixRankWarning:
                return None
        w[free] += step[: free.sum()]
        lam[act] += step[free.sum():]
    grad, g = kkt.first(w, theta, lam)
    if not (np.isfinite(w).all() and np.abs(np.concatenate([grad[free], g[act] - target])).max(initial=0.0)
            <= 1e-9 * scale):
        return None
    return w, lam, np.where(free, 0.0, -grad), g


# ---------------------------------------------------------------------- certificate
def kkt_residual(spec: ProblemSpec, theta, x0, inputs, *, active_tol: float = 1e-9,
                 kink_tol: float = 1e-9) -> float:
    """Largest violation of the KKT conditions of the N-step problem, N = ``len(inputs)``.

    Independent of the solver: the states are rolled out from ``x0``; the multipliers of
    the constraints with :math:`g \\ge -\\text{active\\_tol}` (:math:`\\lambda \\ge 0`) and the
    subgradients at the kinks with :math:`|c| \\le \\text{kink\\_tol}`
    (:math:`|w| \\le \\beta`) are the best ones for the condensed stationarity condition
    (a bounded least-squares fit; terms that act on one stage's inputs only are fitted stage
    by stage).

    Returns
    -------
    float
        ``max(|stationarity|_inf, max(g, 0), |lambda_i g_i|)``.
    """
    theta, x0 = check_theta_x0(spec, theta, x0)
    inputs = np.asarray(inputs, dtype=float).reshape(-1, spec.n_u)
    states = spec.rollout(x0, inputs)
    stages = stage_functions(spec)
    t = stages.evaluate(states, inputs)
    N, n, m = len(inputs), spec.n_x, spec.n_u
    beta = t.D.T @ theta
    kinks = (np.abs(t.c) <= kink_tol) & (beta[None, :] > 0)   # weightless |.| has no subgradient term
    fx, fu = t.feature_gradients(kinks)
    # items (x index or N for the end state, d/dx, u index or None, d/du, value, lower, upper)
    items = []
    for row, (j, sign) in zip(bound_values(spec.input_bounds, inputs), bound_rows(spec.input_bounds)):
        items += [(i, np.zeros(n), i, sign * np.eye(m)[j], row[i], 0.0, np.inf) for i in np.flatnonzero(row >= -active_tol)]
    for s in range(t.g.shape[1]):
        items += [(i, t.gx[i, s], i, t.gu[i, s], t.g[i, s], 0.0, np.inf) for i in np.flatnonzero(t.g[:, s] >= -active_tol)]
    for row, (j, sign) in zip(bound_values(spec.state_bounds, states[1:]), bound_rows(spec.state_bounds)):
        items += [(i + 1, sign * np.eye(n)[j], None, None, row[i], 0.0, np.inf) for i in np.flatnonzero(row >= -active_tol)]
    n_lam = len(items)
    items += [(i, t.cx[i, k], i, t.cu[i, k], 0.0, -beta[k], beta[k]) for i, k in zip(*np.nonzero(kinks))]
    spread = [it for it in items if it[2] is None or np.any(it[1])]
    # the constant column and the terms that act through the states, condensed together
    X, U = np.zeros((N, n, 1 + len(spread))), np.zeros((N, m, 1 + len(spread)))
    X[:, :, 0], U[:, :, 0] = np.einsum("ipn,p->in", fx, theta), np.einsum("ipm,p->im", fu, theta)
    end = np.zeros((n, 1 + len(spread)))
    end[:, 0] = stages.terminal_gradient(states[-1]).T @ theta
    for col, (ix, gx, iu, gu, *_rest) in enumerate(spread, start=1):
        (end[:, col] if ix == N else X[ix, :, col])[:] = gx
        if iu is not None:
            U[iu, :, col] = gu
    M = condense(t.A, t.B, X, U, end)
    if spread:   # a joint fit of every term (dense: state-acting constraints are few)
        cols = [M[:, 1:]] + [_input_column(N, m, it) for it in items if it[2] is not None and not np.any(it[1])]
        order = spread + [it for it in items if it[2] is not None and not np.any(it[1])]
        bounds = (np.array([it[5] for it in order]), np.array([it[6] for it in order]))
        G = np.column_stack(cols)
        z = lsq_linear(G, -M[:, 0], bounds=bounds, method="bvls", tol=1e-14).x
        residual = M[:, 0] + G @ z
        multipliers = {id(it): v for it, v in zip(order, z)}
    else:        # only input-local terms: one small fit per stage
        residual, multipliers = M[:, 0].reshape(N, m).copy(), {}
        by_stage = collections.defaultdict(list)
        for it in items:
            by_stage[it[2]].append(it)
        for i, local in by_stage.items():
            L = np.column_stack([it[3] for it in local])
            z = _bounded_fit(L, residual[i], [it[5] for it in local], [it[6] for it in local])
            residual[i] += L @ z
            multipliers.update({id(it): v for it, v in zip(local, z)})
    all_g = bound_values(spec.input_bounds, inputs) + list(t.g.T) + bound_values(spec.state_bounds, states[1:])
    violation = max((np.maximum(r, 0).max() for r in all_g), default=0.0)
    slack = max((abs(multipliers.get(id(it), 0.0) * it[4]) for it in items[:n_lam]), default=0.0)
    return float(max(np.abs(residual).max(), violation, slack))


def _bounded_fit(L: np.ndarray, r: np.ndarray, lower, upper) -> np.ndarray:
    """``argmin ||r + L z||`` over ``lower <= z <= upper``; in closed form for one column
    (``clip(-(l.r)/(l.l), lower, upper)``), by BVLS otherwise."""
    if L.shape[1] == 1:
        l, ll = L[:, 0], float(L[:, 0] @ L[:, 0])
        return np.clip([-(l @ r) / ll if ll > 0 else 0.0], lower, upper)
    return lsq_linear(L, -r, bounds=(lower, upper), method="bvls", tol=1e-14).x


def _input_column(N: int, m: int, item) -> np.ndarray:
    """The stationarity column of a term that acts on the inputs of one stage only."""
    col = np.zeros((N, m))
    col[item[2]] = item[3]
    return col.ravel()
