"""One subproblem (P2-7, P2-8): the maximum likelihood for a fixed index set, by SQP.

Math
----
With the lower level of :mod:`methods.kkt_ml.lower_level`, (P2-7) for a fixed idx is a small
nonlinear least-squares problem in :math:`y = (\\theta[, z(0)])` with residual
:math:`r(y) = (\\Sigma^{-1/2}(V - U)[, \\Sigma_0^{-1/2}(z(0) - x(0))])` and the inequalities
:math:`c(y) \\ge 0`: :math:`-g_{-\\text{idx}} \\ge 0`, :math:`\\lambda_{\\text{idx}} \\ge 0` and the
cone of :mod:`methods.kkt_ml.fit_data`.  It is solved by SQP with steps tangent to the sphere:
each step minimises the quadratic model with the exact Hessian of the Lagrangian
:math:`\\tfrac12\\|r\\|^2 - \\nu^Tc` — :math:`J^TJ` plus the curvature of :math:`V(y)` and
:math:`\\lambda(y)`, from a second-order adjoint of the KKT system — subject to the linearised
inequalities, exactly (:func:`methods.constrained_lsq.solve_lsi` on its Cholesky factor; the
Gauss–Newton matrix where the Hessian is indefinite; a violation-minimising step where the
linearisation is inconsistent).  Levenberg–Marquardt damping and the exact penalty
:math:`\\tfrac12\\|r\\|^2 + \\rho\\sum_i\\max(0, -c_i)` globalise it (P2 Remark 1 uses a
projected gradient method with backtracking instead).  The curvature terms matter where the
maximum lies on a curved boundary of the region, e.g. an input touching its bound; on
consistent data convergence is quadratic and noise-free recovery exact to machine precision.

Failure modes: ``"infeasible"`` if the iteration ends without a feasible point (the region
of θ in which idx is the optimal active set is empty or not reached — a local certificate,
as IPOPT's); ``"ill_posed"`` if it converges to a θ at which V is a KKT point but no strict
minimiser of (P2-4) (second-order sufficient condition violated, e.g. on a face of the
parameter cone where an input has no curvature); ``"failed"`` if the lower level cannot be
solved or the iteration does not converge (within ``max_iter`` iterations, or before the
fit's time budget, ``deadline``, runs out).
"""

from __future__ import annotations

import dataclasses
import functools
import time
from collections.abc import Callable

import numpy as np
from scipy.linalg import solve_triangular

from ioc_envs import SolveError
from methods.base import FAILED, ILL_POSED, INFEASIBLE, OPTIMAL
from methods.constrained_lsq import least_violation, solve_lsi_working_set
from methods.kkt_ml.fit_data import FitData
from methods.kkt_ml.lower_level import LowerLevel, LowerSolution

__all__ = ["Point", "Solved", "Subproblem"]


@dataclasses.dataclass
class Point:
    """The subproblem evaluated at y: residual, constraints (c >= 0) and their Jacobians.

    The Jacobians J and C are assembled on first use (``jacobians`` builds them): a trial point
    the SQP rejects needs only r and c.
    """

    y: np.ndarray
    sols: list[LowerSolution]
    r: np.ndarray
    c: np.ndarray
    jacobians: Callable[[], tuple[np.ndarray, np.ndarray]] = dataclasses.field(repr=False)

    @functools.cached_property
    def _J_C(self) -> tuple[np.ndarray, np.ndarray]:
        return self.jacobians()

    @property
    def J(self) -> np.ndarray:
        return self._J_C[0]

    @property
    def C(self) -> np.ndarray:
        return self._J_C[1]

    @property
    def phi(self) -> float:
        return 0.5 * float(self.r @ self.r)

    @property
    def violation(self) -> float:
        return float(np.maximum(-self.c, 0.0).sum())


@dataclasses.dataclass
class Solved:
    """Outcome of one subproblem (P2-7 with idx fixed)."""

    rows: tuple[tuple[int, int], ...]  # active (demo, constraint) pairs
    status: str
    log_likelihood: float
    iterations: int
    point: Point | None = None
    bound: float | None = None  # its bound (P2-10) when Algorithm P2-1 chose it

    @property
    def valid(self) -> bool:
        return self.status == OPTIMAL


