"""P1 shortest-path IOC with constraint learning (P1-12), registered as ``shortest-path``.

Math
----
If a demonstration is optimal for the infinite-horizon problem (P1-2), every segment
:math:`x(k..k+e), u(k..k+e-1)` of it is a *shortest path*: it minimises the stage costs
between its end points (Theorem 1, P1-3).  Eliminating the states (P1-6) gives (P1-7) with the
Lagrangian (P1-8)

.. math::

    \\mathcal{L} = \\nu^T\\big(F_e(U, x(k)) - x(k+e)\\big)
        + \\sum_{i=0}^{e-1} \\theta^T\\phi(F_i(U, x(k)), u_i) + \\lambda_i^T \\bar C(F_i(U, x(k)), u_i) ,

and its KKT conditions (P1-9) hold at the data.  With the candidate constraints
:math:`\\bar C` built from the data (P1 §2.2, :mod:`methods.candidates`) and the spec's known
constraints, the estimator solves the relaxed problem (P1-12)

.. math::

    \\min_{\\theta, \\nu, \\lambda, w} \\;
        \\big\\| \\nabla_U \\bar{\\mathcal{L}} \\,\\big|_{U = U^m} \\big\\|_2^2
    \\quad \\text{s.t.} \\quad \\lambda_{i,j} \\ge 0, \\;\\; \\lambda_{i,j} = 0 \\text{ where }
        \\bar C_j(x(k+i), u(k+i)) < 0 \\;\\; \\text{(P1-10b)},

    \\qquad |w_{i,m}| \\le (D^T\\theta)_m \\text{ at kinks}, \\;\\; c^T\\theta = v, \\;\\;
        \\theta \\ge \\theta_{\\min}, \\;\\; Q(\\theta) \\succeq 0 ,

a convex program (a semidefinite least-squares problem, P1 §3.1).  Details:

* **Stage cost linear in θ** with features :math:`\\phi = h + D|c|` (:mod:`ioc_envs.core.nonsmooth`):
  the nonsmooth :math:`r|u|` contributes :math:`r\\,\\mathrm{sign}(u_i)` where :math:`u_i \\ne 0`
  and a *subgradient variable* :math:`w_i \\in [-r, r]` where :math:`u_i = 0` (the
  subdifferential of :math:`r|u|` at 0), so data in the dead zone of the L1 cost are explained
  exactly.
* **States eliminated by costates.**  :math:`\\nabla_U\\bar{\\mathcal{L}}` is written with
  costates :math:`p_{i+1}` as variables, :math:`\\nabla_{u_i} = \\partial_u\\ell_i + B_i^Tp_{i+1}`
  with :math:`p_i = \\partial_x\\ell_i + A_i^Tp_{i+1}` as equality constraints
  (:mod:`ioc_envs.core.stages`), so every parameter of the program is a per-stage quantity and the
  program is sparse for any segment length and any candidate set.  The end costate is
  :math:`p_e = \\nu`, free: the end-point multiplier of the shortest path.  With ν = 0 (no
  terminal costs) this is the finite-horizon KKT method of [14] (Remark 2,
  :mod:`methods.kkt_finite_horizon`).
* **Normalisation and PSD.**  The spec's normalisation :math:`c^T\\theta = v` removes the scale
  (the pendulum fixes the weight of :math:`u^2` to 1), its lower bounds and PSD blocks
  (:math:`Q \\succeq 0`) are imposed.
* **Constraint learning (P1-11).**  :math:`\\Lambda_j = \\sum_i \\lambda_{i,j}`, summed over all
  stages and segments, measures how much candidate j shapes the data
  (``diagnostics["Lambda"]``).  Its units are those of the cost: θ and every multiplier scale
  together, and a method whose θ is off by a factor 20 (``kkt-finite-horizon`` on segments of
  an infinite-horizon demonstration) inflates every :math:`\\Lambda_j` by it.  The threshold is
  therefore applied on a stated scale, the **scaled** measure
  (``diagnostics["Lambda_scaled"]``)

  .. math::

      \\tilde\\Lambda_j = \\frac{\\sum_i \\big(\\lambda_{i,j}\\,\\|\\nabla\\bar C_j(z_i)\\| - \\rho_i\\big)_+}
          {\\sum_i \\|\\partial_u\\ell_i\\| + \\|B_i^Tp_{i+1}\\|} ,

  the constraint's force in the stationarity equations (P1-10a) beyond the fit's local misfit
  :math:`\\rho_i` (:func:`methods.stationarity.constraint_forces`: the larger residual the fit leaves
  at the nearest stages before and after i where no multiplier and no subgradient acts), as a
  fraction of the cost's own terms there (:func:`methods.stationarity.cost_scale`): invariant to
  the scale of θ and of the candidate's row.  A multiplier is a free variable of the least
  squares at its stage, so where the model does not fit the data exactly it takes up the misfit
  at any candidate point the data touch; force no larger than the misfit the fit leaves next to
  it is no evidence of a constraint.  On exact fits (noise-free data of the model class)
  :math:`\\rho_i` is round-off.  Candidate j is *identified* if :math:`\\tilde\\Lambda_j \\ge \\bar\\Lambda`
  (``threshold``, default :math:`10^{-3}` as in P1 §4: the constraint carries at least 0.1 % of
  the balance).  On the pendulum's saturated segments :math:`\\tilde\\Lambda \\approx 0.01`–0.3 for both
  methods.  ``kkt-finite-horizon``'s fits of Figure P1-2's segments after the saturation leave
  residuals of 1–7 (shortest-path's: 1e-14), and its multipliers took up that misfit at the data's
  extreme inputs: "u <= 4.035" (:math:`\\Lambda = 0.40`, force share :math:`5\\cdot10^{-4}`, from 1 s),
  "u <= 1.665" (1.01, :math:`1.4\\cdot10^{-3}`, from 1.1 s), "u >= -0.2246" (0.328 at the segment's
  first step where the next step's misfit is 0.369, :math:`3.3\\cdot10^{-3}`, from 2.2 s); beyond the
  misfit their :math:`\\tilde\\Lambda` is 0, and only u <= 5 is identified, on the segments that touch it.
  The fitted result plans with the identified constraints.
* **Kinks are no constraints.**  A candidate active only at kinks of the cost (u = 0 of
  :math:`r|u|`) with a gradient parallel to the kink's is not built: its multiplier would
  only split the subgradient there (``diagnostics["candidates_at_kinks"]``).
* **Convergence.**  The conic solution is polished by an exact active-set least-squares
  solve (:mod:`methods.stationarity`): badly conditioned segments (smallest singular value
  1e-7 of the largest) leave Clarabel at residuals of 1e-5 with θ tens of percent off; a fit
  whose polish cannot certify a residual the conic solve did not reach is
  ``"optimal_inaccurate"``.

* **Equivalent costs.**  Costs that differ by a term telescoping along the dynamics give the
  same shortest paths.  For the pendulum, :math:`\\sum_i 2x_{1,i}x_{2,i} = (x_{1,e}^2 -
  x_{1,0}^2)/T_s - T_s\\sum_i x_{2,i}^2` along the Euler step :math:`x_1^+ = x_1 + T_sx_2`, so
  only :math:`Q_{22} - T_sQ_{12}` is determined — on segments and in (P1-2) itself.  Such
  directions (null vectors of the stationarity map in (θ, ν) with the multipliers fixed) are
  reported in ``diagnostics["unidentified_directions"]``, and the least-norm equivalent θ
  (PSD blocks in Frobenius norm) is returned; for the pendulum :math:`Q_{12} = -T_sQ_{22}/2`,
  0.5 % from the truth.  The finite-horizon method has no such freedom (its free end state
  sees the boundary term), which is why it can use :math:`Q_{12}` as a terminal cost.
* **Costs that couple steps (stage forms).**  A spec whose objective is not a sum of stage
  costs of (x, u) — ``ConstrainedLQ-v0``'s input increments — is fitted on its declared stage
  form (:class:`ioc_envs.StageForm`, :meth:`methods.base.Estimator.fit_target`): the lifted
  state :math:`\\tilde x = (x, a)` carries the memory :math:`a` (previous input, an
  indicator), the data are lifted, θ keeps its names and order, and the result plans the
  original problem.  Candidates are built on the original (x, u) and padded with zeros on
  :math:`a` (:meth:`~methods.candidates.CandidateSet.padded`): bounds on the memory would
  only repeat the input bounds or be constant (the indicator), i.e. facets without
  information.  The spec's known constraints (|u| <= 1) stay known rows with free
  multipliers.  End-point multipliers of memory coordinates the inputs cannot move (the
  indicator) are not determined; they do not count as unidentified directions of θ.  A
  full-horizon optimum has a free end state, so ν = 0 there and both this method and the
  finite-horizon one are exact (ν is reported in ``diagnostics["end_multipliers"]``, on the
  lifted state); whole demonstrations or prefixes can be fitted, not segments from the middle
  (the lift starts at step 0).  Convex-hull candidates of one 11-step demonstration make
  almost every point a vertex whose facets absorb its equation: ``"ill_posed"``.

The cvxpy problem uses Parameters for all data and is compiled once per structure (segment
lengths up to 400 steps, up to 16 constraint rows) and reused (DPP), so repeated fits on
segments of one length cost one Clarabel solve each; longer segments and many candidate
rows (convex hulls) get a program with constant data per fit.  The residual *norm* is
minimised (same minimiser as its square), so the solver tolerance applies to the residual.

Failure modes: segments with fewer stationarity equations than unknowns raise ``DataError``;
if the equations do not determine θ beyond the equivalent costs (e.g. most inputs sit on
an active candidate, whose multipliers absorb their equations), the status is
``"ill_posed"``.  Noisy data break exact saturation and exact zeros of :math:`r|u|`: set
``active_tol`` and ``kink_tol`` to the noise level.
"""

