"""Forward solver of the shortest-path problem (P1-3): the optimal path between two given states.

P1 predicts a recorded movement by solving (P1-3) — the stage costs between the measured
initial state :math:`x(k)` and the measured end state :math:`x(k+e)` — with the learned cost
and the identified constraints (P1 §4.3):

.. math::

    \\min_{X, U} \\; \\sum_{i=0}^{e-1} \\theta^T\\phi(x_i, u_i)
    \\quad \\text{s.t.} \\quad x_{i+1} = f(x_i, u_i), \\;\\; x_0 = x(k), \\;\\;
    S_e x_e = S_e x(k+e), \\;\\; P [x_i; u_i] \\le p \\;\\; (i = 0..e-1),

with :math:`S_e` selecting the end-state components that are fixed (all of them for (P1-3);
none gives the free-end forward prediction).  Axis-aligned rows are passed as bounds on the
stage points (variable bounds, free for IPOPT), the other rows :math:`(P, p)` and θ as
parameters of one compiled NLP per (spec, e, number of rows), so the many predictions of a
leave-one-out study share it; fewer rows are padded with void rows.  At stage 0 the state is
given, so bounds on it and rows without an input coefficient are a fact about the data there,
not a decision, and are not imposed (a held-out start may lie outside the candidates built
from the other trajectories).  Multiple shooting, solved by IPOPT.

Only smooth stage features (``spec.stage_features``); the spec's own bounds and constraints
are not imposed (pass them as bounds or rows).
"""

from __future__ import annotations

import casadi as ca
import numpy as np

from ioc_envs.core.plan import Plan, check_theta_x0, ipopt_status
from ioc_envs.errors import DataError, SolveError, UnsupportedProblemError

__all__ = ["FixedEndSolver"]


