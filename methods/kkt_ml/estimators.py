"""The estimators of P2 Methods 2 and 3 (``kkt-ml``, ``kkt-ml-x0``): starts, search, result.

Math
----
Method 2 (P2-6b) maximises :math:`\\log p(V|U,\\Sigma)` over θ with :math:`z(0) = x(0)`;
Method 3 (P2-6c) also over :math:`z(0)`, adding :math:`\\log p(z(0)|x(0),\\Sigma_0)`
(:mod:`methods.kkt_ml.fit_data`).  The index sets of (P2-7) are searched by Algorithm P2-1
(:mod:`methods.kkt_ml.active_sets`); each subproblem (:mod:`methods.kkt_ml.subproblem`)
starts from Method 1's estimate (``kkt-relaxed``) and from θ_i ∝ 1/φ_i(U, x(0)) (Method 1
often collapses onto the boundary of the cone, P2 Theorem 2), the more feasible first; z(0)
starts at x(0).  The estimate is reported on the spec's normalisation (on the unit sphere,
with ``diagnostics["normalized"] = False`` and the reason in ``diagnostics["normalization"]``,
if :math:`c^T\\hat\\theta = 0` to the SQP's feasibility tolerance, :func:`reported_theta`; the
status is unchanged, since the maximum is attained by an admissible θ — the cost's scale is
arbitrary and every behaviour metric is scale-invariant); it lies in the spec's admissible set by
construction — the cone of :mod:`methods.kkt_ml.fit_data` holds its lower bounds and PSD
blocks — and a violation within the SQP's feasibility tolerance is projected away
(:meth:`ioc_envs.ProblemSpec.project_params`).

**Where the search is local.**  Algorithm P2-1 is exact over index sets — with the bounds
(P2-9, P2-10) it never skips an index set that could be more likely — but each subproblem
(P2-7) is a nonconvex program solved by a local SQP from finitely many starts: an
``"optimal"`` subproblem is a local maximum, and ``"infeasible"`` is a local certificate (no
feasible point reached).  Before an ``"infeasible"`` verdict stands, the index set is started
once more from the most likely solution found so far (cheap: only for index sets that would
otherwise be lost; issue 11 found a maximum on the face θ4 = 0 missed this way).  The
estimate is therefore the best of local maxima, not a certified global one.

If the stopping rule has not ended Algorithm P2-1 after ``max_candidates`` subproblems, the
index set is fixed instead, as the P2 addendum suggests: Method 1's rule (constraints active
where the data reach them, :math:`g_i(U, x(0)) \\ge 0`) is solved too, the best solution so far
is returned with status ``"optimal_inaccurate"`` and the reason is in
``diagnostics["fallback"]``.

Statuses: only ``"optimal"`` subproblems can be returned.  The fit is
``"optimal_inaccurate"`` if a failed subproblem might have held a better optimum or the
fallback was used, ``"ill_posed"`` if a degenerate point is more likely than every admissible
one or the residual Jacobian is rank deficient (θ then is diagnostic only), and
``"infeasible"``/``"failed"`` without θ if nothing was solved.
"""

from __future__ import annotations

import dataclasses
import time
from typing import Any, ClassVar

import numpy as np
from threadpoolctl import ThreadpoolController

from ioc_envs import ProblemSpec, UnsupportedProblemError
from ioc_envs.core.infinite_horizon import InfiniteHorizonSpec
from methods.base import FAILED, ILL_POSED, INACCURATE, INFEASIBLE, OPTIMAL, FittedResult
from methods.kkt_ml.active_sets import ActiveSetSearch, BudgetExhausted, TooManyIndexSets
from methods.kkt_ml.fit_data import FitData
from methods.kkt_ml.lower_level import lower_level_of, nonsmooth_operations
from methods.kkt_ml.projections import BoxProjection, NLPProjection
from methods.kkt_ml.subproblem import Point, Solved, Subproblem
from methods.kkt_relaxed import KKTRelaxed
from methods.normalised import ParametrisedEstimator
from methods.numerics import RANK_RTOL, null_space
from methods.validation import check, check_choice

__all__ = ["ENUMERATIONS", "KKTML", "KKTMLX0", "reported_theta"]

