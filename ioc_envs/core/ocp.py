"""Forward solver of the parametric optimal control problem (P2-2).

The same solver produces the experts' demonstrations (true parameters), the open-loop
predictions of fitted estimators (``result.plan(x0)``) and the reference of every metric, so
all of them agree by construction.  Two backends, chosen from the spec's problem class:

* **QP** — linear dynamics, quadratic features, input bounds only: the condensed QP
  :math:`\\min_V \\tfrac12 V^T H_\\theta V + f_\\theta(z_0)^T V`, :math:`l \\le V \\le u`,
  assembled from precomputed per-feature matrices (P2 §5) and solved exactly by
  :func:`ioc_envs.core.qp.solve_box_qp`.
* **shooting** — stage costs with absolute values (e.g. r|u|, P1 §3): the sparse epigraph
  form of :class:`ioc_envs.core.shooting.ShootingSolver`, exact at the kinks.
* **NLP** — everything else: CasADi/IPOPT on the condensed problem, compiled once with
  :math:`(\\theta, z_0)` as parameters, followed by Newton polishing of the KKT system (P2-5)
  on the detected active set, so that active constraints hold exactly and the KKT residual
  is at machine precision.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import casadi as ca
import numpy as np
from scipy.optimize import nnls

from ioc_envs.core.plan import Plan, check_theta_x0, ipopt_status
from ioc_envs.core.qp import solve_box_qp
from ioc_envs.core.shooting import ShootingSolver, kkt_residual
from ioc_envs.errors import SolveError

if TYPE_CHECKING:
    from ioc_envs.core.problem import ProblemSpec

__all__ = ["OptimalControlProblem", "CERTIFICATE_TOL"]

#: largest relative KKT residual (:meth:`OptimalControlProblem.relative_kkt_residual`) at which a
#: point that IPOPT did not call optimal is accepted as a plan (status ``"optimal_inaccurate"``)
CERTIFICATE_TOL = 1e-8


class OptimalControlProblem:
    """Solver of (P2-2) for one spec; build once (``spec.ocp``), call :meth:`solve` often.

    Parameters
    ----------
    spec : ProblemSpec
    """

    def __init__(self, spec: ProblemSpec):
        self.spec = spec
        self.cp = spec.condensed
        self._lb, self._ub = self.cp.variable_bounds()
        if {"quadratic-cost", "box-constraints"} <= spec.properties:
            self.backend = "qp"
            self._H, self._G, self._c = self.cp.lq_matrices()
        elif spec.abs_split is not None and spec.abs_split.n_kinks:
            # |c(x, u)| terms: the condensed NLP is nonsmooth; the sparse epigraph form is not
            self.backend = "shooting"
            self._shooting = ShootingSolver(spec, spec.horizon)
        else:
            self.backend = "nlp"
            self._nlp = self._build_nlp()

    # ------------------------------------------------------------------ public
    def solve(self, theta, x0, *, initial_guess=None) -> Plan:
        """Optimal plan for parameters ``theta`` from initial state ``x0``.

        Parameters
        ----------
        theta : array_like, shape (p,)
        x0 : array_like, shape (n_x,)
        initial_guess : array_like, shape (T, n_u), optional
            Starting inputs for the NLP backend (ignored by the exact QP backend).

        Raises
        ------
        DataError
            Wrong shapes or non-finite values.
        SolveError
            The problem is nonconvex/unbounded for ``theta``, infeasible, or the solver failed.
        """
        theta, x0 = check_theta_x0(self.spec, theta, x0)
        if self.backend == "qp":
            return self._solve_qp(theta, x0)
        if self.backend == "shooting":
            return self._shooting.solve(theta, x0, initial_guess=initial_guess)
        return self._solve_nlp(theta, x0, initial_guess)

    def kkt_residual(self, theta, x0, inputs, *, active_tol: float = 1e-9) -> float:
        """Largest violation of the KKT conditions (P2-5) of ``inputs`` for ``theta``.

        Multipliers are not taken from a solver: they are the best non-negative ones on the
        constraints with :math:`g_i \\ge -\\text{active\\_tol}` (an NNLS fit), so the residual is
        an independent certificate of optimality.

        Returns
        -------
        float
            ``max(|stationarity|_inf, max(g, 0), |lambda_i g_i|)``.
        """
        theta, x0 = check_theta_x0(self.spec, theta, x0)
        if self.backend == "shooting":  # subgradients at the kinks enter stationarity
            return kkt_residual(self.spec, theta, x0, inputs, active_tol=active_tol)
        v = np.asarray(inputs, dtype=float).reshape(self.cp.n_v)
        j_phi, g, j_g = (np.asarray(a) for a in self.cp.kkt_terms(v, x0))
        g = g.ravel()
        grad = j_phi.T @ theta
        active = g >= -active_tol
        lam = np.zeros_like(g)
        if active.any():
            lam[active] = nnls(j_g[active].T, -grad)[0]
        stationarity = np.abs(grad + j_g.T @ lam).max()
        return float(max(stationarity, np.maximum(g, 0).max(initial=0.0), np.abs(lam * g).max(initial=0.0)))

    def relative_kkt_residual(self, theta, x0, inputs) -> float:
        """:meth:`kkt_residual` relative to the size of the cost gradient's terms.

        The stationarity residual is divided by :math:`1 + \\max_i |\\theta_i|\\,
        \\|\\nabla_V\\phi_i\\|_\\infty`, so that the certificate does not depend on the
        scale of :math:`\\theta` (a cost and its multiple have the same minimiser).
        """
        theta, x0 = check_theta_x0(self.spec, theta, x0)
        v = np.asarray(inputs, dtype=float).reshape(self.cp.n_v)
        j_phi = np.asarray(self.cp.kkt_terms(v, x0)[0])
        scale = 1.0 + float(np.max(np.abs(theta) * np.abs(j_phi).max(axis=1, initial=0.0), initial=0.0))
        return self.kkt_residual(theta, x0, v) / scale

    def _no_descent_direction(self, theta, x0, v, lam) -> bool:
        """Second-order necessary condition: the Hessian of the Lagrangian is positive
        semidefinite (to round-off) on the null space of the constraints with a positive multiplier."""
        hess = np.asarray(self.cp.lagrangian_derivatives(v, x0, theta, lam)[1])
        j_g = np.asarray(self.cp.kkt_terms(v, x0)[2])[lam > 0]
        if len(j_g):
            _, s, vt = np.linalg.svd(j_g)
            basis = vt[np.sum(s > 1e-10 * max(s.max(), 1.0)):].T
        else:
            basis = np.eye(self.cp.n_v)
        if basis.shape[1] == 0:
            return True
        reduced = basis.T @ (0.5 * (hess + hess.T)) @ basis
        return bool(np.linalg.eigvalsh(reduced).min() >= -1e-8 * max(np.abs(reduced).max(), 1.0))

    # ------------------------------------------------------------------ backends
    def _plan(self, theta, x0, v, lam, status) -> Plan:
        inputs = v.reshape(self.spec.horizon, self.spec.n_u)
        cost = float(theta @ np.asarray(self.cp.phi(v, x0)).ravel())
        return Plan(inputs, self.cp.rollout(x0, inputs), lam, cost, status, self.backend)

    def _solve_qp(self, theta, x0) -> Plan:
        H = np.tensordot(theta, self._H, 1)
        f = np.tensordot(theta, self._G @ x0 + self._c, 1)
        v, mu, _ = solve_box_qp(H, f, self._lb, self._ub)
        return self._plan(theta, x0, v, self.cp.bound_multipliers(mu), "optimal")

    def _build_nlp(self):
        sym = self.cp.symbols
        V, x0, theta = sym["V"], sym["x0"], sym["theta"]
        rows = self.cp.general_rows
        g = sym["g"][rows.tolist()] if len(rows) else ca.SX(0, 1)
        nlp = {"x": V, "p": ca.vertcat(theta, x0), "f": ca.dot(theta, sym["phi"]), "g": g}
        opts = {"print_time": False, "ipopt.print_level": 0, "ipopt.sb": "yes", "ipopt.tol": 1e-10,
                "ipopt.bound_relax_factor": 0.0, "ipopt.max_iter": 500}
        return ca.nlpsol("ocp", "ipopt", nlp, opts)

    def _solve_nlp(self, theta, x0, initial_guess) -> Plan:
        if initial_guess is None:
            guess = np.clip(np.zeros(self.cp.n_v), self._lb, self._ub)
        else:
            guess = np.asarray(initial_guess, dtype=float).reshape(self.cp.n_v)
        n_gen = len(self.cp.general_rows)
        sol = self._nlp(x0=guess, p=np.concatenate([theta, x0]), lbx=self._lb, ubx=self._ub,
                        lbg=-np.inf * np.ones(n_gen), ubg=np.zeros(n_gen))
        ret = self._nlp.stats()["return_status"]
        status = ipopt_status(ret)
        if status in ("infeasible", "unbounded"):
            raise SolveError(f"{self.spec.name}: IPOPT returned {ret}", status)
        v = np.asarray(sol["x"]).ravel()
        lam = self.cp.bound_multipliers(np.asarray(sol["lam_x"]).ravel())
        lam[self.cp.general_rows] = np.maximum(np.asarray(sol["lam_g"]).ravel(), 0.0)
        v, lam = self._polish(theta, x0, v, lam)
        if not self._no_descent_direction(theta, x0, v, lam):
            # IPOPT stops at any stationary point, e.g. u = 0 of an unbounded -u^2 started there
            raise SolveError(f"{self.spec.name}: IPOPT ({ret}) stopped at a point with negative curvature, "
                             "a saddle or maximum of the objective (nonconvex or unbounded for this theta)",
                             "failed")
        if status not in ("optimal", "optimal_inaccurate"):
            # IPOPT stopped short of its tolerance (e.g. Search_Direction_Becomes_Too_Small on a
            # badly scaled cost); the polished point is a plan only with a KKT certificate
            residual = self.relative_kkt_residual(theta, x0, v) if np.isfinite(v).all() else np.inf
            if not residual <= CERTIFICATE_TOL:
                raise SolveError(f"{self.spec.name}: IPOPT returned {ret} and the polished point is no "
                                 f"KKT point (relative residual {residual:.2e})", status)
            status = "optimal_inaccurate"
        return self._plan(theta, x0, v, lam, status)

    def _polish(self, theta, x0, v, lam, newton_iters: int = 8, set_changes: int = 4):
        """Newton on the KKT equations of the detected active set (P2-5 with idx fixed).

        The active set starts from the solver's multipliers and constraint values; a
        constraint whose multiplier turns negative is released and a violated one is added,
        as in an active-set method.  Returns the polished point if it satisfies the KKT
        conditions with its active set, else the solver's point unchanged.
        """
        g = np.asarray(self.cp.g(v, x0)).ravel()
        active = (lam > 1e-9) | (g > -1e-8)
        for _ in range(set_changes):
            w, lam_a = self._newton(theta, x0, v, lam[active], active, newton_iters)
            g_w = np.asarray(self.cp.g(w, x0)).ravel()
            if not np.isfinite(w).all():
                break
            if (lam_a < -1e-10).any():
                active[np.flatnonzero(active)[np.argmin(lam_a)]] = False
            elif (g_w[~active] > 0).any():
                active[np.flatnonzero(~active)[np.argmax(g_w[~active])]] = True
            else:
                hit_hi, hit_lo = np.isclose(w, self._ub, rtol=0, atol=1e-10), np.isclose(w, self._lb, rtol=0, atol=1e-10)
                w = np.where(hit_hi, self._ub, np.where(hit_lo, self._lb, w))  # snap onto bounds
                lam = np.zeros(self.cp.n_g)
                lam[active] = np.maximum(lam_a, 0.0)
                return w, lam
        return v, lam

    def _newton(self, theta, x0, v, lam_a, active, iters):
        """Solve grad L = 0, g_active = 0 for (V, lambda_active) by Newton's method."""
        w, lam_a = v.copy(), lam_a.copy()
        n_a = int(active.sum())
        for _ in range(iters):
            full = np.zeros(self.cp.n_g)
            full[active] = lam_a
            grad, hess = (np.asarray(a) for a in self.cp.lagrangian_derivatives(w, x0, theta, full))
            _, g_w, j_g = (np.asarray(a) for a in self.cp.kkt_terms(w, x0))
            j_a = j_g[active]
            res = np.concatenate([grad.ravel(), g_w.ravel()[active]])
            if np.abs(res).max() < 1e-14 * (1 + np.abs(w).max()):
                break
            kkt = np.block([[hess, j_a.T], [j_a, np.zeros((n_a, n_a))]])
            delta = np.linalg.lstsq(kkt, -res, rcond=None)[0]
            w, lam_a = w + delta[: self.cp.n_v], lam_a + delta[self.cp.n_v:]
        return w, lam_a