from __future__ import annotations

import dataclasses
import functools
import warnings
from typing import ClassVar

import cvxpy as cp
import numpy as np
from scipy import sparse
from scipy.optimize import nnls

from ioc_envs import ConfigError, DataError, ProblemSpec, SolveError
from ioc_envs.core.stages import StageTerms, bound_rows, bound_values, condense, find_kinks, stage_functions
from methods.admissible import parameter_constraints
from methods.base import FAILED, ILL_POSED, INACCURATE, OPTIMAL, FittedResult
from methods.candidates import KINDS, CandidateSet, build_candidates
from methods.normalised import ParametrisedEstimator, normalised_parametrisation
from methods.numerics import RANK_RTOL, range_basis, shared_null_directions
from methods.stationarity import constraint_forces, cost_scale, polish, residual_norm
from methods.validation import check, check_choice

__all__ = ["ShortestPath", "learned_params"]


# ---------------------------------------------------------------------- data of one segment
@dataclasses.dataclass
class _Segment:
    """Stage terms and constraint rows of one segment (rows: known constraints, then candidates)."""

    terms: StageTerms
    fx: np.ndarray        # (e, p, n) feature gradients, kinks left out
    fu: np.ndarray        # (e, p, m)
    gx: np.ndarray        # (e, n_rows, n)
    gu: np.ndarray        # (e, n_rows, m)
    values: np.ndarray    # (e, n_rows)
    active: np.ndarray    # (e, n_rows) bool: lambda may be positive (P1-10b)
    kinks: np.ndarray     # (e, n_k) bool
    terminal: np.ndarray  # (p, n) gradient of terminal features at x_e

    @property
    def steps(self) -> int:
        return self.terms.n_stages