class Subproblem:
    """max log-likelihood over y = (θ[, z0]) s.t. KKT_{θ,idx}, by SQP (see the module docstring).

    θ lives on the unit sphere: V is invariant to the scale of θ, so the residual Jacobian
    has θ in its null space; steps are taken in the tangent space and every trial point is
    rescaled (:meth:`FitData.retract`).  Unlike a fixed parameter, this keeps maxima on the
    boundary of the cone (e.g. θ4 → 0) at a finite point.
    """

    def __init__(self, lower: LowerLevel, data: FitData, active: np.ndarray, *, max_iter: int,
                 xtol: float, feas_tol: float, deadline: float | None = None):
        self.lower, self.data, self.active, self.deadline = lower, data, active, deadline
        self.max_iter, self.xtol, self.feas_tol = max_iter, xtol, feas_tol
        self.p = data.n_params
        self.n_y = self.p + (data.x0.size if data.estimate_x0 else 0)
        self._C_cone = np.hstack([data.cone, np.zeros((len(data.cone), self.n_y - self.p))])

    def evaluate(self, y: np.ndarray, warm: Point | None) -> Point | None:
        """Solve the lower level of every demonstration at y; None where that fails.

        Newton starts from the first-order prediction of (V, λ) at y from the solutions of
        ``warm`` (a nearby iterate) and their sensitivities (the implicit function theorem of
        :mod:`~methods.kkt_ml.lower_level`), then from ``warm``'s solutions themselves, or,
        without ``warm``, from the recorded inputs; where that fails, from the forward solver's
        optimum (:meth:`~methods.kkt_ml.lower_level.LowerLevel.solve_from_optimum`), so that trial
        points far from the current branch of V(θ) are evaluated rather than rejected.  The
        starts change the work, not the root (V, λ) of KKT_{θ,idx} Newton converges to.
        """
        d_, lower, p = self.data, self.lower, self.p
        theta, z0 = y[:p], d_.z0(y)
        rs, cs, sols = [], [], []
        for d in range(d_.n_demos):
            if warm is None:
                sol = lower.solve(theta, z0[d], self.active[d], d_.U[d], np.zeros(lower.n_g))
            else:
                w = warm.sols[d]
                step_theta, step_z0 = theta - w.theta, z0[d] - w.z0
                lam0 = w.lam.copy()
                lam0[w.active] += w.dlam_dtheta @ step_theta + w.dlam_dz0 @ step_z0
                sol = lower.solve(theta, z0[d], self.active[d], w.V + w.dV_dtheta @ step_theta + w.dV_dz0 @ step_z0,
                                  lam0)
                if sol is None:
                    sol = lower.solve(theta, z0[d], self.active[d], w.V, w.lam)
            if sol is None:
                sol = lower.solve_from_optimum(theta, z0[d], self.active[d])
            if sol is None:
                return None
            sols.append(sol)
            rs.append(d_.L_u @ (sol.V - d_.U[d]))
            if d_.estimate_x0:
                rs.append(d_.L_0 @ (z0[d] - d_.x0[d]))
            cs += [-sol.g[~self.active[d]], sol.lam[self.active[d]]]
        cs.append(d_.cone @ theta)  # admissible parameters (homogeneous, scale-invariant)
        psd_grad = None
        if d_.psd:                  # lambda_min(Q_b(theta)) >= 0
            psd, psd_grad, _ = d_.psd_terms(theta)
            cs.append(psd)
        return Point(y, sols, np.concatenate(rs), np.concatenate(cs),
                     functools.partial(self._jacobians, sols, psd_grad))

    def _jacobians(self, sols: list[LowerSolution], psd_grad: np.ndarray | None) -> tuple[np.ndarray, np.ndarray]:
        """J = dr/dy and C = dc/dy at a point from its lower-level sensitivities (rows as in :meth:`evaluate`)."""
        d_, lower, p, n_x = self.data, self.lower, self.p, self.lower.n_x
        Js, Cs = [], []
        for d, sol in enumerate(sols):
            dV = np.zeros((lower.n_v, self.n_y))
            dlam = np.zeros((len(sol.dlam_dtheta), self.n_y))
            dV[:, :p], dlam[:, :p] = sol.dV_dtheta, sol.dlam_dtheta
            if d_.estimate_x0:
                cols = slice(p + d * n_x, p + (d + 1) * n_x)
                dV[:, cols], dlam[:, cols] = sol.dV_dz0, sol.dlam_dz0
            dg = sol.j_g @ dV
            Js.append(d_.L_u @ dV)
            if d_.estimate_x0:
                dg[:, cols] += sol.dg_dz0
                rz = np.zeros((n_x, self.n_y))
                rz[:, cols] = d_.L_0
                Js.append(rz)
            Cs += [-dg[~self.active[d]], dlam]
        Cs.append(self._C_cone)
        if psd_grad is not None:
            Cs.append(np.hstack([psd_grad, np.zeros((len(psd_grad), self.n_y - self.p))]))
        return np.vstack(Js), np.vstack(Cs)

    def hessian(self, pt: Point, nu: np.ndarray) -> np.ndarray:
        """Exact Hessian of the Lagrangian ½||r||² - ν^T c: J^T J plus second-order adjoints."""
        d_, lower, p, n_x = self.data, self.lower, self.p, self.lower.n_x
        H = pt.J.T @ pt.J
        at_c, at_r = 0, 0
        for d, sol in enumerate(pt.sols):
            inactive = ~self.active[d]
            n_in, n_a = int(inactive.sum()), len(sol.active)
            kappa = np.zeros(lower.n_g)
            kappa[inactive] = nu[at_c:at_c + n_in]          # -ν(-g): curvature of g <= 0
            s_lam = -nu[at_c + n_in:at_c + n_in + n_a]      # -ν λ: curvature of λ >= 0
            s_V = d_.L_u.T @ pt.r[at_r:at_r + lower.n_v]    # curvature of the residual
            at_c += n_in + n_a
            at_r += lower.n_v + (n_x if d_.estimate_x0 else 0)
            S = lower.second_order(sol, s_V, s_lam, kappa)
            if d_.estimate_x0:
                idx = np.r_[0:p, p + d * n_x:p + (d + 1) * n_x]
                H[np.ix_(idx, idx)] += S
            else:
                H[:p, :p] += S[:p, :p]
        if d_.psd:                  # -ν ∇²λ_min: the PSD rows are the last ones
            _, _, curvature = d_.psd_terms(pt.y[:p])
            for nu_b, hess_b in zip(nu[len(nu) - len(curvature):], curvature):
                H[:p, :p] -= nu_b * hess_b
        return H

    def _step(self, pt: Point, H: np.ndarray, mu: float, active: np.ndarray, c: np.ndarray | None = None):
        """SQP step: min g^Tδ + ½δ^T(H + mu s I)δ s.t. c + Cδ >= 0, exactly, with g = J^T r.

        The θ part of the step is tangent to the sphere, δθ = Bξ with B an orthonormal basis
        of θ^⊥ (the radial direction does not change V).  If the Hessian is indefinite, s
        C_A^T C_A is added for the constraints A active at the last step (s = 1 + max diag H;
        it does not change the step while they stay active); if the matrix is still
        indefinite, the Gauss–Newton matrix J^T J is used instead.  ``c`` replaces the
        constraint values for a second-order correction.  Returns (δ, ν).
        """
        T = self._tangent(pt)
        H_t, g_t, C = T.T @ H @ T, T.T @ (pt.J.T @ pt.r), pt.C @ T
        n = len(g_t)
        scale = 1.0 + float(np.abs(np.diag(H_t)).max(initial=0.0))
        H_t = H_t + mu * scale * np.eye(n)
        try:
            L = np.linalg.cholesky(H_t)
        except np.linalg.LinAlgError:
            L = None
        C_A = C[active]
        if L is None and C_A.size:  # augmenting with the active constraints does not change the step
            try:
                L = np.linalg.cholesky(H_t + scale * (C_A.T @ C_A) / (1.0 + np.abs(C_A).max() ** 2))
            except np.linalg.LinAlgError:
                L = None
        if L is None:  # negative curvature: Gauss–Newton step instead
            J_t = pt.J @ T
            gn = J_t.T @ J_t
            L = np.linalg.cholesky(gn + max(mu, 1e-12) * (1.0 + np.abs(np.diag(gn)).max()) * np.eye(n))
        c = pt.c if c is None else c
        # ½||Rδ - f||² = g^Tδ + ½δ^T(H + mu s I)δ + const
        R, f = L.T, -solve_triangular(L, g_t, lower=True, check_finite=False)
        try:
            # the working set starts at the constraints active at the last step or violated now
            x, nu = solve_lsi_working_set(R, f, C, -c, triangular=True, initial=active | (c <= 0))
        except SolveError as exc:
            if exc.status != "infeasible":
                raise
            return T @ self._restoration(C, c, mu), None
        return T @ x, nu

    def _tangent(self, pt: Point) -> np.ndarray:
        """T (n_y, n_y - 1) with δy = T x: δθ = Bx_θ tangent to the sphere, δz0 = x_z0."""
        T = np.zeros((self.n_y, self.n_y - 1))
        T[:self.p, :self.p - 1], T[self.p:, self.p - 1:] = self.data.tangent_basis(pt.y), np.eye(self.n_y - self.p)
        return T

    @staticmethod
    def _restoration(C: np.ndarray, c: np.ndarray, mu: float) -> np.ndarray:
        """Restoration step where the linearisation is inconsistent: minimise its violation,
        ½||s||² + ½ max(mu, 1e-8) ||δ||² s.t. c + Cδ + s >= 0, s >= 0 (rows of unit norm).

        The slacks are eliminated, s = max(0, -(c + Cδ)): a strongly convex piecewise quadratic
        in δ alone, minimised exactly by :func:`methods.constrained_lsq.least_violation`.
        """
        w = 1.0 / np.maximum(np.linalg.norm(C, axis=1), 1e-12)
        return least_violation(C * w[:, None], -c * w, max(mu, 1e-8))

    def solve(self, pt: Point, rows) -> Solved:
        """SQP with the exact Hessian, Levenberg–Marquardt damping and the exact penalty
        ½||r||² + ρ Σ max(0, -c_i).

        A step is accepted if the penalty falls by a fraction of the predicted decrease;
        a rejected step gets one second-order correction (constraint values re-linearised at
        the trial point, against the Maratos effect) before the damping mu grows.  Converged
        when a nearly undamped step predicts a negligible decrease, when accepted steps no
        longer change the penalty, or when no damping gives a decrease; an iterate that stays
        infeasible is reported ``"infeasible"``.
        """
        rho, mu, converged, it = 0.0, 1e-6, False, 0
        nu = np.zeros(len(pt.c))
        history = [pt.violation]
        inconsistent = None  # the point whose linearisation was found inconsistent, while it stays the iterate
        H_at = None          # the point of the Hessian H: a rejected step changes neither pt nor ν, nor H
        tangent_at = None    # the point of the tangent basis T and C_t = C T of the repeated restoration steps
        while it < self.max_iter:
            if self.deadline is not None and time.perf_counter() > self.deadline:
                break  # out of time: not converged
            it += 1
            if inconsistent is pt:
                # a rejected restoration step leaves (pt, ν) unchanged: the linearisation is still
                # inconsistent (whatever mu, which changes only the objective of the step problem), so the
                # step is the restoration step again, with the larger mu, without the Hessian and the QP
                if tangent_at is not pt:
                    T = self._tangent(pt)
                    C_t, tangent_at = pt.C @ T, pt
                delta, nu_new = T @ self._restoration(C_t, pt.c, mu), None
            else:
                if H_at is not pt:
                    H, H_at = self.hessian(pt, nu), pt
                try:
                    delta, nu_new = self._step(pt, H, mu, nu > 0)
                except SolveError:
                    break
            if nu_new is None:  # restoration: accept what reduces the violation
                trial = self.evaluate(self.data.retract(pt.y + delta), pt)
                if trial is not None and trial.violation < (1.0 - 1e-4) * pt.violation:
                    if trial.phi > pt.phi:  # keep the penalty function decreasing
                        rho = max(rho, 2.0 * (trial.phi - pt.phi) / (pt.violation - trial.violation))
                    pt, nu = trial, np.zeros(len(trial.c))
                    history.append(pt.violation)
                    if self._stalled(history):
                        break
                else:
                    inconsistent = pt
                    mu *= 10.0
                    if mu >= 1e10:
                        break
                continue
            rho = max(rho, 2.0 * float(nu_new.max(initial=0.0)))
            pred = self._predicted(pt, H, delta, rho)
            small = np.abs(delta).max(initial=0.0) <= self.xtol * (1.0 + np.abs(pt.y).max(initial=0.0))
            feasible = float(np.maximum(-pt.c, 0.0).max(initial=0.0)) <= self.feas_tol
            if feasible and mu <= 1e-2 and (small or abs(pred) <= 1e-10 * pt.phi + 1e-30):
                converged = True
                break
            merit = pt.phi + rho * pt.violation
            trial = self.evaluate(self.data.retract(pt.y + delta), pt)
            if trial is not None and pred > 0 and merit - (trial.phi + rho * trial.violation) < 1e-4 * pred:
                try:  # second-order correction
                    soc, nu_soc = self._step(pt, H, mu, nu_new > 0, trial.c - pt.C @ delta)
                    trial = self.evaluate(self.data.retract(pt.y + soc), pt) if nu_soc is not None else None
                except SolveError:
                    trial = None
            decrease = merit - (trial.phi + rho * trial.violation) if trial is not None else -np.inf
            if pred > 0 and decrease >= 1e-4 * pred:
                pt, nu = trial, nu_new
                mu = max(mu / 10.0, 1e-12) if decrease > 0.25 * pred else mu
                history.append(pt.violation)
                if feasible and decrease <= 1e-13 * (1.0 + merit) and np.abs(delta).max() <= 1e-6:
                    converged = True  # damped steps that no longer change the penalty
                    break
                if self._stalled(history):
                    break
            else:
                mu *= 10.0
                if mu >= 1e10:  # no descent left at any damping: stationary to precision
                    converged = True
                    break
        feasible = float(np.maximum(-pt.c, 0.0).max(initial=0.0)) <= self.feas_tol
        if converged and feasible:
            # KKT_{θ,idx} is necessary only: V must also be a strict minimiser of (P2-4) (V = argmin
            # in (P2-6b)); at a degenerate lower level, e.g. on a face of the parameter cone where
            # an input has no curvature, the maximum is not attained by an admissible θ
            status = OPTIMAL if all(self.lower.strict_minimum(sol) for sol in pt.sols) else ILL_POSED
        else:  # no feasible point reached (a local certificate, as IPOPT's), or not converged
            status = INFEASIBLE if not feasible and it > 0 else FAILED
        return Solved(rows, status, -pt.phi if status in (OPTIMAL, ILL_POSED) else -np.inf, it, pt)

    def _stalled(self, history: list[float]) -> bool:
        """Infeasible for the last five accepted steps without halving the violation."""
        recent = history[-6:]
        return len(recent) == 6 and min(recent) > self.feas_tol and recent[-1] > 0.5 * recent[0]

    @staticmethod
    def _predicted(pt: Point, H: np.ndarray, delta: np.ndarray, rho: float) -> float:
        """Decrease of the penalty predicted by the quadratic model."""
        lin_violation = np.maximum(-(pt.c + pt.C @ delta), 0.0).sum()
        model = float((pt.J.T @ pt.r) @ delta + 0.5 * delta @ H @ delta)
        return -model + rho * (pt.violation - lin_violation)

