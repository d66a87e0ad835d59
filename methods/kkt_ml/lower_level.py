"""The lower level of (P2-7) for a fixed index set: (V, λ) of KKT_{θ,idx} and their derivatives.

Math
----
**Combinatorial problem (P2-7).**  Replacing the lower level (P2-4) by its KKT conditions
(P2-5) with an index set :math:`\\text{idx} \\in \\{0,1\\}^s` of active constraints gives, for a
fixed idx, the smooth problem

.. math::

    p(\\text{idx}) = \\max_{\\theta[, z(0)]} \\log p(V|U,\\Sigma) \\;[+ \\log p(z(0)|x(0),\\Sigma_0)]
    \\quad \\text{s.t.} \\quad \\text{KKT}_{\\theta,\\text{idx}}:\\;
    \\nabla_V\\mathcal L_\\theta = 0,\\; g_{\\text{idx}} = 0,\\; g \\le 0,\\; \\lambda \\ge 0,\\;
    \\lambda_{-\\text{idx}} = 0 .

For fixed :math:`(\\theta, z(0))` the equalities :math:`F(V,\\lambda_{\\text{idx}}) =
(\\nabla_V\\mathcal L_\\theta, g_{\\text{idx}}) = 0` determine :math:`V(\\theta, z(0))` and
:math:`\\lambda_{\\text{idx}}(\\theta, z(0))`: a linear system for linear dynamics, quadratic
features and linear constraints (P2 §5: :math:`M_\\theta V + N_\\theta z(0) = 0` plus the
active rows), a Newton iteration otherwise, converged when the residual is down to the
round-off of its own evaluation (a small multiple of ε times the size of the terms it
sums) and started, where it fails from a nearby point, at the minimiser of (P2-4) from the
forward solver.  Their derivatives follow from the implicit
function theorem with the KKT matrix :math:`K = [\\nabla^2_{VV}\\mathcal L, J_{\\text{idx}}^T;
J_{\\text{idx}}, 0]`:

.. math::

    \\frac{\\partial(V, \\lambda_{\\text{idx}})}{\\partial\\theta} = -K^{-1}
    \\begin{bmatrix} J_\\phi^T \\\\ 0 \\end{bmatrix}, \\qquad
    \\frac{\\partial(V, \\lambda_{\\text{idx}})}{\\partial z(0)} = -K^{-1}
    \\begin{bmatrix} \\nabla^2_{V z_0}\\mathcal L \\\\ \\partial g_{\\text{idx}}/\\partial z_0 \\end{bmatrix} .

Second derivatives (for the exact Hessian of the SQP, :mod:`methods.kkt_ml.subproblem`) come
from a second-order adjoint of the same system.  A KKT point is a solution of (P2-4) only if
it is a strict local minimiser: the second-order sufficient condition is checked separately.
"""

from __future__ import annotations

import dataclasses
import functools
import weakref

import casadi as ca
import numpy as np

from ioc_envs import ProblemSpec, SolveError
from ioc_envs.core.buffered import BufferedFunction
from methods.numerics import null_space, positive_definite_on

__all__ = ["LowerLevel", "LowerSolution", "lower_level_of", "nonsmooth_operations", "NEWTON_ROUNDOFF"]

#: Newton's iteration on KKT_{θ,idx} has converged when the residual is at most this many
#: machine epsilons times the size of the terms it sums (:meth:`LowerLevel._roundoff`)
NEWTON_ROUNDOFF = 16


@dataclasses.dataclass
class LowerSolution:
    """(V, λ) solving KKT_{θ,idx} at (θ, z0), with constraint values and sensitivities."""

    V: np.ndarray
    lam: np.ndarray
    g: np.ndarray
    j_g: np.ndarray        # dg/dV
    dg_dz0: np.ndarray
    dV_dtheta: np.ndarray  # (n_v, p)
    dlam_dtheta: np.ndarray  # (n_active, p)
    dV_dz0: np.ndarray     # (n_v, n_x)
    dlam_dz0: np.ndarray   # (n_active, n_x)
    theta: np.ndarray
    z0: np.ndarray
    active: np.ndarray     # indices of the active constraints
    K: np.ndarray          # the KKT matrix at the solution