def _known_rows(spec: ProblemSpec, states, inputs, terms: StageTerms):
    """The spec's own stage constraints as rows on (x_i, u_i): input bounds, g(x, u), state bounds."""
    e, n, m = len(inputs), spec.n_x, spec.n_u
    values, gx, gu = [], [], []
    for bounds, data, offset in ((spec.input_bounds, inputs, None), (spec.state_bounds, states[:e], n)):
        for value, (j, sign) in zip(bound_values(bounds, data), bound_rows(bounds)):
            grad_x, grad_u = np.zeros((e, n)), np.zeros((e, m))
            (grad_u if offset is None else grad_x)[:, j] = sign
            values.append(value[:, None])
            gx.append(grad_x[:, None])
            gu.append(grad_u[:, None])
        if offset is None and terms.g.shape[1]:
            values.append(terms.g)
            gx.append(terms.gx)
            gu.append(terms.gu)
    if not values:
        return np.zeros((e, 0)), np.zeros((e, 0, n)), np.zeros((e, 0, m))
    return np.hstack(values), np.concatenate(gx, axis=1), np.concatenate(gu, axis=1)


def _known_labels(spec: ProblemSpec) -> list[str]:
    labels = []
    for bounds, prefix in ((spec.input_bounds, "u"), (None, None), (spec.state_bounds, "x")):
        if prefix is None:
            labels += [f"g{s} <= 0" for s in range(stage_functions(spec).n_stage_constraints)]
            continue
        for j, sign in bound_rows(bounds):
            value = bounds[1][j] if sign > 0 else bounds[0][j]
            labels.append(f"{prefix}{j} {'<=' if sign > 0 else '>='} {value:g}")
    return labels


def _known_bound_rows(spec: ProblemSpec) -> tuple[np.ndarray, np.ndarray]:
    """The spec's input and state bounds as unit rows :math:`P_j z \\le p_j` on :math:`z = [x; u]`."""
    rows, rhs = [], []
    for bounds, offset in ((spec.input_bounds, spec.n_x), (spec.state_bounds, 0)):
        for j, sign in bound_rows(bounds):
            row = np.zeros(spec.n_x + spec.n_u)
            row[offset + j] = sign
            rows.append(row)
            rhs.append(bounds[1][j] if sign > 0 else -bounds[0][j])
    return np.array(rows).reshape(-1, spec.n_x + spec.n_u), np.array(rhs)


def _drop_known(cands: CandidateSet, spec: ProblemSpec, n_x: int, rtol: float = 1e-6) -> CandidateSet:
    """Candidates that repeat a known bound of ``spec`` carry no information: drop them.

    ``cands`` are rows on the first ``n_x`` states and the inputs (the original (x, u) of a
    stage form's ``spec``); a candidate repeats a bound if its row, scaled to a unit normal,
    equals the bound's row to ``rtol`` (a looser tolerance than round-off: a nearly parallel
    copy of a known row would only share its multiplier).
    """
    known_P, known_p = _known_bound_rows(spec)
    n_lin = len(cands.p)
    if not (len(known_p) and n_lin):
        return cands
    P = cands.padded(n_x, spec.n_x - n_x).P
    scale = np.linalg.norm(P, axis=1)
    P, p = P / scale[:, None], cands.p / scale
    same = ((np.abs(P[:, None, :] - known_P[None]).max(axis=2) <= rtol)
            & (np.abs(p[:, None] - known_p[None]) <= rtol * np.maximum(1.0, np.abs(known_p))[None]))
    keep = [j for j in range(cands.n_rows) if j >= n_lin or not same[j].any()]
    return cands if len(keep) == cands.n_rows else cands.select(keep)


def _rows_at_kinks(segments: list[_Segment], n_known: int, n_cands: int, rtol: float = 1e-9) -> list[int]:
    """Candidates that sit on a kink of the cost wherever they are active (indices into the candidates).

    At a kink :math:`c_k(z_i) = 0` of a nonsmooth feature (u = 0 of :math:`r|u|`) the
    subgradient :math:`w_{i,k}\\nabla c_k` already explains the data; a candidate whose gradient
    is parallel to :math:`\\nabla c_k` there (e.g. ``u >= 0`` built from inputs whose smallest
    value is the dead zone's 0) would only split :math:`w` into a multiplier and a subgradient,
    and its :math:`\\Lambda_j` would measure the kink, not a constraint.  Such a candidate is
    not built: the data cannot tell a constraint on the kink from the kink itself.  A
    candidate is "at a kink" if it is active somewhere and, at every point where it is, some
    kink argument is zero with a gradient parallel to the candidate's (cosine ``1 - rtol``).
    """
    out = []
    for j in range(n_cands):
        row, points = n_known + j, 0
        at_kink = True
        for seg in segments:
            for i in np.flatnonzero(seg.active[:, row]):
                points += 1
                g = np.r_[seg.gx[i, row], seg.gu[i, row]]
                C = np.hstack([seg.terms.cx[i], seg.terms.cu[i]])[seg.kinks[i]]
                cos = np.abs(C @ g) / np.maximum(np.linalg.norm(C, axis=1) * np.linalg.norm(g), 1e-300)
                if not (cos >= 1.0 - rtol).any():
                    at_kink = False
                    break
            if not at_kink:
                break
        if points and at_kink:
            out.append(j)
    return out


