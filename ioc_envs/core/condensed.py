"""Symbolic, condensed form of a :class:`~ioc_envs.core.problem.ProblemSpec`.

Condensing eliminates the states: with :math:`Z = F(V, z_0)` obtained by rolling the
dynamics forward, the problem (P2-2) becomes the problem (P2-4) in the inputs alone,

.. math::

    \\min_V \\; \\theta^T\\phi(V, F(V, z_0)) \\quad \\text{s.t.} \\quad g(V, F(V, z_0)) \\le 0 ,

with Lagrangian :math:`\\mathcal{L}_\\theta = \\theta^T\\phi + \\lambda^T g` and KKT conditions
(P2-5).  Because the stationarity condition is linear in :math:`(\\theta, \\lambda)`,

.. math::

    \\nabla_V \\mathcal{L}_\\theta = J_\\phi(V, z_0)^T \\theta + J_g(V, z_0)^T \\lambda ,

every KKT-based estimator only needs the Jacobians :math:`J_\\phi` and :math:`J_g`, which this
module compiles once per spec with CasADi (exact derivatives, no finite differences).

The stacked constraint vector ``g`` lists, for k = 0..T-1, the finite input bounds
(``v - hi <= 0`` then ``lo - v <= 0``), the stage constraints ``g(z_k, v_k) <= 0`` and the
state bounds of :math:`z_{k+1}`; :attr:`CondensedProblem.constraint_labels` names each row.
"""

from __future__ import annotations

import functools
from typing import TYPE_CHECKING

import casadi as ca
import numpy as np

from ioc_envs.errors import SpecError

if TYPE_CHECKING:
    from ioc_envs.core.problem import ProblemSpec

__all__ = ["CondensedProblem"]


def _column(value, what: str, length: int | None = None) -> ca.SX:
    """Convert what a user callable returned into an SX column, with a clear error."""
    try:
        if isinstance(value, (list, tuple)) or (isinstance(value, np.ndarray) and value.dtype == object):
            value = ca.vertcat(*[ca.SX(v) if not isinstance(v, ca.SX) else v for v in np.ravel(value)])
        col = ca.SX(value)
    except (TypeError, NotImplementedError, RuntimeError) as exc:
        raise SpecError(f"{what} must return CasADi-compatible expressions: {exc}") from None
    col = ca.reshape(col, col.numel(), 1)
    if length is not None and col.numel() != length:
        raise SpecError(f"{what} must return {length} entries, got {col.numel()}")
    return col


def _call(fn, args, what: str):
    try:
        return fn(*args)
    except (TypeError, NotImplementedError, RuntimeError, IndexError, AttributeError) as exc:
        raise SpecError(f"{what} could not be evaluated on CasADi symbols ({type(exc).__name__}: "
                        f"{exc}); write it with casadi operations (ca.sin, ca.vertcat, ...)") from None


def _is_affine(fn: ca.Function, n_in: int, rng: np.random.Generator) -> bool:
    """f(a p + b q) - f(0) == a (f(p) - f(0)) + b (f(q) - f(0)) at random p, q, a, b.

    A numerical check, robust to nonsmooth operations, that needs no derivative: for the
    stacked constraints of a long horizon a symbolic Jacobian costs more than all the rest
    of the construction.
    """
    f0 = np.asarray(fn(np.zeros(n_in))).ravel()
    for _ in range(3):
        p, q = rng.standard_normal((2, n_in))
        a, b = rng.standard_normal(2)
        lhs = np.asarray(fn(a * p + b * q)).ravel() - f0
        rhs = a * (np.asarray(fn(p)).ravel() - f0) + b * (np.asarray(fn(q)).ravel() - f0)
        if not np.allclose(lhs, rhs, rtol=1e-9, atol=1e-9):
            return False
    return True