class LowerLevel:
    """Solves the equalities of KKT_{θ,idx}, :math:`\\nabla_V\\mathcal L_\\theta = 0`,
    :math:`g_{\\text{idx}} = 0`, for (V, λ_idx) and differentiates them (one per spec).

    For linear dynamics, quadratic features and affine constraints the equalities are linear
    in (V, λ) with matrices precomputed per feature (P2 §5), so one solve with K is exact;
    otherwise CasADi evaluates exact derivatives and Newton's method iterates.
    """

    #: forward-solver optima kept per spec (:meth:`solve_from_optimum`)
    memo_size = 1024

    def __init__(self, spec: ProblemSpec, *, newton_iters: int = 30):
        self.spec = spec
        self._plans: dict[tuple[bytes, bytes], tuple[np.ndarray, np.ndarray] | None] = {}
        cp = spec.condensed
        self.n_v, self.n_g, self.n_x, self.p = cp.n_v, cp.n_g, spec.n_x, spec.n_params
        self.newton_iters = newton_iters
        self.affine = {"quadratic-cost", "linear-constraints"} <= spec.properties
        sym = cp.symbols
        V, x0, theta, lam, phi, g = (sym[k] for k in ("V", "x0", "theta", "lam", "phi", "g"))
        j_phi, j_g = ca.jacobian(phi, V), ca.jacobian(g, V)
        if self.affine:
            self._H, self._G, self._c = cp.lq_matrices()
            self._H_flat, self._G_flat = self._H.reshape(self.p, -1), self._G.reshape(self.p, -1)
            lin = ca.Function("g_lin", [V, x0], [j_g, ca.jacobian(g, x0), g])  # g = A V + B z0 + g0
            self._A, self._B, self._g0 = (np.asarray(a).reshape(shape) for a, shape in zip(
                lin(np.zeros(self.n_v), np.zeros(self.n_x)),
                [(self.n_g, self.n_v), (self.n_g, self.n_x), (self.n_g,)]))
        else:
            grad = ca.mtimes(j_phi.T, theta) + ca.mtimes(j_g.T, lam)
            w = ca.vertcat(V, x0, theta, lam)  # one packed argument and result: one conversion per call
            terms = [grad, ca.jacobian(grad, V), j_phi, g, j_g, ca.jacobian(grad, x0), ca.jacobian(g, x0)]
            self._fn = BufferedFunction("ml_terms", w, ca.vertcat(*[ca.vec(t) for t in terms]))
            self._shapes = [t.shape for t in terms]
            pi_V, weights = ca.SX.sym("pi_V", self.n_v), ca.SX.sym("w_g", self.n_g)
            psi = ca.dot(pi_V, grad) + ca.dot(weights, g)
            # ∇²_u ψ W by forward differentiation of ∇_u ψ along the p + n_x columns of W: its
            # cost grows with the horizon like ψ's, where the full Hessian in u (n_v + n_x + p + n_g
            # square) grows with its square and dominates the fit at long horizons
            seeds = ca.SX.sym("W", w.numel(), self.p + self.n_x)
            self._second = BufferedFunction("ml_second_order", ca.vertcat(w, pi_V, weights, ca.vec(seeds)),
                                            ca.jtimes(ca.gradient(psi, w), w, seeds))
            self._n_w = w.numel()

    def _terms(self, V, z0, theta, lam):
        """grad_V L, its Hessian, J_phi, g, J_g, d(grad_V L)/dz0, dg/dz0 at one point (CasADi)."""
        flat = self._fn(np.concatenate([V, z0, theta, lam]))
        out, at = [], 0
        for shape in self._shapes:
            size = shape[0] * shape[1]
            out.append(flat[at:at + size].reshape(shape, order="F"))  # CasADi vec is column-major
            at += size
        out[0], out[3] = out[0].ravel(), out[3].ravel()  # grad and g are vectors
        return out

    def solve(self, theta, z0, active, V, lam) -> LowerSolution | None:
        """(V, λ) of KKT_{θ,idx} and their derivatives; None if K is singular or Newton fails.

        Affine case: one linear solve with K.  Otherwise Newton's method from (V, λ).
        """
        ia = np.flatnonzero(active)
        n_v, n_a = self.n_v, len(ia)
        K = np.zeros((n_v + n_a, n_v + n_a))
        try:
            if self.affine:
                hess = (theta @ self._H_flat).reshape(n_v, n_v)      # Σ_j θ_j H_j
                dgrad_dz0 = (theta @ self._G_flat).reshape(n_v, self.n_x)
                K[:n_v, :n_v], K[:n_v, n_v:], K[n_v:, :n_v] = hess, self._A[ia].T, self._A[ia]
                rhs = np.concatenate([dgrad_dz0 @ z0 + theta @ self._c, self._B[ia] @ z0 + self._g0[ia]])
                w = np.linalg.solve(K, -rhs)
                V, lam = w[:n_v], np.zeros(self.n_g)
                lam[ia] = w[n_v:]
                j_phi = self._H @ V + self._G @ z0 + self._c
                g, j_g, dg_dz0 = self._A @ V + self._B @ z0 + self._g0, self._A, self._B
            else:
                lam = np.where(active, lam, 0.0)
                for it in range(self.newton_iters + 1):
                    grad, hess, j_phi, g, j_g, dgrad_dz0, dg_dz0 = self._terms(V, z0, theta, lam)
                    K[:n_v, :n_v], K[:n_v, n_v:], K[n_v:, :n_v] = hess, j_g[ia].T, j_g[ia]
                    res = np.concatenate([grad, g[ia]])
                    if np.abs(res).max(initial=0.0) <= self._roundoff(K, V, lam, ia, j_phi, j_g, theta):
                        break
                    if it == self.newton_iters:
                        return None
                    step = np.linalg.solve(K, -res)
                    V = V + step[:n_v]
                    lam[ia] += step[n_v:]
            rhs = np.zeros((n_v + n_a, self.p + self.n_x))
            rhs[:n_v, :self.p], rhs[:n_v, self.p:], rhs[n_v:, self.p:] = j_phi.T, dgrad_dz0, dg_dz0[ia]
            sens = -np.linalg.solve(K, rhs)
        except np.linalg.LinAlgError:
            return None
        if not (np.isfinite(sens).all() and np.isfinite(V).all()):
            return None
        p = self.p
        return LowerSolution(V, lam, g, j_g, dg_dz0, sens[:n_v, :p], sens[n_v:, :p], sens[:n_v, p:], sens[n_v:, p:],
                              theta, z0, ia, K)

    def solve_from_optimum(self, theta, z0, active) -> LowerSolution | None:
        """:meth:`solve` started at the minimiser of (P2-4) for θ from z0, by the forward solver.

        Newton's method converges only close to a root; from the recorded inputs it does so
        when θ is close to the data's, but a start such as Method 1's estimate on noisy data
        can be far from it, and on a nonconvex lower level (a pendulum swing-up) the
        iteration then diverges.  The forward solver's optimum V(θ) is what (P2-6b) compares
        with the data; from it (and its multipliers) Newton converges at once when idx is the
        optimum's active set.  None if the forward solver fails too, and in the affine case,
        where :meth:`solve` is one exact linear solve and fails only for a singular K.

        The optima are memoised per spec on the exact bytes of (θ, z0) (at most
        :attr:`memo_size`): every index set of Algorithm P2-1 evaluates the same starts, and the
        forward solver (IPOPT from a fixed guess, then a Newton polish) is deterministic, so a
        repeated point gets the same plan without solving again.
        """
        if self.affine:
            return None
        key = (theta.tobytes(), z0.tobytes())
        if key not in self._plans:
            if len(self._plans) >= self.memo_size:
                self._plans.clear()
            try:
                plan = self.spec.ocp.solve(theta, z0)
                self._plans[key] = (plan.inputs.reshape(-1), plan.multipliers)
            except SolveError:
                self._plans[key] = None
        if self._plans[key] is None:
            return None
        V, lam = self._plans[key]
        return self.solve(theta, z0, active, V.copy(), lam.copy())

    @staticmethod
    def _roundoff(K, V, lam, ia, j_phi, j_g, theta) -> float:
        """Level below which the KKT residual is round-off, :data:`NEWTON_ROUNDOFF` ε ||s||_∞.

        Evaluating F = (∇_V L, g_idx) in floating point sums terms of the size
        s = |K| |(V, λ_idx)| + |J_φ^T| |θ| + |J_g^T| |λ| (a relative error ε of the point
        changes F by |K| |(V, λ_idx)| ε); no iterate is more accurate than that.  A fixed
        absolute tolerance is either unreachable (long horizons, weights of very different
        size: the residual of the damped pendulum's optimum stalls at 1e-10) or too loose.
        """
        w = np.concatenate([V, lam[ia]])
        size = np.abs(K) @ np.abs(w)
        size[: len(V)] += np.abs(j_phi.T) @ np.abs(theta) + np.abs(j_g.T) @ np.abs(lam)
        return NEWTON_ROUNDOFF * np.finfo(float).eps * float(size.max(initial=0.0))

    def strict_minimum(self, sol: LowerSolution) -> bool:
        """Second-order sufficient condition: ∇²_VV L positive definite on the null space of the
        gradients of the strongly active constraints (λ_i > 0), so V is a strict local minimiser
        of (P2-4), not only a KKT point (rank rule of :mod:`methods.numerics`)."""
        n_v = self.n_v
        hess = sol.K[:n_v, :n_v]
        scale = max(np.abs(np.linalg.eigvalsh(hess)).max(), 1e-300)
        j_a = sol.K[n_v:, :n_v][sol.lam[sol.active] > 1e-7 * scale]
        return positive_definite_on(hess, null_space(j_a))

    def second_order(self, sol: LowerSolution, s_V, s_lam, kappa) -> np.ndarray:
        """Hessian in (θ, z0) of  s_V^T V + s_lam^T λ_idx + κ^T g(V, z0)  along the solution.

        Second-order adjoint: with π = -K^{-1} ∂χ/∂(V, λ_idx), the Hessian is W^T ∇²_u(π_V^T
        ∇_V L + (π_idx + κ)^T g) W, u = (V, z0, θ, λ), W = du/d(θ, z0).  In the affine case the
        only second derivatives are the bilinear θ–V and θ–z0 terms H_j π_V and G_j^T π_V.
        """
        n_v, p, n_x = self.n_v, self.p, self.n_x
        pi = -np.linalg.solve(sol.K, np.concatenate([s_V + sol.j_g.T @ kappa, s_lam]))
        pi_V = pi[:n_v]
        if self.affine:
            M = (self._H @ pi_V).T                      # (n_v, p): column j = H_j π_V
            N = np.einsum("jvx,v->jx", self._G, pi_V)   # (p, n_x): row j = G_j^T π_V
            S = np.zeros((p + n_x, p + n_x))
            S[:p, :p] = sol.dV_dtheta.T @ M + M.T @ sol.dV_dtheta
            S[:p, p:] = M.T @ sol.dV_dz0 + N
            S[p:, :p] = S[:p, p:].T
            return S
        weights = kappa.copy()
        weights[sol.active] += pi[n_v:]
        W = np.zeros((n_v + n_x + p + self.n_g, p + n_x))
        W[:n_v, :p], W[:n_v, p:] = sol.dV_dtheta, sol.dV_dz0
        W[n_v:n_v + n_x, p:] = np.eye(n_x)
        W[n_v + n_x:n_v + n_x + p, :p] = np.eye(p)
        W[n_v + n_x + p + sol.active, :p], W[n_v + n_x + p + sol.active, p:] = sol.dlam_dtheta, sol.dlam_dz0
        hess_W = self._second(np.concatenate([sol.V, sol.z0, sol.theta, sol.lam, pi_V, weights, W.ravel(order="F")]))
        S = W.T @ hess_W.reshape(W.shape, order="F")
        return 0.5 * (S + S.T)