#: ways to search the active sets: Algorithm P2-1 (with the addendum's fallback), every
#: feasible combination (a reference for small problems), or the addendum's fixed index set
ENUMERATIONS = ("algorithm", "exhaustive", "fixed")
#: BLAS thread control: the matrices here are tiny, and threaded BLAS only adds contention
#: (10x slower fits on a loaded machine); fits run with one BLAS thread, restored afterwards
_BLAS = ThreadpoolController()


def reported_theta(problem: ProblemSpec, theta: np.ndarray, feas_tol: float) -> tuple[np.ndarray, str | None]:
    """The estimate on the spec's normalisation :math:`c^T\\theta = v`, or on the unit sphere
    with the reason if the maximum lies on the cone's face :math:`c^T\\theta = 0`.

    ``theta`` is the SQP's unit-norm iterate.  The face is decided on the same scale as the
    SQP's feasibility: :math:`c^T\\theta / \\|c\\| \\le 10\\,` ``feas_tol`` is zero to its
    tolerance (the cone row of the normalisation is tight), and rescaling it to
    :math:`c^T\\theta = v` would only blow round-off up (θ4 = 1e-17 -> θ ≈ 1e17 in P2).
    """
    c = problem.normalization.coefficients(problem.param_names)
    tightness = float(c @ theta) / float(np.linalg.norm(c))
    if tightness > 10 * feas_tol:
        return problem.normalization.apply(theta, problem.param_names), None
    return theta, (f"the estimate lies on the face c^T theta = 0 of the parameter cone (c^T theta / |c| = "
                   f"{tightness:.1e} on the unit sphere, zero to the SQP's feasibility tolerance): the maximum "
                   "of the likelihood is not attained on the spec's normalisation, so theta is reported with "
                   "unit norm")