def _drop_ineffective(terms: StageTerms, gx: np.ndarray, gu: np.ndarray, active: np.ndarray,
                      end_point: bool = False) -> None:
    """Mark inactive the active rows whose multipliers the data cannot determine (in place).

    A row without input gradient acts through the states only; if its condensed column is
    zero (e.g. a bound on the fixed x_0, or on a state the first input does not reach yet)
    its multiplier would be arbitrary, and Lambda_j (P1-11) meaningless.  With the free
    end-point multiplier ν of (P1-8) (``end_point``), the same holds for a row whose column
    ν can reproduce: a state bound active at the end of a segment (where a monotone motion
    has its extreme, so that a box candidate sits there) only shifts ν.  Likewise for a row
    whose column the active rows *with* an input gradient reproduce with non-negative
    multipliers (and ν): a velocity extreme reached at the end of a saturated acceleration
    (:math:`v_i = v_0 + T_s\sum_{k<i} a_k` with every :math:`a_k` on its bound) is explained
    as well by the acceleration bounds' multipliers as by its own, so its own is not
    determined — a constraint the data cannot show.
    """
    stage, row = np.nonzero(active & (np.abs(gu).max(axis=2) == 0))
    if not len(stage):
        return
    e, n, m = gx.shape[0], gx.shape[2], gu.shape[2]
    M = _condensed_rows(terms, gx, gu, stage, row)
    scale = 1.0 + np.abs(gx[stage, row]).max(axis=1)
    dead = np.linalg.norm(M, axis=0) <= 1e-12 * scale
    basis = np.zeros((e * m, 0))
    if end_point:
        N = condense(terms.A, terms.B, np.zeros((e, n, n)), np.zeros((e, m, n)), np.eye(n))
        basis = range_basis(N)
    rest = M - basis @ (basis.T @ M)
    tol = 1e-9 * (scale + np.linalg.norm(M, axis=0))
    dead |= np.linalg.norm(rest, axis=0) <= tol
    with_input = np.nonzero(active & (np.abs(gu).max(axis=2) > 0))
    if len(with_input[0]) and not dead.all():
        G = _condensed_rows(terms, gx, gu, *with_input)
        G -= basis @ (basis.T @ G)
        for col in np.flatnonzero(~dead):      # reproduced to round-off of the column itself
            dead[col] = nnls(G, rest[:, col])[1] <= 1e-9 * np.linalg.norm(M[:, col])
    active[stage[dead], row[dead]] = False


def _condensed_rows(terms: StageTerms, gx: np.ndarray, gu: np.ndarray, stage: np.ndarray,
                    row: np.ndarray) -> np.ndarray:
    """Columns (e m, q) of the rows ``(stage, row)`` in the condensed stationarity equations."""
    e, n, m, q = gx.shape[0], gx.shape[2], gu.shape[2], len(stage)
    X, U = np.zeros((e, n, q)), np.zeros((e, m, q))
    X[stage, :, np.arange(q)] = gx[stage, row]
    U[stage, :, np.arange(q)] = gu[stage, row]
    return condense(terms.A, terms.B, X, U, np.zeros((n, q)))


# ---------------------------------------------------------------------- the convex program
def _coefficients(data: _Segment, n_rows: int, n_kinks: int, end_point: bool) -> dict[str, np.ndarray]:
    """The numbers of one segment's part of (P1-12), by coefficient name."""
    t, e, n, m = data.terms, data.steps, data.fx.shape[2], data.fu.shape[2]
    c = {}
    for a in range(m):
        c[f"FU{a}"], c[f"B{a}"] = data.fu[:, :, a], t.B[:, :, a]
        if n_rows:
            c[f"GU{a}"] = data.gu[:, :, a]
        if n_kinks:
            c[f"CU{a}"] = t.cu[:, :, a]
    if n_rows:
        c["INACT"] = (~data.active).astype(float)
    for k in range(n_kinks):
        c[f"DK{k}"] = data.kinks[:, [k]] * t.D[:, k][None, :]
    for b in range(n if e > 1 else 0):
        c[f"FX{b}"], c[f"A{b}"] = data.fx[1:, :, b], t.A[1:, :, b]
        if n_rows:
            c[f"GX{b}"] = data.gx[1:, :, b]
        if n_kinks:
            c[f"CX{b}"] = t.cx[1:, :, b]
    if not end_point:
        c["FT"] = data.terminal.T
    return c