#: CasADi operations whose derivative jumps (or vanishes where the value jumps)
_NONSMOOTH = {ca.OP_FABS: "fabs", ca.OP_SIGN: "sign", ca.OP_FMIN: "fmin", ca.OP_FMAX: "fmax", ca.OP_FLOOR: "floor",
              ca.OP_CEIL: "ceil", ca.OP_FMOD: "fmod", ca.OP_REMAINDER: "remainder", ca.OP_COPYSIGN: "copysign",
              ca.OP_IF_ELSE_ZERO: "if_else"}


@functools.lru_cache(maxsize=32)
def nonsmooth_operations(spec: ProblemSpec) -> tuple[str, ...]:
    """The nonsmooth CasADi operations in the condensed features and constraints of ``spec``.

    The lower level needs :math:`\\nabla_V\\mathcal L_\\theta` to be differentiable: at a kink
    (e.g. :math:`u = 0` under :math:`r|u|`, where the optimum of an L1 cost typically sits)
    the KKT point of (P2-5) is no root of a smooth system, Newton's method has nothing to
    converge to and the sensitivities of the implicit function theorem do not exist.
    """
    cp = spec.condensed
    fn = ca.Function("smoothness", [cp.symbols["V"], cp.symbols["x0"]], [cp.symbols["phi"], cp.symbols["g"]])
    found = {fn.instruction_id(k) for k in range(fn.n_instructions())}
    return tuple(sorted(name for op, name in _NONSMOOTH.items() if op in found))


_LOWER: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()


def lower_level_of(spec: ProblemSpec) -> LowerLevel:
    """The :class:`LowerLevel` of ``spec``, built once (its CasADi functions are compiled per spec)."""
    if spec not in _LOWER:
        _LOWER[spec] = LowerLevel(spec)
    return _LOWER[spec]