def _is_quadratic(fn: ca.Function, n_in: int, rng: np.random.Generator) -> bool:
    """f_i(w) == second-order Taylor expansion at 0, for every output i, at random points."""
    w = ca.SX.sym("w", n_in)
    out = fn(w)
    rows = [ca.hessian(out[i], w)[0] for i in range(out.numel())]
    taylor = ca.Function("t", [w], [ca.jacobian(out, w), ca.vertcat(*[ca.reshape(h, 1, -1) for h in rows])])
    f0 = np.asarray(fn(np.zeros(n_in))).ravel()
    j0, h0 = (np.asarray(a) for a in taylor(np.zeros(n_in)))
    hess = h0.reshape(len(f0), n_in, n_in)
    for _ in range(3):
        p = rng.standard_normal(n_in)
        quad = f0 + j0 @ p + 0.5 * np.einsum("i,kij,j->k", p, hess, p)
        if not np.allclose(np.asarray(fn(p)).ravel(), quad, rtol=1e-9, atol=1e-9):
            return False
    return True


class CondensedProblem:
    """Compiled CasADi functions of one spec, condensed in the input sequence ``V``.

    Attributes
    ----------
    n_v : int
        Number of decision variables, ``horizon * n_u``.
    n_g : int
        Number of stacked constraints.
    constraint_labels : tuple of str
        Human-readable name of every stacked constraint, e.g. ``"u0[3] <= 1"``.
    symbols : dict of str to casadi.SX
        ``V`` (n_v), ``x0`` (n_x), ``theta`` (p), ``lam`` (n_g) symbols and the ``phi``, ``g``
        expressions in them, to compile further functions (e.g. derivatives in theta).
    properties : frozenset of str
        ``linear-dynamics``, ``quadratic-cost``, ``linear-constraints``, ``box-constraints``
        (only input bounds), ``stage-cost``.
    """

    def __init__(self, spec: ProblemSpec):
        self.spec = spec
        n_x, n_u, T, p = spec.n_x, spec.n_u, spec.horizon, spec.n_params
        self.n_v = T * n_u

        x, u = ca.SX.sym("x", n_x), ca.SX.sym("u", n_u)
        x_next = _column(_call(spec.dynamics, (x, u), "dynamics"), "dynamics", n_x)
        self.step = ca.Function("f", [x, u], [x_next], ["x", "u"], ["x_next"])
        self._rollout_cache: dict[int, ca.Function] = {}

        V, x0 = ca.SX.sym("V", self.n_v), ca.SX.sym("x0", n_x)
        U = ca.reshape(V, n_u, T).T  # (T, n_u), row k = v_k
        zs = [x0]
        for k in range(T):
            zs.append(self.step(zs[-1], U[k, :].T))
        X = ca.horzcat(*zs).T  # (T+1, n_x)

        if spec.stage_features is not None:
            stage = [_column(_call(spec.stage_features, (zs[k], U[k, :].T), "stage_features"),
                             "stage_features", p) for k in range(T)]
            phi = ca.sum2(ca.horzcat(*stage))
            if spec.terminal_features is not None:
                phi += _column(_call(spec.terminal_features, (zs[T],), "terminal_features"),
                               "terminal_features", p)
        else:
            phi = _column(_call(spec.features, (X, U), "features"), "features", p)

        g, labels = self._stack_constraints(zs, U)
        self.n_g = g.numel()
        self.constraint_labels = tuple(labels)

        self.phi = ca.Function("phi", [V, x0], [phi], ["V", "x0"], ["phi"])
        self.g = ca.Function("g", [V, x0], [g], ["V", "x0"], ["g"])
        theta, lam = ca.SX.sym("theta", p), ca.SX.sym("lam", self.n_g)
        #: the SX symbols and expressions, for estimators that compile their own functions
        self.symbols = {"V": V, "x0": x0, "theta": theta, "lam": lam, "phi": phi, "g": g}
        self.properties = self._classify(x, u, X, U, phi)

    # ------------------------------------------------------------------ derivatives, compiled on first use
    # (their symbolic Jacobians dominate the construction at long horizons, and a forward
    # solver or an estimator that does not use them never pays for them)
    @functools.cached_property
    def kkt_terms(self) -> ca.Function:
        """(J_phi, g, J_g) at (V, x0): everything the KKT relaxation (P2-6a) needs."""
        V, x0, phi, g = (self.symbols[k] for k in ("V", "x0", "phi", "g"))
        return ca.Function("kkt_terms", [V, x0], [ca.jacobian(phi, V), g, ca.jacobian(g, V)],
                           ["V", "x0"], ["J_phi", "g", "J_g"])

    @functools.cached_property
    def lagrangian_derivatives(self) -> ca.Function:
        """Gradient and Hessian of the Lagrangian in V at (V, x0, theta, lam) (Newton polishing, ML methods)."""
        V, x0, theta, lam, phi, g = (self.symbols[k] for k in ("V", "x0", "theta", "lam", "phi", "g"))
        grad_l = ca.gradient(ca.dot(theta, phi) + ca.dot(lam, g), V)
        return ca.Function("dL", [V, x0, theta, lam], [grad_l, ca.jacobian(grad_l, V)],
                           ["V", "x0", "theta", "lam"], ["grad", "hess"])

    # ------------------------------------------------------------------ constraints
    def _stack_constraints(self, zs, U):
        spec = self.spec
        rows, labels = [], []
        kinds = {"upper": [], "lower": [], "upper_var": [], "lower_var": [], "general": []}

        def add(expr, label, kind=None, var=None):
            (kinds[kind] if kind else kinds["general"]).append(len(rows))
            if kind:
                kinds[kind + "_var"].append(var)
            rows.append(expr)
            labels.append(label)

        n_stage = None
        if spec.constraints is not None:
            n_stage = _column(_call(spec.constraints, (zs[0], U[0, :].T), "constraints"), "constraints").numel()
        for k in range(spec.horizon):
            if spec.input_bounds is not None:
                lo, hi = spec.input_bounds
                for j in range(spec.n_u):
                    if np.isfinite(hi[j]):
                        add(U[k, j] - hi[j], f"u{j}[{k}] <= {hi[j]:g}", "upper", k * spec.n_u + j)
                    if np.isfinite(lo[j]):
                        add(lo[j] - U[k, j], f"u{j}[{k}] >= {lo[j]:g}", "lower", k * spec.n_u + j)
            if n_stage is not None:
                gk = _column(spec.constraints(zs[k], U[k, :].T), "constraints", n_stage)
                for i in range(n_stage):
                    add(gk[i], f"g{i}[{k}] <= 0")
            if spec.state_bounds is not None:
                lo, hi = spec.state_bounds
                for j in range(spec.n_x):
                    if np.isfinite(hi[j]):
                        add(zs[k + 1][j] - hi[j], f"x{j}[{k + 1}] <= {hi[j]:g}")
                    if np.isfinite(lo[j]):
                        add(lo[j] - zs[k + 1][j], f"x{j}[{k + 1}] >= {lo[j]:g}")
        self._rows = {key: np.array(val, dtype=int) for key, val in kinds.items()}
        return (ca.vertcat(*rows) if rows else ca.SX(0, 1)), labels

    @property
    def general_rows(self) -> np.ndarray:
        """Rows of the stacked constraints that are not plain input bounds."""
        return self._rows["general"]

    def variable_bounds(self) -> tuple[np.ndarray, np.ndarray]:
        """Bounds on V implied by the input bounds (``±inf`` where unbounded)."""
        lo, hi = np.full(self.n_v, -np.inf), np.full(self.n_v, np.inf)
        if self.spec.input_bounds is not None:
            lo = np.tile(self.spec.input_bounds[0], self.spec.horizon)
            hi = np.tile(self.spec.input_bounds[1], self.spec.horizon)
        return lo, hi

    def input_bound_rows(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Stacked rows that are input bounds, in row order: ``(rows, var, value)``.

        Row ``rows[i]`` bounds ``V[var[i]]`` (above or below) at ``value[i]``.
        """
        r, lo, hi = self._rows, *self.variable_bounds()
        rows = np.concatenate([r["upper"], r["lower"]])
        var = np.concatenate([r["upper_var"], r["lower_var"]])
        value = np.concatenate([hi[r["upper_var"]], lo[r["lower_var"]]])
        order = np.argsort(rows, kind="stable")
        return rows[order], var[order], value[order]

    def bound_multipliers(self, lam_v: np.ndarray) -> np.ndarray:
        """Scatter signed multipliers of variable bounds (+ upper, - lower) into stacked rows."""
        lam = np.zeros(self.n_g)
        r = self._rows
        lam[r["upper"]] = np.maximum(lam_v[r["upper_var"]], 0.0)
        lam[r["lower"]] = np.maximum(-lam_v[r["lower_var"]], 0.0)
        return lam

    # ------------------------------------------------------------------ classification
    def _classify(self, x, u, X, U, phi) -> frozenset[str]:
        spec, rng = self.spec, np.random.default_rng(0)
        props = set()
        xu = ca.vertcat(x, u)
        f_xu = ca.Function("f_xu", [xu], [self.step(x, u)])
        if _is_affine(f_xu, xu.numel(), rng):
            props.add("linear-dynamics")
        V, x0 = self.symbols["V"], self.symbols["x0"]
        w = ca.vertcat(V, x0)
        if "linear-dynamics" in props and _is_quadratic(ca.Function("phi_w", [w], [phi]), w.numel(), rng):
            props.add("quadratic-cost")
        g = self.symbols["g"]
        if g.numel() == 0 or _is_affine(ca.Function("g_w", [w], [g]), w.numel(), rng):
            props.add("linear-constraints")
        if spec.constraints is None and spec.state_bounds is None:
            props.add("box-constraints")
        if spec.stage_features is not None:
            props.add("stage-cost")
        return frozenset(props)

    def lq_matrices(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Per-feature gradient terms of a linear-quadratic problem.

        For linear dynamics and quadratic features, :math:`\\nabla_V\\phi_i = H_i V + G_i z_0
        + c_i`, so the QP of (P2-2) has Hessian :math:`\\sum_i\\theta_i H_i` and linear term
        :math:`\\sum_i \\theta_i (G_i z_0 + c_i)` (the :math:`M_\\theta, N_\\theta` of P2 §5).

        Returns
        -------
        H : ndarray, shape (p, n_v, n_v)
        G : ndarray, shape (p, n_v, n_x)
        c : ndarray, shape (p, n_v)
        """
        if "quadratic-cost" not in self.properties:
            raise SpecError(f"{self.spec.name} is not linear-quadratic")
        V, x0, phi = self.symbols["V"], self.symbols["x0"], self.symbols["phi"]
        jac = ca.jacobian(phi, V)  # (p, n_v), affine in (V, x0)
        fn = ca.Function("lq", [V, x0], [ca.jacobian(ca.vec(jac.T), V), ca.jacobian(ca.vec(jac.T), x0), jac])
        h, g, c = (np.asarray(a) for a in fn(np.zeros(self.n_v), np.zeros(self.spec.n_x)))
        p, n_v = self.spec.n_params, self.n_v
        return h.reshape(p, n_v, n_v), g.reshape(p, n_v, self.spec.n_x), c

    # ------------------------------------------------------------------ numerics
    def step_many(self, states: np.ndarray, inputs: np.ndarray) -> np.ndarray:
        """``f(x_k, u_k)`` for all rows at once (CasADi evaluates column-stacked arguments mapped)."""
        return np.asarray(self.step(states.T, inputs.T)).T.reshape(states.shape)

    def rollout(self, x0: np.ndarray, inputs: np.ndarray) -> np.ndarray:
        """States (T'+1, n_x) from x0 under ``inputs`` (T', n_u)."""
        n = len(inputs)
        fn = self._rollout_cache.get(n)
        if fn is None:
            fn = self._rollout_cache[n] = self.step.mapaccum(n)
        xs = np.asarray(fn(x0, inputs.T)).T
        return np.vstack([x0[None, :], xs])
