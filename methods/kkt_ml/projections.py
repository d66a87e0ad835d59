"""Likelihood bounds of Algorithm P2-1 (P2-9, P2-10): projections of the data onto the constraints.

Math
----
For an index set idx, :math:`\\tilde p = \\max_V \\log p(V|U,\\Sigma)` s.t. :math:`g \\le 0,
g_{\\text{idx}} = 0` — the projection of the data onto the constraint set with idx active,
ignoring optimality — bounds the likelihood of (P2-7) from above: (P2-9) for one
constraint, (P2-10) for a combination.  The projections are separable for input bounds with a
diagonal :math:`\\Sigma` (:math:`\\tilde p` is then a sum of per-constraint terms), a box QP for
input bounds with a general :math:`\\Sigma` (:func:`ioc_envs.core.qp.solve_box_qp`), and an NLP
(CasADi/IPOPT) for general constraints; for Method 3 they also optimise :math:`z(0)`.  Both
classes give ``bound(d, rows)`` for demonstration d with the constraint rows ``rows`` held
active, and say which rows ``conflict`` (two bounds on the same input are never active
together).
"""

from __future__ import annotations

import weakref
from typing import ClassVar

import casadi as ca
import numpy as np

from ioc_envs import ProblemSpec
from ioc_envs.core.qp import solve_box_qp
from methods.kkt_ml.fit_data import FitData

__all__ = ["BoxProjection", "NLPProjection"]


class BoxProjection:
    """Projection of U onto input bounds with some bounds held active.

    With a diagonal Σ it separates per input: the base projection clips U to the bounds, and
    holding bound i (variable j, value b) active lowers the log-likelihood by
    :math:`\\Delta_i = \\tfrac12 w_j[(U_j - b)^2 - (U_j - \\text{clip}(U_j))^2] \\ge 0`.
    Otherwise the free inputs solve a box QP.  For Method 3, z(0) = x(0) at the optimum.
    """

    def __init__(self, spec: ProblemSpec, data: FitData):
        cp = spec.condensed
        # box-constraints: every stacked row is an input bound; row i bounds V[var[i]] at value[i]
        _, self.var, self.value = cp.input_bound_rows()
        self.lb, self.ub = cp.variable_bounds()
        self.W = data.L_u.T @ data.L_u
        self.U = data.U
        self.diagonal = np.allclose(self.W, np.diag(np.diag(self.W)))
        if self.diagonal:
            w, clipped = np.diag(self.W), np.clip(self.U, self.lb, self.ub)
            self._base = 0.5 * ((self.U - clipped) ** 2 * w).sum(axis=1)
            U_row, c_row = self.U[:, self.var], clipped[:, self.var]
            self._delta = 0.5 * w[self.var] * ((U_row - self.value) ** 2 - (U_row - c_row) ** 2)

    def conflicts(self, i: int, j: int) -> bool:
        return self.var[i] == self.var[j]

    def bound(self, d: int, rows: tuple[int, ...]) -> float:
        if self.diagonal:
            return -float(self._base[d] + self._delta[d, list(rows)].sum())
        fixed = np.zeros(len(self.lb), dtype=bool)
        fixed[self.var[list(rows)]] = True
        V = np.zeros(len(self.lb))
        V[self.var[list(rows)]] = self.value[list(rows)]
        free = ~fixed
        if free.any():
            W_ff = self.W[np.ix_(free, free)]
            f = self.W[np.ix_(free, fixed)] @ (V[fixed] - self.U[d, fixed]) - W_ff @ self.U[d, free]
            V[free] = solve_box_qp(W_ff, f, self.lb[free], self.ub[free])[0]
        e = V - self.U[d]
        return -0.5 * float(e @ self.W @ e)


class NLPProjection:
    """Projection onto general constraints (P2-9, P2-10) by CasADi/IPOPT, built once per spec.

    Decision variables V (Method 2) or (V, z0) (Method 3); held-active rows get ``lbg = 0``.
    Exact for convex constraint sets; a local maximum otherwise.
    """

    _CACHE: ClassVar[weakref.WeakKeyDictionary] = weakref.WeakKeyDictionary()

    def __init__(self, spec: ProblemSpec, data: FitData):
        self.spec, self.data, self.n_g = spec, data, spec.condensed.n_g

    @property
    def _solver(self):
        """The IPOPT solver, built on the first bound (a fit that needs no bound never builds it)."""
        per_spec = self._CACHE.setdefault(self.spec, {})
        if self.data.estimate_x0 not in per_spec:
            per_spec[self.data.estimate_x0] = self._build(self.spec, self.data.estimate_x0)
        return per_spec[self.data.estimate_x0]

    @staticmethod
    def _build(spec: ProblemSpec, estimate_x0: bool):
        cp = spec.condensed
        V, x0, g = cp.symbols["V"], cp.symbols["x0"], cp.symbols["g"]
        U, xr = ca.SX.sym("U", cp.n_v), ca.SX.sym("x_rec", spec.n_x)
        Lu, L0 = ca.SX.sym("Lu", cp.n_v, cp.n_v), ca.SX.sym("L0", spec.n_x, spec.n_x)
        f = 0.5 * ca.sumsqr(ca.mtimes(Lu, V - U))
        if estimate_x0:
            f += 0.5 * ca.sumsqr(ca.mtimes(L0, x0 - xr))
            x, p = ca.vertcat(V, x0), ca.vertcat(U, xr, ca.vec(Lu), ca.vec(L0))
        else:
            x, p = V, ca.vertcat(U, x0, ca.vec(Lu), ca.vec(L0))
        opts = {"print_time": False, "ipopt.print_level": 0, "ipopt.sb": "yes", "ipopt.tol": 1e-10}
        return ca.nlpsol("ml_projection", "ipopt", {"x": x, "p": p, "f": f, "g": g}, opts)

    def conflicts(self, i: int, j: int) -> bool:
        return False

    def bound(self, d: int, rows: tuple[int, ...]) -> float:
        data = self.data
        L0 = data.L_0 if data.estimate_x0 else np.eye(len(data.x0[d]))
        p = np.concatenate([data.U[d], data.x0[d], data.L_u.ravel(order="F"), L0.ravel(order="F")])
        guess = np.concatenate([data.U[d], data.x0[d]]) if data.estimate_x0 else data.U[d]
        lbg = np.full(self.n_g, -np.inf)
        lbg[list(rows)] = 0.0
        solver = self._solver
        sol = solver(x0=guess, p=p, lbg=lbg, ubg=np.zeros(self.n_g))
        if not solver.stats()["success"]:
            return -np.inf
        return -float(sol["f"])