class _Program:
    """(P1-12) for one structure, as a cvxpy problem.

    Without ``data`` every coefficient is a Parameter: the problem is compiled once (DPP) and
    re-solved for every segment of the same structure — worth it for the short segments fitted
    over and over (P1 §3).  With ``data`` the coefficients are constants (cvxpy's compilation
    of a DPP problem grows superlinearly with the segment length, a constant one does not).
    The multipliers of the constraint rows are a dense (e, n_rows) variable masked by (P1-10b),
    or with ``sparse_multipliers`` one variable per active (stage, row) pair (many rows, e.g.
    convex-hull facets).
    """

    def __init__(self, spec: ProblemSpec, lengths: tuple[int, ...], n_rows: int, n_kinks: int,
                 end_point: bool, data: list[_Segment] | None = None, sparse_multipliers: bool = False):
        p, n, m = spec.n_params, spec.n_x, spec.n_u
        self.shape = (n_rows, n_kinks, end_point)
        self.theta = cp.Variable(p, name="theta")
        cons = parameter_constraints(spec, self.theta)
        residuals, self.params, self.multipliers = [], [], []
        for d, e in enumerate(lengths):
            values = None if data is None else _coefficients(data[d], n_rows, n_kinks, end_point)
            params: dict[str, cp.Parameter] = {}

            def coef(key, shape):
                if values is not None:
                    return values[key]
                params[key] = cp.Parameter(shape, name=f"{key}_{d}")
                return params[key]

            P = cp.Variable((e, n))
            lam_u, lam_x, lam = self._multiplier_terms(coef, e, n, m, n_rows, cons,
                                                       data[d] if sparse_multipliers else None)
            W = cp.Variable((e, n_kinks)) if n_kinks else None
            for k in range(n_kinks):                                            # w in beta * [-1, 1]
                bound = coef(f"DK{k}", (e, p)) @ self.theta
                cons += [W[:, k] <= bound, -W[:, k] <= bound]
            for a in range(m):  # stationarity in u_i (P1-10a): the least-squares residual
                r = coef(f"FU{a}", (e, p)) @ self.theta + cp.sum(cp.multiply(coef(f"B{a}", (e, n)), P), axis=1)
                r = r + lam_u[a] if lam_u else r
                if n_kinks:
                    r = r + cp.sum(cp.multiply(coef(f"CU{a}", (e, n_kinks)), W), axis=1)
                residuals.append(r)
            for b in range(n if e > 1 else 0):  # costate recursion p_i = dl/dx_i + A_i^T p_{i+1}
                rhs = coef(f"FX{b}", (e - 1, p)) @ self.theta \
                    + cp.sum(cp.multiply(coef(f"A{b}", (e - 1, n)), P[1:]), axis=1)
                rhs = rhs + lam_x[b] if lam_x else rhs
                if n_kinks:
                    rhs = rhs + cp.sum(cp.multiply(coef(f"CX{b}", (e - 1, n_kinks)), W[1:]), axis=1)
                cons.append(P[:-1, b] == rhs)
            if not end_point:  # finite horizon: p_e = terminal gradient (nu = 0, Remark 2)
                cons.append(P[e - 1] == coef("FT", (n, p)) @ self.theta)
            self.params.append(params)
            self.multipliers.append((P, lam, W))
        # minimising the norm (not its square) makes the solver tolerance apply to the residual itself
        self.problem = cp.Problem(cp.Minimize(cp.norm(cp.hstack(residuals), 2)), cons)

    @staticmethod
    def _multiplier_terms(coef, e, n, m, n_rows, cons, data: _Segment | None):
        """Multiplier variable and its terms in the u- and x-rows of one segment.

        Returns ``(u_terms, x_terms, lam)`` with ``lam`` a dense (e, n_rows) variable, or a
        pair ``(variable, (stage, row))`` of the active pairs when ``data`` is given.
        """
        if not n_rows:
            return [], [], None
        if data is None:
            lam = cp.Variable((e, n_rows), nonneg=True)
            cons.append(cp.multiply(coef("INACT", (e, n_rows)), lam) == 0)      # (P1-10b)
            u_terms = [cp.sum(cp.multiply(coef(f"GU{a}", (e, n_rows)), lam), axis=1) for a in range(m)]
            x_terms = [cp.sum(cp.multiply(coef(f"GX{b}", (e - 1, n_rows)), lam[1:]), axis=1)
                       for b in range(n if e > 1 else 0)]
            return u_terms, x_terms, lam
        stage, row = np.nonzero(data.active)                                      # (P1-10b)
        if not len(stage):
            return [], [], None
        lam, cols, inner = cp.Variable(len(stage), nonneg=True), np.arange(len(stage)), stage >= 1
        u_terms = [sparse.csr_matrix((data.gu[stage, row, a], (stage, cols)), shape=(e, len(stage))) @ lam
                   for a in range(m)]
        x_terms = [sparse.csr_matrix((data.gx[stage, row, b][inner], (stage[inner] - 1, cols[inner])),
                                     shape=(e - 1, len(stage))) @ lam for b in range(n if e > 1 else 0)]
        return u_terms, x_terms, (lam, (stage, row))

    def solve(self, segments: list[_Segment], solver: str):
        """Solve for the segments' data; returns theta, (lambda, w, nu) per segment, status."""
        for params, data in zip(self.params, segments):
            values = _coefficients(data, *self.shape) if params else {}
            for key, param in params.items():
                param.value = values[key]
        try:
            with warnings.catch_warnings():   # an inaccurate solve is reported in the status
                warnings.simplefilter("ignore", UserWarning)
                # no warm start: Clarabel would reuse the scaling of the previous segment's data
                self.problem.solve(solver=solver, warm_start=False)
        except cp.error.SolverError as exc:
            raise SolveError(f"{solver} failed on the KKT program: {exc}", FAILED) from None
        status = {"optimal": OPTIMAL, "optimal_inaccurate": INACCURATE}.get(self.problem.status)
        if status is None or self.theta.value is None:
            raise SolveError(f"KKT program: {self.problem.status}", self.problem.status or FAILED)
        out = []
        for (P, lam_var, W), data in zip(self.multipliers, segments):
            lam = np.zeros(data.values.shape)
            if isinstance(lam_var, tuple):
                lam[lam_var[1]] = lam_var[0].value
            elif lam_var is not None:
                lam = lam_var.value * data.active
            w = W.value * data.kinks if W is not None else np.zeros(data.kinks.shape)
            out.append((np.maximum(lam, 0.0), w, P.value[-1]))
        return np.asarray(self.theta.value, dtype=float), out, status


#: programs with up to this many constraint rows and steps are compiled once and cached;
#: larger ones are built with constant data per fit (see :class:`_Program`)
_DENSE_ROWS = 16
_CACHED_STEPS = 400


@functools.lru_cache(maxsize=16)
def _program(spec: ProblemSpec, lengths: tuple[int, ...], n_rows: int, n_kinks: int, end_point: bool) -> _Program:
    return _Program(spec, lengths, n_rows, n_kinks, end_point)


# ---------------------------------------------------------------------- results
def learned_params(spec: ProblemSpec, theta: np.ndarray) -> dict[str, np.ndarray]:
    """``theta``, every PSD block as a matrix (e.g. ``Q``) and the other parameters by name."""
    params = {"theta": theta, **spec.psd_matrices(theta)}
    in_blocks = {v for _, matrix in spec.psd_blocks for row in matrix for v in row}
    params.update({name: np.array(theta[i]) for i, name in enumerate(spec.param_names) if name not in in_blocks})
    return params