@dataclasses.dataclass
class KKTML(ParametrisedEstimator):
    """P2 Method 2 — maximum-likelihood θ with the KKT conditions (P2-6b), Algorithm P2-1.

    Supports finite-horizon problems (P2-2) with a normalisation that can be eliminated
    (:class:`~methods.normalised.ParametrisedEstimator`) and smooth features and constraints,
    the setting of P2.  Refused before any work, with the reason:

    * infinite-horizon specs (:class:`ioc_envs.core.infinite_horizon.InfiniteHorizonSpec`,
      e.g. ``Pendulum-v0``): their demonstrations are windows of infinite-horizon plans
      (P1-2), which leave the window with a non-zero costate, so no θ makes them optimal for
      the finite-horizon problem over the window with a free end state — the likelihood
      would be maximised for a model the data do not follow (P1's shortest-path method is
      the one for such windows, ``shortest-path``);
    * features or constraints with kinks (``ca.fabs`` and other nonsmooth operations, e.g.
      the :math:`r|u|` cost of ``Pendulum-v0``): the lower level solves the smooth equations
      :math:`\\nabla_V\\mathcal L_\\theta = 0, g_{\\text{idx}} = 0` by Newton's method and
      differentiates them; where the optimum sits on a kink (u = 0 in the dead zone of an L1
      cost) there is no root to converge to and no derivative.

    Parameters
    ----------
    sigma_u : float
        Standard deviation of the input noise, :math:`\\Sigma = \\sigma_u^2 I` (P2 §6.1).  Only
        the ratio to ``sigma_x0`` matters (Method 3); Method 2 is invariant to it.
    input_cov : array_like, optional
        Input noise covariance instead: one (n_u, n_u) block :math:`\\Sigma^u_k` for every k,
        or the full (T n_u, T n_u) matrix :math:`\\Sigma`.
    enumeration : {"algorithm", "exhaustive", "fixed"}
        Algorithm P2-1 (default); every feasible index set (a reference for small problems);
        or the P2 addendum's fixed index set (Method 1's rule).
    max_candidates : int
        Largest candidate set :math:`\\mathcal D` Algorithm P2-1 enumerates before it falls back
        to the fixed index set.
    max_iter : int
        Gauss–Newton iterations per subproblem.
    xtol, feas_tol : float
        Step tolerance (relative) and feasibility tolerance of a subproblem.
    rank_tol : float
        Relative singular-value threshold of the identifiability check (the rank rule of
        :mod:`methods.numerics`).
    max_seconds : float, optional
        Wall-time budget of the search (None: unlimited).  Checked before every subproblem and
        bound and between SQP iterations (the per-spec compilation, Method 1's warm start and
        one iteration are not interrupted); when it runs out, the best subproblem solved so
        far is returned with status ``"optimal_inaccurate"`` — or ``"failed"`` if there is none
        — and the reason in ``diagnostics["budget"]``.
    """

    name: ClassVar[str] = "kkt-ml"
    estimate_x0: ClassVar[bool] = False
    sigma_u: float = 1.0
    input_cov: Any = None
    enumeration: str = "algorithm"
    max_candidates: int = 50
    max_iter: int = 100
    xtol: float = 1e-9
    feas_tol: float = 1e-8
    rank_tol: float = RANK_RTOL
    max_seconds: float | None = None

    @classmethod
    def check_problem(cls, problem: ProblemSpec) -> None:
        """The normalised parametrisation, a finite-horizon problem (P2-2) and smooth features
        and constraints (see the class docstring); raises UnsupportedProblemError otherwise."""
        super().check_problem(problem)
        reasons = []
        if isinstance(problem, InfiniteHorizonSpec):
            reasons.append(f"{problem.name} is an infinite-horizon problem (P1-2) whose demonstrations are windows "
                           "of infinite-horizon plans; they are not optimal for the finite-horizon problem (P2-2) "
                           "over the window, whose KKT conditions this method models (the window's end costate "
                           "is not zero)")
        kinks = nonsmooth_operations(problem)
        if kinks:
            whose = "its" if reasons else f"the {problem.name}"
            reasons.append(f"{whose} features or constraints are not differentiable ({', '.join(kinks)}): the "
                           "Newton lower level of (P2-7) needs smooth KKT conditions")
        if reasons:
            raise UnsupportedProblemError("; ".join(reasons))

    def __post_init__(self):
        check(self.name, "positive", sigma_u=self.sigma_u, **({"sigma_x0": self.sigma_x0} if self.estimate_x0 else {}))
        check(self.name, "non-negative", xtol=self.xtol, feas_tol=self.feas_tol, rank_tol=self.rank_tol)
        check(self.name, "non-negative integer", max_candidates=self.max_candidates, max_iter=self.max_iter)
        check_choice(self.name, "enumeration", self.enumeration, ENUMERATIONS)
        if self.max_seconds is not None:
            check(self.name, "positive", max_seconds=self.max_seconds)

    # -- data and noise model ----------------------------------------------------------
    def _data(self, problem: ProblemSpec, demos) -> FitData:
        cov = self.sigma_u ** 2 * np.eye(problem.n_u) if self.input_cov is None else self.input_cov
        cov0 = None
        if self.estimate_x0:
            cov0 = self.sigma_x0 ** 2 * np.eye(problem.n_x) if self.x0_cov is None else self.x0_cov
        return FitData.from_demos(problem, demos, cov, cov0, self.name)

    def _starts(self, problem, demos, data: FitData, rng) -> tuple[list[np.ndarray], dict]:
        """Starting points of the subproblems, z0 = x(0) in each.

        Method 1 (kkt-relaxed) first.  Its estimate often collapses onto the boundary of the
        parameter cone (P2 Theorem 2), so a second start weighs the features equally on the
        data, θ_i ∝ 1 / φ_i(U, x(0)), where that is admissible.
        """
        warm = KKTRelaxed()._fit(problem, demos, rng)
        thetas = [np.asarray(warm.params["theta"], dtype=float)] if "theta" in warm.params else []
        phi = np.asarray(problem.condensed.phi(data.U.T, data.x0.T)).reshape(data.n_params, -1).sum(axis=1)
        if (phi > 0).all():
            thetas.append(1.0 / phi)
        starts = [np.concatenate([t, data.x0.ravel()]) if data.estimate_x0 else t for t in thetas
                  if np.isfinite(t).all() and np.linalg.norm(t) > 0 and data.admissible(t, tol=1e-12)]
        return [data.retract(y) for y in starts], {"method": warm.method, "status": warm.status}

    # -- fit ---------------------------------------------------------------------------
    def _fit(self, problem, demos, rng) -> FittedResult:
        with _BLAS.limit(limits=1, user_api="blas"):
            return self._fit_single_threaded(problem, demos, rng)

    def _fit_single_threaded(self, problem, demos, rng) -> FittedResult:
        deadline = None if self.max_seconds is None else time.perf_counter() + self.max_seconds
        data = self._data(problem, demos)
        cp = problem.condensed
        starts, warm_info = self._starts(problem, demos, data, rng)
        lower = lower_level_of(problem)

        def solve(active, rows):
            """(P2-7) for one index set from the most feasible start; the next if it fails or degenerates.

            "infeasible" is a local verdict of the SQP: before it stands, the index set is also
            started from the most likely solution so far (another index set's θ, z0), which
            often lies next to its region, e.g. on the face θ4 = 0 where idx = 0 ends.
            """
            sub = Subproblem(lower, data, active, max_iter=self.max_iter, xtol=self.xtol, feas_tol=self.feas_tol,
                             deadline=deadline)
            points = [pt for pt in (sub.evaluate(y, None) for y in starts) if pt is not None]
            points.sort(key=lambda pt: (pt.violation, pt.phi))
            result = Solved(rows, FAILED, -np.inf, 0)
            for pt in points:
                attempt = sub.solve(pt, rows)
                result = dataclasses.replace(attempt, iterations=attempt.iterations + result.iterations)
                if result.status in (OPTIMAL, INFEASIBLE):  # a verdict; otherwise try the next start
                    break
            best = search.best()
            if result.status == INFEASIBLE and best is not None:
                pt = sub.evaluate(best.point.y, None)
                attempt = sub.solve(pt, rows) if pt is not None else None
                if attempt is not None and attempt.status == OPTIMAL:
                    result = dataclasses.replace(attempt, iterations=attempt.iterations + result.iterations)
            return result

        projection = (BoxProjection if "box-constraints" in problem.properties else NLPProjection)(problem, data)
        scale = 0.5 * float(np.sum((data.U @ data.L_u.T) ** 2))
        if data.estimate_x0:
            scale += 0.5 * float(np.sum((data.x0 @ data.L_0.T) ** 2))
        search = ActiveSetSearch(solve, projection, data.n_demos, cp.n_g, tol=1e-12 * (1.0 + scale),
                                  max_candidates=self.max_candidates, deadline=deadline)
        fallback = budget = None
        try:
            if self.enumeration == "exhaustive":
                search.exhaustive()
            elif self.enumeration == "algorithm":
                try:
                    search.algorithm_p2_1(incumbent=self._method1_rows(cp, data))
                except TooManyIndexSets:
                    fallback = (f"the stopping rule did not end Algorithm P2-1 within {self.max_candidates} index "
                                "sets; the fixed index set of the P2 addendum (Method 1's rule) was added")
                    search.fixed(self._method1_rows(cp, data))
            else:
                fallback = "enumeration='fixed': fixed index set of the P2 addendum (Method 1's rule)"
                search.fixed(self._method1_rows(cp, data))
        except BudgetExhausted:
            budget = (f"the time budget max_seconds={self.max_seconds:g} ran out after {len(search.log)} subproblems "
                      f"and {search.bounds_computed} bounds; the search over index sets is incomplete")
        return self._result(problem, data, search, fallback, warm_info, budget)

    @staticmethod
    def _log_entry(data: FitData, r: Solved, names) -> dict[str, Any]:
        """One subproblem in the diagnostics; its solution (unit-norm θ, z0) where it has one."""
        entry = {"active": names(r.rows), "bound": r.bound, "status": r.status, "iterations": r.iterations,
                 "log_likelihood": float(r.log_likelihood) if np.isfinite(r.log_likelihood) else None}
        if np.isfinite(r.log_likelihood):
            entry["theta"] = r.point.y[: data.n_params].tolist()
            if data.estimate_x0:
                entry["z0"] = data.z0(r.point.y).tolist()
        return entry

    def _identifiable(self, data: FitData, pt: Point) -> bool:
        """No admissible direction leaves the residual unchanged to first order.

        Directions are tangent to the sphere (the scale of θ is not identifiable by design)
        and keep the constraints that hold with equality at the solution: the residual
        Jacobian has full rank on the null space of the tight constraints (rank rule of
        :mod:`methods.numerics`, relative to the whole Jacobian).
        """
        B = data.tangent_basis(pt.y)
        J, C = data.to_tangent(pt.J, B), data.to_tangent(pt.C, B)
        free = null_space(C[np.abs(pt.c) <= 10 * self.feas_tol], rtol=self.rank_tol)
        reference = np.linalg.norm(J, 2)
        return null_space(J @ free, rtol=self.rank_tol, reference=reference).shape[1] == 0

    @staticmethod
    def _method1_rows(cp, data: FitData) -> tuple[tuple[int, int], ...]:
        """Constraints reached by the data, g_i(U, x(0)) >= 0 (the active-set rule of P2-6a)."""
        g = np.asarray(cp.g(data.U.T, data.x0.T)).reshape(cp.n_g, -1).T if cp.n_g else np.zeros((data.n_demos, 0))
        return tuple((d, int(i)) for d in range(data.n_demos) for i in np.flatnonzero(g[d] >= -1e-9))

    def _result(self, problem, data: FitData, search: ActiveSetSearch, fallback, warm_info,
                budget=None) -> FittedResult:
        statuses = [r.status for r in search.log]
        counts = {s: statuses.count(s) for s in (OPTIMAL, ILL_POSED, INFEASIBLE, FAILED)}
        labels = problem.condensed.constraint_labels
        prefix = data.n_demos > 1

        def names(rows):
            return [(f"demo{d}: " if prefix else "") + labels[i] for d, i in rows]

        best, degenerate = search.best(), search.best(ILL_POSED)
        diagnostics = {
            "enumeration": self.enumeration,
            "fallback": fallback,
            "budget": budget,
            "constraints_total": len(search.rows),
            "subproblems_solved": len(search.log),
            "subproblem_status": counts,
            "bounds_computed": search.bounds_computed,
            "gauss_newton_iterations": int(sum(r.iterations for r in search.log)),
            "warm_start": warm_info,
            **search.info,
            "subproblems": [self._log_entry(data, r, names) for r in search.log],
        }
        ill_posed = degenerate is not None and (best is None or degenerate.log_likelihood > best.log_likelihood)
        if ill_posed:
            best = degenerate
            diagnostics["error"] = ("the likelihood is highest where the lower level degenerates (V is no strict "
                                    "minimiser of (P2-2)): the maximum is not attained by an admissible theta")
        if best is None:
            status = FAILED if counts[FAILED] or budget else INFEASIBLE
            diagnostics["error"] = f"no subproblem of {len(search.log)} solved: {counts}" + (f"; {budget}" if budget else "")
            return FittedResult(self.name, problem, {}, status, diagnostics=diagnostics)
        pt = best.point
        theta = pt.y[: data.n_params]
        theta, note = reported_theta(problem, theta, self.feas_tol)
        diagnostics["normalized"] = note is None
        if note is not None:
            diagnostics["normalization"] = note
        if problem.inadmissibility(theta) is not None and data.admissible(pt.y[: data.n_params], tol=self.feas_tol):
            theta = problem.project_params(theta)      # outside only by the SQP's feasibility tolerance
        params = {"theta": theta}
        if data.estimate_x0:
            params["z0"] = data.z0(pt.y).copy()
        # a failed subproblem leaves the optimum uncertain unless it got stuck at a feasible
        # point below it (e.g. approaching a θ at which the lower level degenerates)
        doubtful = [r for r in search.log if r.status == FAILED and not (
            r.point is not None and r.point.violation <= self.feas_tol and -r.point.phi < best.log_likelihood)]
        diagnostics["subproblems_doubtful"] = len(doubtful)
        status = INACCURATE if doubtful or fallback or budget else OPTIMAL
        if ill_posed or not self._identifiable(data, pt):
            status = ILL_POSED
        diagnostics["log_likelihood"] = float(best.log_likelihood)
        diagnostics["active_constraints"] = len(best.rows)
        constraints = tuple(names(best.rows))
        return FittedResult(self.name, problem, params, status, active_constraints=constraints,
                            diagnostics=diagnostics)


@dataclasses.dataclass
class KKTMLX0(KKTML):
    """P2 Method 3 — maximum likelihood over θ and the initial condition z(0) (P2-6c).

    Parameters
    ----------
    sigma_x0 : float
        Standard deviation of the initial-state noise, :math:`\\Sigma_0 = \\sigma_0^2 I` (P2 §6.1).
    x0_cov : array_like, optional
        (n_x, n_x) covariance :math:`\\Sigma_0` instead.

    The other parameters are those of :class:`KKTML`.  ``params["z0"]`` holds the estimated
    initial conditions, one row per demonstration.
    """

    name: ClassVar[str] = "kkt-ml-x0"
    estimate_x0: ClassVar[bool] = True
    sigma_x0: float = 1.0
    x0_cov: Any = None