class FixedEndSolver:
    """(P1-3) of the module docstring for one spec, segment length and row budget.

    Parameters
    ----------
    spec : ProblemSpec
        A spec with smooth ``stage_features``.
    steps : int
        Segment length e (number of inputs).
    fixed : sequence of int
        Components of the end state x_e that are fixed to the given end state (empty: free end).
    max_rows : int
        Largest number of general (not axis-aligned) constraint rows a solve may pass.
    """

    def __init__(self, spec, steps: int, fixed=(), max_rows: int = 0):
        if spec.stage_features is None:
            raise UnsupportedProblemError(f"{spec.name}: the fixed-end solver needs smooth stage_features")
        if not (isinstance(steps, (int, np.integer)) and steps >= 1):
            raise DataError(f"steps must be a positive integer, got {steps!r}")
        self.spec, self.steps, self.max_rows = spec, int(steps), int(max_rows)
        self.fixed = np.asarray(fixed, dtype=int).reshape(-1)
        if ((self.fixed < 0) | (self.fixed >= spec.n_x)).any():
            raise DataError(f"fixed end-state components must lie in 0..{spec.n_x - 1}, got {self.fixed.tolist()}")
        n, m, N, r = spec.n_x, spec.n_u, self.steps, self.max_rows
        xs, us = ca.SX.sym("x", n), ca.SX.sym("u", m)
        step = ca.Function("f", [xs, us], [spec.dynamics(xs, us)])
        features = ca.Function("phi", [xs, us], [ca.vertcat(spec.stage_features(xs, us))])
        X, U = ca.SX.sym("X", n, N + 1), ca.SX.sym("U", m, N)
        theta, P, p = ca.SX.sym("theta", spec.n_params), ca.SX.sym("P", r, n + m), ca.SX.sym("p", r)
        cost = ca.dot(theta, ca.sum2(features.map(N)(X[:, :N], U)))
        rows = [ca.vec(X[:, 1:] - step.map(N)(X[:, :N], U))]
        if r:
            rows.append(ca.vec(ca.mtimes(P, ca.vertcat(X[:, :N], U)) - ca.repmat(p, 1, N)))
        self._n_dyn = n * N
        opts = {"print_time": False, "ipopt.print_level": 0, "ipopt.sb": "yes", "ipopt.tol": 1e-8,
                "ipopt.max_iter": 2000, "ipopt.mu_strategy": "adaptive"}
        self._nlp = ca.nlpsol("fixed_end", "ipopt", {"x": ca.vertcat(ca.vec(X), ca.vec(U)),
                                                      "p": ca.vertcat(theta, ca.vec(P), p),
                                                      "f": cost, "g": ca.vertcat(*rows)}, opts)

    def solve(self, theta, x0, x_end=None, P=None, p=None, *, bounds=None, initial_guess=None) -> Plan:
        """The optimal path from ``x0`` to the fixed components of ``x_end`` under the constraints.

        Parameters
        ----------
        theta : array_like, shape (n_params,)
            Stage-cost weights; the path does not change with their scale (they are scaled
            to a largest entry of one before the solve, the cost is reported unscaled).
        x0, x_end : array_like, shape (n_x,)
            Initial and end state (only the ``fixed`` components of ``x_end`` are used).
        P, p : array_like, shapes (rows, n_x + n_u), (rows,), optional
            General linear stage constraints :math:`P[x_i; u_i] \\le p`, at most ``max_rows``.
        bounds : pair of array_like, shape (n_x + n_u,), optional
            Lower and upper bounds on the stage points :math:`[x_i; u_i]` (infinite where none).
        initial_guess : Plan, optional
            Starting states and inputs; default a straight line from ``x0`` to ``x_end``, zero inputs.

        Raises
        ------
        DataError
            Wrong shapes or non-finite values.
        SolveError
            IPOPT fails (e.g. the end state cannot be reached within the constraints).
        """
        spec, N, n, m = self.spec, self.steps, self.spec.n_x, self.spec.n_u
        theta, x0 = check_theta_x0(spec, theta, x0)
        x_end = x0 if x_end is None else np.asarray(x_end, dtype=float).reshape(-1)
        if x_end.shape != (n,) or not np.isfinite(x_end).all():
            raise DataError(f"{spec.name}: the end state must be {n} finite numbers, got shape {x_end.shape}")
        P = np.zeros((0, n + m)) if P is None else np.asarray(P, dtype=float).reshape(-1, n + m)
        p = np.zeros(0) if p is None else np.asarray(p, dtype=float).reshape(-1)
        if len(P) != len(p) or len(P) > self.max_rows or not (np.isfinite(P).all() and np.isfinite(p).all()):
            raise DataError(f"{spec.name}: constraint rows must be finite, P (rows, {n + m}) and p (rows,) with at "
                            f"most {self.max_rows} rows, got {P.shape}, {p.shape}")
        lo, hi = (np.full(n + m, -np.inf), np.full(n + m, np.inf)) if bounds is None else \
            (np.asarray(b, dtype=float).reshape(-1) for b in bounds)
        if lo.shape != (n + m,) or hi.shape != (n + m,) or np.isnan(lo).any() or np.isnan(hi).any() or (lo > hi).any():
            raise DataError(f"{spec.name}: bounds must be two arrays of {n + m} numbers with lower <= upper")
        scale = float(np.abs(theta).max())
        if not scale > 0:
            raise DataError(f"{spec.name}: theta is zero; every path is optimal")
        rows, rhs = np.zeros((self.max_rows, n + m)), np.zeros(self.max_rows)
        rows[: len(P)], rhs[: len(p)] = P, p
        ubg = np.zeros((N, self.max_rows))
        ubg[0, ~(np.abs(rows[:, n:]) > 0).any(axis=1)] = np.inf     # stage 0: the given state (module docstring)
        ubg[:, len(P):] = np.inf                                     # the void rows
        lbg = np.r_[np.zeros(self._n_dyn), np.full(N * self.max_rows, -np.inf)]
        ubg = np.r_[np.zeros(self._n_dyn), ubg.ravel()]
        x_lo, x_hi = np.tile(lo[:n], (N + 1, 1)), np.tile(hi[:n], (N + 1, 1))
        x_lo[0] = x_hi[0] = x0
        x_lo[N], x_hi[N] = -np.inf, np.inf
        x_lo[N, self.fixed] = x_hi[N, self.fixed] = x_end[self.fixed]
        lbx = np.r_[x_lo.ravel(), np.tile(lo[n:], N)]
        ubx = np.r_[x_hi.ravel(), np.tile(hi[n:], N)]
        if initial_guess is None:
            states = x0 + np.linspace(0.0, 1.0, N + 1)[:, None] * (x_end - x0)
            inputs = np.zeros((N, m))
        else:
            states, inputs = initial_guess.states, initial_guess.inputs
        guess = np.clip(np.r_[states.ravel(), inputs.ravel()], lbx, ubx)
        sol = self._nlp(x0=guess, p=np.r_[theta / scale, rows.T.ravel(), rhs], lbx=lbx, ubx=ubx, lbg=lbg, ubg=ubg)
        ret = self._nlp.stats()["return_status"]
        status = ipopt_status(ret)
        if status not in ("optimal", "optimal_inaccurate"):
            raise SolveError(f"{spec.name}: fixed-end prediction (P1-3), IPOPT returned {ret}", status)
        w = np.asarray(sol["x"], dtype=float).ravel()
        states, inputs = w[: n * (N + 1)].reshape(N + 1, n), w[n * (N + 1):].reshape(N, m)
        cost = float(np.asarray(sol["f"]).item()) * scale
        lam = np.maximum(np.asarray(sol["lam_g"], dtype=float).ravel()[self._n_dyn:], 0.0) * scale
        return Plan(inputs, states, lam, cost, status, "fixed-end")