# ---------------------------------------------------------------------- the estimator
@dataclasses.dataclass
class ShortestPath(ParametrisedEstimator):
    """P1 shortest-path IOC (P1-12) with candidate constraints (P1-11).

    Fits stage-cost specs, and specs with a stage form (fitted on the lifted state, see the
    module docstring).

    Parameters
    ----------
    candidates : {"input-bounds", "box", "convex-hull", "ellipsoid", "none"}
        Candidate constraint set built from the data (:mod:`methods.candidates`), on the
        original (x, u) also for a stage form.
    threshold : float
        :math:`\\bar\\Lambda`: candidate j is identified if its scaled multiplier sum
        :math:`\\tilde\\Lambda_j \\ge \\bar\\Lambda` (its force beyond the fit's local misfit as a
        fraction of the cost's terms in the stationarity equations, module docstring).
    active_tol : float
        A constraint row may have a positive multiplier where its value is at least
        ``-active_tol * (1 + |z|)`` (P1-10b; candidates are exactly active at their extreme points).
    kink_tol : float
        A kink argument counts as zero (subgradient variable) where ``|c| <= kink_tol * (1 + |z|)``.
    rank_tol : float
        Relative singular-value threshold of the identifiability check (the rank rule of
        :mod:`methods.numerics`).
    max_candidates : int
        Largest admissible number of convex-hull facets.
    candidate_groups : tuple of tuples of int, optional
        Coordinates of the stage point :math:`[x; u]` on which separate ``"box"`` or
        ``"convex-hull"`` candidates are built (P1 §4.2: one polytope per joint group, none on
        coordinates in no group); default all coordinates together.
    solver : str
        cvxpy solver (default Clarabel).
    """

    name: ClassVar[str] = "shortest-path"
    requires: ClassVar[frozenset[str]] = frozenset({"stage-cost"})
    uses_stage_form: ClassVar[bool] = True
    exact_horizon: ClassVar[bool] = False
    #: the end-point term nu^T (F_e(U) - x(k+e)) of (P1-8); False gives Remark 2's finite horizon
    end_point: ClassVar[bool] = True

    candidates: str = "input-bounds"
    threshold: float = 1e-3
    active_tol: float = 1e-9
    kink_tol: float = 1e-9
    rank_tol: float = RANK_RTOL
    max_candidates: int = 500
    candidate_groups: tuple[tuple[int, ...], ...] | None = None
    solver: str = "CLARABEL"

    def __post_init__(self):
        check_choice(self.name, "candidates", self.candidates, KINDS)
        check(self.name, "non-negative", threshold=self.threshold, active_tol=self.active_tol,
              kink_tol=self.kink_tol, rank_tol=self.rank_tol)
        check(self.name, "positive integer", max_candidates=self.max_candidates)
        if self.candidate_groups is not None:
            try:
                groups = tuple(tuple(int(j) for j in g) for g in self.candidate_groups)
            except (TypeError, ValueError):
                raise ConfigError(f"{self.name}: candidate_groups must be sequences of integers, got "
                                  f"{self.candidate_groups!r}") from None
            if not groups or any(not g for g in groups):
                raise ConfigError(f"{self.name}: candidate_groups must be non-empty, got {self.candidate_groups!r}")
            self.candidate_groups = groups
        if self.solver not in cp.installed_solvers():
            raise ConfigError(f"{self.name}: solver {self.solver!r} is not installed ({cp.installed_solvers()})")

    # -------------------------------------------------------------- fit
    def _fit(self, problem, demos, rng) -> FittedResult:
        # a spec without stage costs is fitted on its stage form (lifted state, same theta);
        # candidates stay on the original (x, u): the memory coordinates of the lifted state
        # (previous inputs, indicators) would only give copies of input bounds and constant facets
        spec, data = self.fit_target(problem, demos)
        self._check_lengths(spec, data)
        stages = stage_functions(spec)
        Z = np.vstack([np.hstack([x[: len(u)], u]) for x, u in demos])
        known = _known_labels(spec)
        cands = _drop_known(build_candidates(self.candidates, Z, problem.n_x, problem.n_u,
                                             max_rows=self.max_candidates, groups=self.candidate_groups),
                            spec, problem.n_x)
        segments = [self._segment(spec, stages, x, u, cands.padded(problem.n_x, spec.n_x - problem.n_x))
                    for x, u in data]
        at_kinks = _rows_at_kinks(segments, len(known), cands.n_rows)
        if at_kinks:     # a kink of the cost is no constraint: build no candidate there
            dropped = [cands.labels[j] for j in at_kinks]
            cands = cands.select([j for j in range(cands.n_rows) if j not in at_kinks])
            segments = [self._segment(spec, stages, x, u, cands.padded(problem.n_x, spec.n_x - problem.n_x))
                        for x, u in data]
        else:
            dropped = []
        n_rows, n_kinks = segments[0].values.shape[1], stages.n_kinks
        lengths = tuple(s.steps for s in segments)
        if n_rows <= _DENSE_ROWS and sum(lengths) <= _CACHED_STEPS:
            program = _program(spec, lengths, n_rows, n_kinks, self.end_point)
        else:
            program = _Program(spec, lengths, n_rows, n_kinks, self.end_point, data=segments,
                               sparse_multipliers=n_rows > _DENSE_ROWS)
        try:
            theta, per_segment, status = program.solve(segments, self.solver)
        except SolveError as exc:
            return FittedResult(self.name, problem, {}, exc.status, diagnostics={"error": str(exc)})
        theta, per_segment, status, polish_info = self._polish(spec, segments, per_segment, theta, status)
        directions, theta, per_segment, ill_posed = self._equivalent_costs(spec, segments, per_segment, theta)
        theta = spec.project_params(theta)          # solver round-off, e.g. r = -7e-9
        if ill_posed:
            status = ILL_POSED
        lam_sum = sum(lam.sum(axis=0) for lam, _, _ in per_segment)          # Lambda_j (P1-11)
        n_known = len(known)
        Lambda = lam_sum[n_known:]
        # Lambda_j scaled by the cost's share of the stationarity equations, counting only the force
        # beyond the fit's misfit (module docstring)
        scale = cost_scale(segments, per_segment, theta, self.end_point)
        forces = constraint_forces(segments, per_segment, theta, self.end_point)[n_known:]
        scaled = forces / scale if scale > 0 else np.zeros_like(forces)
        # an ill-posed fit identifies nothing: its multipliers are not determined either
        identified = cands.select(np.flatnonzero(scaled >= self.threshold) if status != ILL_POSED else [])
        residual = residual_norm(segments, per_segment, theta, self.end_point)
        diagnostics = {
            "residual_norm": residual,
            "candidate_kind": cands.kind,
            "candidates": [{"label": label, "Lambda": float(v), "Lambda_scaled": float(sv),
                            "identified": label in identified.labels}
                           for label, v, sv in zip(cands.labels, Lambda, scaled)],
            "Lambda": {label: float(v) for label, v in zip(cands.labels, Lambda)},
            "Lambda_scaled": {label: float(v) for label, v in zip(cands.labels, scaled)},
            "cost_scale": scale,
            "known_constraints": {label: float(v) for label, v in zip(known, lam_sum[:n_known])},
            "threshold": self.threshold,
            "kinks": int(sum(s.kinks.sum() for s in segments)),
            "active_candidate_points": int(sum(s.active[:, n_known:].sum() for s in segments)),
            "unidentified_directions": directions.T.tolist(),
            "candidates_at_kinks": dropped,
            **polish_info,
        }
        if self.end_point:
            diagnostics["end_multipliers"] = [nu.tolist() for _, _, nu in per_segment]
        return FittedResult(self.name, problem, learned_params(problem, theta), status,
                            identified_constraints=identified.constraints(), constraint_candidates=cands.n_rows,
                            diagnostics=diagnostics)

    def _polish(self, spec, segments, per_segment, theta, status):
        """The exact active-set solve of :mod:`methods.stationarity` after the conic one.

        The polished solution replaces the conic one where its residual is not larger; the fit
        is ``"optimal"`` only if the polish certifies it, or if the conic residual is already as
        small as the polished one (to 10 % and 1e-12 of the data's scale); otherwise the conic
        solver stopped early and the status is ``"optimal_inaccurate"``.
        """
        conic = residual_norm(segments, per_segment, theta, self.end_point)
        polished = polish(spec, segments, per_segment, theta, self.end_point, rtol=self.rank_tol,
                          weights=_matrix_norm_weights(spec))
        info = {"conic_residual_norm": conic}
        if polished is None:
            return theta, per_segment, status, {**info, "polish": "skipped (too large)"}
        info.update(polish=("certified" if polished.certified else "not certified"),
                    polish_rounds=polished.rounds)
        if polished.residual <= conic:
            theta, per_segment = polished.theta, polished.per_segment
        floor = 1.1 * polished.residual + 1e-12 * _data_scale(segments, theta)
        if not (polished.certified and polished.residual <= conic) and conic > floor and status == OPTIMAL:
            status = INACCURATE
        return theta, per_segment, status, info

    def _check_lengths(self, problem: ProblemSpec, demos) -> None:
        """Enough stationarity equations for the unknowns (theta up to scale, nu per segment)."""
        equations = sum(len(u) for _, u in demos) * problem.n_u
        unknowns = problem.n_params - 1 + self.end_point * problem.n_x * len(demos)
        if equations <= unknowns:
            need = int(np.ceil((unknowns + 1) / (problem.n_u * len(demos))))
            raise DataError(f"{self.name}: segments too short: {equations} stationarity equations for "
                            f"{unknowns} unknowns (parameters up to scale{', end-point multipliers' * self.end_point}); "
                            f"use segments of at least {need} steps")

    def _segment(self, problem, stages, states, inputs, cands: CandidateSet) -> _Segment:
        e, n = len(inputs), problem.n_x
        terms = stages.evaluate(states, inputs)
        kinks, scale = find_kinks(terms.c, states, inputs, self.kink_tol)
        fx, fu = terms.feature_gradients(kinks)
        values, gx, gu = _known_rows(problem, states, inputs, terms)
        tol = np.zeros(values.shape[1])
        if cands.n_rows:
            Z = np.hstack([states[:e], inputs])
            grads = cands.gradients(Z)
            values = np.hstack([values, cands.values(Z)])
            gx = np.concatenate([gx, grads[:, :, :n]], axis=1)
            gu = np.concatenate([gu, grads[:, :, n:]], axis=1)
            tol = np.r_[tol, cands.tolerance]
        active = values >= -(self.active_tol + tol[None, :]) * scale[:, None]
        _drop_ineffective(terms, gx, gu, active, self.end_point)
        return _Segment(terms, fx, fu, gx, gu, values, active, kinks, stages.terminal_gradient(states[e]))

    def _equivalent_costs(self, problem, segments, per_segment, theta):
        """Unidentified directions of theta and the minimum-norm equivalent parameters.

        The stationarity residual is linear in (eta, nu, lambda, w) with theta = theta0 + E eta
        (the normalisation, :func:`~methods.normalised.normalised_parametrisation`).  A null
        vector of the map (eta, nu) -> residual changes theta without changing any residual
        or multiplier: the two costs are *equivalent* on shortest paths — for the pendulum,
        the cross term :math:`2x_1x_2` telescopes along the Euler dynamics,
        :math:`\\sum_i 2x_{1,i}x_{2,i} = (x_{1,e}^2 - x_{1,0}^2)/T_s - T_s\\sum_i x_{2,i}^2`, so
        only :math:`Q_{22} - T_sQ_{12}` is determined.  Among equivalent parameters the one
        of least norm is returned — PSD blocks measured as matrices (Frobenius norm, so a
        symmetric off-diagonal entry counts twice) — as far as the parameter constraints and
        :math:`|w| \\le \\beta` allow, with the end-point multipliers moved along.  If the free multipliers open further
        directions (e.g. most inputs on an active candidate, whose multipliers absorb their
        equations), the data do not determine the cost and the result is ill-posed.

        Returns
        -------
        directions : ndarray, shape (p, k)
            Orthonormal unidentified directions of theta.
        theta, per_segment
            The equivalent parameters and multipliers.
        ill_posed : bool
        """
        theta0, E, _ = normalised_parametrisation(problem)
        beta = segments[0].terms.D.T @ theta
        q_eta, q_nu, n, m = E.shape[1], problem.n_x * self.end_point, problem.n_x, problem.n_u
        fixed, free = [], []
        w_tol = 1e-9 * max(1.0, np.abs(theta).max())
        for seg, (lam, w, _) in zip(segments, per_segment):
            t, e = seg.terms, seg.steps
            items = [(i, seg.gx[i, j], seg.gu[i, j]) for i, j in np.argwhere(lam > self.threshold * 1e-3)]
            items += [(i, t.cx[i, k], t.cu[i, k]) for i, k in
                      np.argwhere(seg.kinks & (np.abs(w) < beta - w_tol) & (beta > w_tol))]
            # multipliers of input-only rows act on their own stage's equations: project them out
            # below instead of carrying thousands of columns into the SVD
            local = [(i, gu) for i, gx, gu in items if not np.any(gx)]
            spread = [(i, gx, gu) for i, gx, gu in items if np.any(gx)]
            q = q_eta + q_nu + len(spread)
            X, U = np.zeros((e, n, q)), np.zeros((e, m, q))
            X[:, :, :q_eta] = seg.fx.transpose(0, 2, 1) @ E
            U[:, :, :q_eta] = seg.fu.transpose(0, 2, 1) @ E
            end = np.zeros((n, q))
            if not self.end_point:
                end[:, :q_eta] = seg.terminal.T @ E
            end[:, q_eta: q_eta + q_nu] = np.eye(n)[:, :q_nu]
            for col, (i, gx, gu) in enumerate(spread, start=q_eta + q_nu):
                X[i, :, col], U[i, :, col] = gx, gu
            M = condense(t.A, t.B, X, U, end)
            fixed.append((M[:, :q_eta], M[:, q_eta: q_eta + q_nu]))
            projected = M.reshape(e, m, q).copy()
            for i in {i for i, _ in local}:
                basis = range_basis(np.array([gu for k, gu in local if k == i]).T)
                projected[i] -= basis @ (basis.T @ projected[i])
            projected = projected.reshape(e * m, q)
            free.append((projected[:, :q_eta], projected[:, q_eta:]))
        # equivalent costs: null space of (eta, nu) with the multipliers fixed
        directions, nu_moves = shared_null_directions(fixed, rtol=self.rank_tol)
        # identifiability: null space of (eta, nu, free multipliers)
        identified, _ = shared_null_directions(free, rtol=self.rank_tol)
        # ill-posed: the data leave directions open beyond the equivalent costs
        ill_posed = identified.shape[1] > directions.shape[1]
        if directions.shape[1] == 0:
            return np.zeros((problem.n_params, 0)), theta, per_segment, ill_posed
        D = E @ directions
        weights = _matrix_norm_weights(problem)           # ||theta||^2 with PSD blocks as matrices
        coef = -np.linalg.solve(D.T @ (weights[:, None] * D), D.T @ (weights * theta))
        step = D @ coef                                    # to the least-norm equivalent theta

        def moved(frac):
            th = theta + frac * step
            out = [(lam, w, nu + frac * (nu_move @ coef) if q_nu else nu)
                   for (lam, w, nu), nu_move in zip(per_segment, nu_moves)]
            return th, out

        def feasible(th) -> bool:
            b = segments[0].terms.D.T @ th
            ok = all(np.all(np.abs(w) <= b[None, :] + 1e-9) for _, w, _ in per_segment)
            ok &= bool(np.all(th >= problem.lower_bounds() - 1e-12))
            return ok and all(np.linalg.eigvalsh(Qm).min() >= -1e-10 * max(1.0, np.abs(Qm).max())
                              for Qm in problem.psd_matrices(th).values())

        frac = 1.0
        if not feasible(theta + step):
            lo, hi = 0.0, 1.0
            for _ in range(40):
                mid = 0.5 * (lo + hi)
                lo, hi = (mid, hi) if feasible(theta + mid * step) else (lo, mid)
            frac = lo
        theta, per_segment = moved(frac)
        D /= np.linalg.norm(D, axis=0)
        return D, theta, per_segment, ill_posed


def _data_scale(segments, theta) -> float:
    """Size of the terms of the stationarity residual: :math:`\\max|\\nabla\\phi^T\\theta|` over the data."""
    return max(float(np.abs(seg.fu.transpose(0, 2, 1) @ theta).max(initial=0.0)) for seg in segments) + 1.0


def _matrix_norm_weights(problem: ProblemSpec) -> np.ndarray:
    """Weights w with sum_i w_i theta_i^2 = sum of squared PSD-block entries + other theta_i^2."""
    weights = np.ones(problem.n_params)
    index = {name: i for i, name in enumerate(problem.param_names)}
    for _, matrix in problem.psd_blocks:
        counts = {}
        for row in matrix:
            for v in row:
                counts[v] = counts.get(v, 0) + 1
        for v, k in counts.items():
            weights[index[v]] = k
    return weights
