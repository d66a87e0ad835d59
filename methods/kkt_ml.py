"""P2 Methods 2 and 3: maximum-likelihood IOC with the KKT conditions, by Algorithm P2-1.

Registered as ``kkt-ml`` (Method 2, P2-6b) and ``kkt-ml-x0`` (Method 3, P2-6c).

Math
----
**Noise model (P2-3).**  A demonstration is the optimum :math:`V` of (P2-2) from the nominal
initial state :math:`z(0)`, recorded with noise: :math:`x(0) \\sim \\mathcal N(z(0), \\Sigma_0)`
(P2-3a) and :math:`U \\sim \\mathcal N(V, \\Sigma)` (P2-3b), :math:`\\Sigma` block diagonal with
blocks :math:`\\Sigma^u_k`.  Up to constants the log-likelihoods are

.. math::

    \\log p(V | U, \\Sigma) = -\\tfrac12 \\|U - V\\|^2_{\\Sigma^{-1}}, \\qquad
    \\log p(z(0) | x(0), \\Sigma_0) = -\\tfrac12 \\|x(0) - z(0)\\|^2_{\\Sigma_0^{-1}} .

**Method 2 (P2-6b)** takes :math:`z(0) = x(0)` and maximises :math:`\\log p(V|U,\\Sigma)` over
:math:`\\theta`, where :math:`V` solves the lower-level problem (P2-4) from :math:`x(0)`.
**Method 3 (P2-6c)** also maximises over :math:`z(0)` and adds
:math:`\\log p(z(0)|x(0),\\Sigma_0)`.  Several demonstrations share :math:`\\theta`; each has its
own :math:`V_d` (and :math:`z_d(0)`), and their log-likelihoods add.  The likelihood is
invariant to the scale of :math:`\\theta` (so is :math:`V`).  Fixing one parameter, as P2 §6.1
does (:math:`\\theta_4 = 1`), would send the others to infinity whenever the maximum lies on
:math:`\\theta_4 = 0`, which happens for weak signals; θ is therefore optimised on the unit
sphere within the cone of admissible parameters (the spec's lower bounds made homogeneous
with its normalisation :math:`c^T\\theta = v`: :math:`v\\theta_j - l_j c^T\\theta \\ge 0`,
:math:`c^T\\theta \\ge 0`), and the estimate is reported on the spec's normalisation (on the
unit sphere, with a note, if :math:`c^T\\hat\\theta = 0`).

**Combinatorial problem (P2-7).**  Replacing the lower level by its KKT conditions (P2-5)
with an index set :math:`\\text{idx} \\in \\{0,1\\}^s` of active constraints gives, for a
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
active rows), a Newton iteration otherwise.  Their derivatives follow from the implicit
function theorem with the KKT matrix :math:`K = [\\nabla^2_{VV}\\mathcal L, J_{\\text{idx}}^T;
J_{\\text{idx}}, 0]`:

.. math::

    \\frac{\\partial(V, \\lambda_{\\text{idx}})}{\\partial\\theta} = -K^{-1}
    \\begin{bmatrix} J_\\phi^T \\\\ 0 \\end{bmatrix}, \\qquad
    \\frac{\\partial(V, \\lambda_{\\text{idx}})}{\\partial z(0)} = -K^{-1}
    \\begin{bmatrix} \\nabla^2_{V z_0}\\mathcal L \\\\ \\partial g_{\\text{idx}}/\\partial z_0 \\end{bmatrix} .

What is left is a small nonlinear least-squares problem in :math:`y = (\\theta[, z(0)])` with
residual :math:`r(y) = (\\Sigma^{-1/2}(V - U)[, \\Sigma_0^{-1/2}(z(0) - x(0))])` and the
inequalities :math:`c(y) \\ge 0`: :math:`-g_{-\\text{idx}} \\ge 0`, :math:`\\lambda_{\\text{idx}}
\\ge 0` and the cone.  It is solved by SQP with steps tangent to the sphere: each step
minimises the quadratic model with the exact Hessian of the Lagrangian
:math:`\\tfrac12\\|r\\|^2 - \\nu^Tc` — :math:`J^TJ` plus the curvature of :math:`V(y)` and
:math:`\\lambda(y)`, from a second-order adjoint of the KKT system — subject to the linearised
inequalities, exactly (:func:`methods.constrained_lsq.solve_lsi` on its Cholesky factor; the
Gauss–Newton matrix where the Hessian is indefinite; a violation-minimising step where the
linearisation is inconsistent).  Levenberg–Marquardt damping and the exact penalty
:math:`\\tfrac12\\|r\\|^2 + \\rho\\sum_i\\max(0, -c_i)` globalise it (P2 Remark 1 uses a
projected gradient method with backtracking instead).  The curvature terms matter where the
maximum lies on a curved boundary of the region, e.g. an input touching its bound; on
consistent data convergence is quadratic and noise-free recovery exact to machine precision.
Each subproblem starts from Method 1's estimate (``kkt-relaxed``) and from θ_i ∝ 1/φ_i(U, x(0))
(Method 1 often collapses onto the boundary of the cone, P2 Theorem 2), the more feasible
first; z(0) starts at x(0).

**Algorithm P2-1** avoids solving (P2-7) for all :math:`2^s` index sets with likelihood
bounds (Proposition 1: more constraints never raise a maximum):

1. :math:`\\hat\\theta, p^0` from (P2-7) with idx = 0 (P2-8).
2. For each constraint i, :math:`\\bar p^i = \\max_V \\log p(V|U,\\Sigma)` s.t. :math:`g \\le 0,
   g_i = 0` (P2-9) — the projection of the data onto the constraint set with i active,
   ignoring optimality.  Constraint i is discarded if :math:`\\bar p^i \\le p^0`.
3. For the combinations idx\\ :sup:`j` of retained constraints, the bounds :math:`\\tilde p^j`
   (P2-10), the same projection with all of idx\\ :sup:`j` active, sorted decreasingly (P2-11).
4. With :math:`\\hat p = p^0`, solve (P2-7) for idx\\ :sup:`1`, idx\\ :sup:`2`, ... while
   :math:`\\tilde p^j > \\hat p`, keeping the best solution (lines 5–9).

The projections are separable for input bounds with a diagonal :math:`\\Sigma`
(:math:`\\tilde p^j` is then a sum of per-constraint terms), a box QP for input bounds with a
general :math:`\\Sigma` (:func:`ioc_envs.core.qp.solve_box_qp`), and an NLP (CasADi/IPOPT) for
general constraints; for Method 3 they also optimise :math:`z(0)`.  :math:`\\mathcal D` is
generated lazily, in the order of line 5: a priority queue holds combinations by bound, and a
combination enters when the one without its last constraint leaves (by Proposition 1 that
one's bound is at least as high), so the subproblems solved and their order are exactly
those of the algorithm, without building all of :math:`\\mathcal D`; combinations whose bound
is not above :math:`\\hat p` never enter (the loop would stop before them).  Two bounds on the
same input are never active together; ties go to the larger combination.  If the stopping
rule has not ended the loop after ``max_candidates`` subproblems, the index set is fixed
instead, as the P2 addendum suggests: Method 1's rule (constraints active where the data
reach them, :math:`g_i(U, x(0)) \\ge 0`) is solved too, the best solution so far is returned
with status ``"optimal_inaccurate"`` and the reason is in ``diagnostics["fallback"]``.

Failure modes, per subproblem: ``"infeasible"`` if the iteration ends without a feasible point
(the region of θ in which idx is the optimal active set is empty or not reached — a local
certificate, as IPOPT's); ``"ill_posed"`` if it converges to a θ at which V is a KKT point but
no strict minimiser of (P2-4) (second-order sufficient condition violated, e.g. on a face of
the parameter cone where an input has no curvature); ``"failed"`` if the lower level cannot be
solved or the iteration does not converge.  Only ``"optimal"`` subproblems count in lines 5–9
and can be returned.  The fit is ``"optimal_inaccurate"`` if a failed subproblem might have
held a better optimum or the fallback was used, ``"ill_posed"`` if a degenerate point is more
likely than every admissible one or the residual Jacobian is rank deficient (θ then is
diagnostic only), and ``"infeasible"``/``"failed"`` without θ if nothing was solved.
"""

from __future__ import annotations

import dataclasses
import heapq
import weakref
from typing import Any, ClassVar

import casadi as ca
import numpy as np
from scipy.linalg import solve_triangular
from threadpoolctl import ThreadpoolController

from ioc_envs import ConfigError, ProblemSpec, SolveError
from ioc_envs.core.qp import solve_box_qp
from methods.base import FAILED, ILL_POSED, INACCURATE, INFEASIBLE, OPTIMAL, FittedResult
from methods.constrained_lsq import solve_lsi
from methods.kkt_relaxed import KKTRelaxed, ParametrisedEstimator
from methods.validation import check, check_choice

__all__ = ["KKTML", "KKTMLX0", "ENUMERATIONS"]

#: ways to search the active sets: Algorithm P2-1 (with the addendum's fallback), every
#: feasible combination (a reference for small problems), or the addendum's fixed index set
ENUMERATIONS = ("algorithm", "exhaustive", "fixed")


# ---------------------------------------------------------------------- noise model (P2-3)
def _information_factor(cov, block: int, n_blocks: int, what: str) -> np.ndarray:
    """Matrix L with :math:`L^TL = \\Sigma^{-1}` for Σ given per block or in full.

    ``cov`` is a (block, block) covariance repeated on the diagonal (:math:`\\Sigma^u_k`, the
    same for every k) or the full (block * n_blocks)² matrix.
    """
    cov = np.asarray(cov, dtype=float)
    n = block * n_blocks
    if cov.shape == (block, block):
        cov = np.kron(np.eye(n_blocks), cov)
    if cov.shape != (n, n) or not np.isfinite(cov).all() or not np.allclose(cov, cov.T):
        raise ConfigError(f"{what} must be a symmetric ({block}, {block}) or ({n}, {n}) matrix, got "
                          f"shape {cov.shape}")
    try:
        chol = np.linalg.cholesky(cov)
    except np.linalg.LinAlgError:
        raise ConfigError(f"{what} must be positive definite") from None
    return solve_triangular(chol, np.eye(n), lower=True)  # Σ = K K^T  =>  Σ^{-1} = K^{-T} K^{-1}


# ------------------------------------------------ lower level for a fixed index set (P2-7)
@dataclasses.dataclass
class _LowerSolution:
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


class _LowerLevel:
    """Solves the equalities of KKT_{θ,idx}, :math:`\\nabla_V\\mathcal L_\\theta = 0`,
    :math:`g_{\\text{idx}} = 0`, for (V, λ_idx) and differentiates them (one per spec).

    For linear dynamics, quadratic features and affine constraints the equalities are linear
    in (V, λ) with matrices precomputed per feature (P2 §5), so one solve with K is exact;
    otherwise CasADi evaluates exact derivatives and Newton's method iterates.
    """

    def __init__(self, spec: ProblemSpec, *, newton_iters: int = 30):
        cp = spec.condensed
        self.n_v, self.n_g, self.n_x, self.p = cp.n_v, cp.n_g, spec.n_x, spec.n_params
        self.newton_iters = newton_iters
        self.affine = {"quadratic-cost", "linear-constraints"} <= spec.properties
        sym = cp.symbols
        V, x0, theta, lam, phi, g = (sym[k] for k in ("V", "x0", "theta", "lam", "phi", "g"))
        j_phi, j_g = ca.jacobian(phi, V), ca.jacobian(g, V)
        if self.affine:
            self._H, self._G, self._c = cp.lq_matrices()
            lin = ca.Function("g_lin", [V, x0], [j_g, ca.jacobian(g, x0), g])  # g = A V + B z0 + g0
            self._A, self._B, self._g0 = (np.asarray(a).reshape(shape) for a, shape in zip(
                lin(np.zeros(self.n_v), np.zeros(self.n_x)),
                [(self.n_g, self.n_v), (self.n_g, self.n_x), (self.n_g,)]))
        else:
            grad = ca.mtimes(j_phi.T, theta) + ca.mtimes(j_g.T, lam)
            w = ca.vertcat(V, x0, theta, lam)  # one packed argument and result: one conversion per call
            terms = [grad, ca.jacobian(grad, V), j_phi, g, j_g, ca.jacobian(grad, x0), ca.jacobian(g, x0)]
            self._fn = ca.Function("ml_terms", [w], [ca.vertcat(*[ca.vec(t) for t in terms])])
            self._shapes = [t.shape for t in terms]
            pi_V, weights = ca.SX.sym("pi_V", self.n_v), ca.SX.sym("w_g", self.n_g)
            psi = ca.dot(pi_V, grad) + ca.dot(weights, g)
            self._second = ca.Function("ml_second_order", [ca.vertcat(w, pi_V, weights)], [ca.hessian(psi, w)[0]])

    def _terms(self, V, z0, theta, lam):
        """grad_V L, its Hessian, J_phi, g, J_g, d(grad_V L)/dz0, dg/dz0 at one point (CasADi)."""
        flat = np.asarray(self._fn(np.concatenate([V, z0, theta, lam]))).ravel()
        out, at = [], 0
        for shape in self._shapes:
            size = shape[0] * shape[1]
            out.append(flat[at:at + size].reshape(shape, order="F"))  # CasADi vec is column-major
            at += size
        out[0], out[3] = out[0].ravel(), out[3].ravel()  # grad and g are vectors
        return out

    def solve(self, theta, z0, active, V, lam) -> _LowerSolution | None:
        """(V, λ) of KKT_{θ,idx} and their derivatives; None if K is singular or Newton fails.

        Affine case: one linear solve with K.  Otherwise Newton's method from (V, λ).
        """
        ia = np.flatnonzero(active)
        n_v, n_a = self.n_v, len(ia)
        K = np.zeros((n_v + n_a, n_v + n_a))
        try:
            if self.affine:
                hess, dgrad_dz0 = np.tensordot(theta, self._H, 1), np.tensordot(theta, self._G, 1)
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
                    if np.abs(res).max(initial=0.0) <= 1e-11 * (1 + np.abs(theta).max()):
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
        return _LowerSolution(V, lam, g, j_g, dg_dz0, sens[:n_v, :p], sens[n_v:, :p], sens[:n_v, p:], sens[n_v:, p:],
                              theta, z0, ia, K)

    def strict_minimum(self, sol: _LowerSolution) -> bool:
        """Second-order sufficient condition: ∇²_VV L positive definite on the null space of the
        gradients of the strongly active constraints (λ_i > 0), so V is a strict local minimiser
        of (P2-4), not only a KKT point."""
        n_v = self.n_v
        hess = sol.K[:n_v, :n_v]
        scale = max(np.abs(np.linalg.eigvalsh(hess)).max(), 1e-300)
        j_a = sol.K[n_v:, :n_v][sol.lam[sol.active] > 1e-7 * scale]
        if len(j_a):
            _, s, vt = np.linalg.svd(j_a)
            Z = vt[np.sum(s > 1e-10 * max(s.max(initial=0.0), 1.0)):].T
        else:
            Z = np.eye(n_v)
        if Z.shape[1] == 0:
            return True
        return bool(np.linalg.eigvalsh(Z.T @ hess @ Z).min() > 1e-8 * scale)

    def second_order(self, sol: _LowerSolution, s_V, s_lam, kappa) -> np.ndarray:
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
        hess = np.asarray(self._second(np.concatenate([sol.V, sol.z0, sol.theta, sol.lam, pi_V, weights])))
        W = np.zeros((n_v + n_x + p + self.n_g, p + n_x))
        W[:n_v, :p], W[:n_v, p:] = sol.dV_dtheta, sol.dV_dz0
        W[n_v:n_v + n_x, p:] = np.eye(n_x)
        W[n_v + n_x:n_v + n_x + p, :p] = np.eye(p)
        W[n_v + n_x + p + sol.active, :p], W[n_v + n_x + p + sol.active, p:] = sol.dlam_dtheta, sol.dlam_dz0
        return W.T @ hess @ W


_LOWER: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()
#: BLAS thread control: the matrices here are tiny, and threaded BLAS only adds contention
#: (10x slower fits on a loaded machine); fits run with one BLAS thread, restored afterwards
_BLAS = ThreadpoolController()


def _lower_level(spec: ProblemSpec) -> _LowerLevel:
    if spec not in _LOWER:
        _LOWER[spec] = _LowerLevel(spec)
    return _LOWER[spec]


# ------------------------------------------------------------------ the data of one fit
@dataclasses.dataclass
class _Data:
    U: np.ndarray    # (D, n_v) recorded inputs
    x0: np.ndarray   # (D, n_x) recorded initial states
    L_u: np.ndarray  # L_u^T L_u = Σ^{-1}
    L_0: np.ndarray | None  # L_0^T L_0 = Σ_0^{-1} (Method 3), else None
    cone: np.ndarray  # (q, p): admissible parameters form the cone cone @ theta >= 0

    @property
    def n_demos(self) -> int:
        return len(self.U)

    @property
    def estimate_x0(self) -> bool:
        return self.L_0 is not None

    @property
    def n_params(self) -> int:
        return self.cone.shape[1]

    def z0(self, y: np.ndarray) -> np.ndarray:
        return y[self.n_params:].reshape(self.x0.shape) if self.estimate_x0 else self.x0

    def tangent_basis(self, y: np.ndarray) -> np.ndarray:
        """Orthonormal basis (p, p - 1) of the tangent space theta^⊥ of the sphere at y.

        The last p - 1 columns of the Householder reflection that maps e_1 to ±theta/|theta|.
        """
        theta = y[: self.n_params] / np.linalg.norm(y[: self.n_params])
        v = theta.copy()
        v[0] += 1.0 if theta[0] >= 0 else -1.0
        return (np.eye(len(v)) - 2.0 * np.outer(v, v) / (v @ v))[:, 1:]

    def to_tangent(self, M: np.ndarray, basis: np.ndarray) -> np.ndarray:
        """A Jacobian M (., n_y) in the tangent coordinates (xi, z0) with d theta = basis @ xi."""
        return np.hstack([M[:, : self.n_params] @ basis, M[:, self.n_params:]])

    def retract(self, y: np.ndarray) -> np.ndarray:
        """Rescale the theta block to unit norm (V and the likelihood do not change)."""
        p = self.n_params
        return np.concatenate([y[:p] / np.linalg.norm(y[:p]), y[p:]])


# ------------------------------------------------- fixed-index-set subproblem (P2-7, P2-8)
@dataclasses.dataclass
class _Point:
    """The subproblem evaluated at y: residual, constraints (c >= 0) and their Jacobians."""

    y: np.ndarray
    sols: list[_LowerSolution]
    r: np.ndarray
    J: np.ndarray
    c: np.ndarray
    C: np.ndarray

    @property
    def phi(self) -> float:
        return 0.5 * float(self.r @ self.r)

    @property
    def violation(self) -> float:
        return float(np.maximum(-self.c, 0.0).sum())


@dataclasses.dataclass
class _Solved:
    """Outcome of one subproblem (P2-7 with idx fixed)."""

    rows: tuple[tuple[int, int], ...]  # active (demo, constraint) pairs
    status: str
    log_likelihood: float
    iterations: int
    point: _Point | None = None
    bound: float | None = None  # its bound (P2-10) when Algorithm P2-1 chose it

    @property
    def valid(self) -> bool:
        return self.status == OPTIMAL


class _Subproblem:
    """max log-likelihood over y = (θ[, z0]) s.t. KKT_{θ,idx}, by SQP (see the module docstring).

    θ lives on the unit sphere: V is invariant to the scale of θ, so the residual Jacobian
    has θ in its null space; steps are taken in the tangent space and every trial point is
    rescaled (:meth:`_Data.retract`).  Unlike a fixed parameter, this keeps maxima on the
    boundary of the cone (e.g. θ4 → 0) at a finite point.
    """

    def __init__(self, lower: _LowerLevel, data: _Data, active: np.ndarray, *, max_iter: int,
                 xtol: float, feas_tol: float):
        self.lower, self.data, self.active = lower, data, active
        self.max_iter, self.xtol, self.feas_tol = max_iter, xtol, feas_tol
        self.p = data.n_params
        self.n_y = self.p + (data.x0.size if data.estimate_x0 else 0)
        self._C_cone = np.hstack([data.cone, np.zeros((len(data.cone), self.n_y - self.p))])

    def evaluate(self, y: np.ndarray, warm: _Point | None) -> _Point | None:
        """Solve the lower level of every demonstration at y; None where that fails."""
        d_, lower, p, n_x = self.data, self.lower, self.p, self.lower.n_x
        theta, z0 = y[:p], d_.z0(y)
        rs, Js, cs, Cs, sols = [], [], [], [], []
        for d in range(d_.n_demos):
            if warm is None:
                V0, lam0 = d_.U[d], np.zeros(lower.n_g)
            else:
                V0, lam0 = warm.sols[d].V, warm.sols[d].lam
            sol = lower.solve(theta, z0[d], self.active[d], V0, lam0)
            if sol is None:
                return None
            sols.append(sol)
            dV = np.zeros((lower.n_v, self.n_y))
            dlam = np.zeros((len(sol.dlam_dtheta), self.n_y))
            dV[:, :p], dlam[:, :p] = sol.dV_dtheta, sol.dlam_dtheta
            rs.append(d_.L_u @ (sol.V - d_.U[d]))
            if d_.estimate_x0:
                cols = slice(p + d * n_x, p + (d + 1) * n_x)
                dV[:, cols], dlam[:, cols] = sol.dV_dz0, sol.dlam_dz0
            dg = sol.j_g @ dV
            if d_.estimate_x0:
                dg[:, cols] += sol.dg_dz0
                rz = np.zeros((n_x, self.n_y))
                rz[:, cols] = d_.L_0
                rs.append(d_.L_0 @ (z0[d] - d_.x0[d]))
            Js.append(d_.L_u @ dV)
            if d_.estimate_x0:
                Js.append(rz)
            inactive = ~self.active[d]
            cs += [-sol.g[inactive], sol.lam[self.active[d]]]
            Cs += [-dg[inactive], dlam]
        cs.append(d_.cone @ theta)  # admissible parameters (homogeneous, scale-invariant)
        Cs.append(self._C_cone)
        return _Point(y, sols, np.concatenate(rs), np.vstack(Js), np.concatenate(cs), np.vstack(Cs))

    def hessian(self, pt: _Point, nu: np.ndarray) -> np.ndarray:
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
        return H

    def _step(self, pt: _Point, H: np.ndarray, mu: float, active: np.ndarray, c: np.ndarray | None = None):
        """SQP step: min g^Tδ + ½δ^T(H + mu s I)δ s.t. c + Cδ >= 0, exactly, with g = J^T r.

        The θ part of the step is tangent to the sphere, δθ = Bξ with B an orthonormal basis
        of θ^⊥ (the radial direction does not change V).  If the Hessian is indefinite, s
        C_A^T C_A is added for the constraints A active at the last step (s = 1 + max diag H;
        it does not change the step while they stay active); if the matrix is still
        indefinite, the Gauss–Newton matrix J^T J is used instead.  ``c`` replaces the
        constraint values for a second-order correction.  Returns (δ, ν).
        """
        d_ = self.data
        B = d_.tangent_basis(pt.y)
        T = np.zeros((self.n_y, self.n_y - 1))
        T[:self.p, :self.p - 1], T[self.p:, self.p - 1:] = B, np.eye(self.n_y - self.p)
        H_t, g_t, C = T.T @ H @ T, T.T @ (pt.J.T @ pt.r), pt.C @ T
        n, q = len(g_t), len(pt.c)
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
            x, nu = solve_lsi(R, f, C, -c, triangular=True)
        except SolveError as exc:
            if exc.status != "infeasible":
                raise
            # restoration step: the linearisation is inconsistent; minimise its violation
            # ½||s||² + ½ max(mu, 1e-8) ||δ||² s.t. c + Cδ + s >= 0, s >= 0 (rows of unit norm)
            w = 1.0 / np.maximum(np.linalg.norm(C, axis=1), 1e-12)
            E_r = np.diag(np.r_[np.full(n, np.sqrt(max(mu, 1e-8))), np.ones(q)])
            G_r = np.block([[C * w[:, None], np.eye(q)], [np.zeros((q, n)), np.eye(q)]])
            x = solve_lsi(E_r, np.zeros(n + q), G_r, np.concatenate([-c * w, np.zeros(q)]), triangular=True)[0]
            return T @ x[:n], None
        return T @ x, nu

    def solve(self, pt: _Point, rows) -> _Solved:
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
        while it < self.max_iter:
            it += 1
            H = self.hessian(pt, nu)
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
        return _Solved(rows, status, -pt.phi if status in (OPTIMAL, ILL_POSED) else -np.inf, it, pt)

    def _stalled(self, history: list[float]) -> bool:
        """Infeasible for the last five accepted steps without halving the violation."""
        recent = history[-6:]
        return len(recent) == 6 and min(recent) > self.feas_tol and recent[-1] > 0.5 * recent[0]

    @staticmethod
    def _predicted(pt: _Point, H: np.ndarray, delta: np.ndarray, rho: float) -> float:
        """Decrease of the penalty predicted by the quadratic model."""
        lin_violation = np.maximum(-(pt.c + pt.C @ delta), 0.0).sum()
        model = float((pt.J.T @ pt.r) @ delta + 0.5 * delta @ H @ delta)
        return -model + rho * (pt.violation - lin_violation)


# ------------------------------------------ likelihood bounds (P2-9, P2-10): projections
class _BoxProjection:
    """Projection of U onto input bounds with some bounds held active.

    With a diagonal Σ it separates per input: the base projection clips U to the bounds, and
    holding bound i (variable j, value b) active lowers the log-likelihood by
    :math:`\\Delta_i = \\tfrac12 w_j[(U_j - b)^2 - (U_j - \\text{clip}(U_j))^2] \\ge 0`.
    Otherwise the free inputs solve a box QP.  For Method 3, z(0) = x(0) at the optimum.
    """

    def __init__(self, spec: ProblemSpec, data: _Data):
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


class _NLPProjection:
    """Projection onto general constraints (P2-9, P2-10) by CasADi/IPOPT, built once per spec.

    Decision variables V (Method 2) or (V, z0) (Method 3); held-active rows get ``lbg = 0``.
    Exact for convex constraint sets; a local maximum otherwise.
    """

    _CACHE: ClassVar[weakref.WeakKeyDictionary] = weakref.WeakKeyDictionary()

    def __init__(self, spec: ProblemSpec, data: _Data):
        self.data, self.n_g = data, spec.condensed.n_g
        per_spec = self._CACHE.setdefault(spec, {})
        if data.estimate_x0 not in per_spec:
            per_spec[data.estimate_x0] = self._build(spec, data.estimate_x0)
        self._solver = per_spec[data.estimate_x0]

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
        sol = self._solver(x0=guess, p=p, lbg=lbg, ubg=np.zeros(self.n_g))
        if not self._solver.stats()["success"]:
            return -np.inf
        return -float(sol["f"])


# ---------------------------------------------------------- Algorithm P2-1 and its variants
class _TooMany(Exception):
    """Algorithm P2-1 would examine more than ``max_candidates`` index sets."""


class _ActiveSetSearch:
    """Searches index sets for (P2-7): Algorithm P2-1, exhaustive enumeration, or a fixed set.

    Rows are (demo, constraint) pairs; the bound of a combination is the sum of its
    per-demonstration projection bounds, which are memoised.
    """

    def __init__(self, solve, projection, n_demos: int, n_g: int, *, tol: float, max_candidates: int):
        self._solve, self.projection = solve, projection
        self.rows = [(d, i) for d in range(n_demos) for i in range(n_g)]
        self.n_demos, self.n_g = n_demos, n_g
        self.tol, self.max_candidates = tol, max_candidates
        self.log: list[_Solved] = []
        self.info: dict[str, Any] = {}  # diagnostics of the search
        self.bounds_computed = 0
        self._memo: dict[tuple[int, tuple[int, ...]], float] = {}

    def solve(self, rows, bound: float | None = None) -> _Solved:
        active = np.zeros((self.n_demos, self.n_g), dtype=bool)
        for d, i in rows:
            active[d, i] = True
        result = dataclasses.replace(self._solve(active, tuple(rows)), bound=bound)
        self.log.append(result)
        return result

    def bound(self, rows) -> float:
        """Upper bound (P2-9, P2-10) of the log-likelihood with ``rows`` active."""
        total = 0.0
        for d in range(self.n_demos):
            key = (d, tuple(i for dd, i in rows if dd == d))
            if key not in self._memo:
                self._memo[key] = self.projection.bound(*key)
                self.bounds_computed += 1
            total += self._memo[key]
        return total

    def _extensions(self, combo: tuple, rows: list, start: int):
        """combo + (rows[k],) for k >= start, skipping conflicting constraints."""
        for k in range(start, len(rows)):
            d, i = rows[k]
            if not any(dd == d and self.projection.conflicts(i, j) for dd, j in combo):
                yield k, combo + (rows[k],)

    def best(self, status: str = OPTIMAL) -> _Solved | None:
        """The most likely solved subproblem with this status."""
        found = [r for r in self.log if r.status == status]
        return max(found, key=lambda r: r.log_likelihood) if found else None

    def algorithm_p2_1(self) -> None:
        """Lines 1–9 of Algorithm P2-1; raises _TooMany beyond ``max_candidates`` index sets.

        The candidates of (P2-10, P2-11) are generated lazily in decreasing order of their
        bounds: a combination is created when the combination without its last constraint
        is taken from the queue, which (Proposition 1) has an equal or higher bound.  Those
        with a bound not above the best likelihood so far are never needed (line 5).
        """
        p_hat = self.solve(()).log_likelihood                   # line 1, (P2-8): p^0
        singles = [(r, self.bound((r,))) for r in self.rows]    # line 2, (P2-9)
        kept = [(r, b) for r, b in singles if b > p_hat + self.tol]
        retained = [r for r, _ in kept]
        self.info.update(log_likelihood_unconstrained=float(p_hat), constraints_discarded=len(self.rows) - len(kept),
                         candidates=0)
        queue = [(-b, -1, (r,), k) for k, (r, b) in enumerate(kept)]
        heapq.heapify(queue)                                    # line 3, D of (P2-11), lazily
        while queue:                                            # line 4: p_hat = p^0
            neg_bound, _, combo, last = heapq.heappop(queue)
            if not -neg_bound > p_hat + self.tol:               # line 5: the rest is less likely
                break
            if self.info["candidates"] == self.max_candidates:
                raise _TooMany
            result = self.solve(combo, -neg_bound)              # line 6
            self.info["candidates"] += 1
            if result.valid and result.log_likelihood >= p_hat:  # lines 7–8
                p_hat = result.log_likelihood
            for k, child in self._extensions(combo, retained, last + 1):  # (P2-10)
                b = self.bound(child)
                if b > p_hat + self.tol:
                    heapq.heappush(queue, (-b, -len(child), child, k))

    def exhaustive(self) -> None:
        """Solve (P2-7) for idx = 0 and every combination with a feasible projection."""
        combos, stack = [], [((), 0)]
        while stack:  # depth first over all combinations; an infeasible projection ends a branch
            combo, start = stack.pop()
            for k, child in self._extensions(combo, self.rows, start):
                if np.isfinite(self.bound(child)):
                    combos.append(child)
                    if len(combos) > self.max_candidates:
                        raise ConfigError(f"exhaustive enumeration needs more than {self.max_candidates} index "
                                          "sets; raise max_candidates or use enumeration='algorithm'")
                    stack.append((child, k + 1))
        self.solve(())
        for combo in combos:
            self.solve(combo, self.bound(combo))
        self.info["candidates"] = len(combos)

    def fixed(self, rows) -> None:
        """The P2 addendum: (P2-7) with a fixed index set, besides what was solved already."""
        if not any(r.rows == () for r in self.log):
            self.solve(())
        if rows and not any(r.rows == tuple(rows) for r in self.log):
            self.solve(rows)


# ------------------------------------------------------------------------------ estimators
@dataclasses.dataclass
class KKTML(ParametrisedEstimator):
    """P2 Method 2 — maximum-likelihood θ with the KKT conditions (P2-6b), Algorithm P2-1.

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
        Relative singular-value threshold of the identifiability check.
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
    rank_tol: float = 1e-9

    def __post_init__(self):
        check(self.name, "positive", sigma_u=self.sigma_u, **({"sigma_x0": self.sigma_x0} if self.estimate_x0 else {}))
        check(self.name, "non-negative", xtol=self.xtol, feas_tol=self.feas_tol, rank_tol=self.rank_tol)
        check(self.name, "non-negative integer", max_candidates=self.max_candidates, max_iter=self.max_iter)
        check_choice(self.name, "enumeration", self.enumeration, ENUMERATIONS)

    # -- data and noise model ----------------------------------------------------------
    def _data(self, problem: ProblemSpec, demos) -> _Data:
        norm, names = problem.normalization, problem.param_names
        c = norm.coefficients(names)
        lower = problem.lower_bounds()
        # theta_j >= l_j on the normalisation c^T theta = v, made homogeneous: v theta_j - l_j c^T theta >= 0
        cone = [norm.value * np.eye(len(names))[j] - lower[j] * c for j in np.flatnonzero(np.isfinite(lower))]
        cone = np.array(cone + [c])
        cone /= np.linalg.norm(cone, axis=1, keepdims=True)
        n_u, T = problem.n_u, problem.horizon
        cov = self.sigma_u ** 2 * np.eye(n_u) if self.input_cov is None else self.input_cov
        L_u = _information_factor(cov, n_u, T, f"{self.name}: input_cov")
        L_0 = None
        if self.estimate_x0:
            cov0 = self.sigma_x0 ** 2 * np.eye(problem.n_x) if self.x0_cov is None else self.x0_cov
            L_0 = _information_factor(cov0, problem.n_x, 1, f"{self.name}: x0_cov")
        U = np.stack([u.reshape(-1) for _, u in demos])
        x0 = np.stack([x[0] for x, _ in demos])
        return _Data(U, x0, L_u, L_0, cone)

    def _starts(self, problem, demos, data: _Data, rng) -> tuple[list[np.ndarray], dict]:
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
                  if np.isfinite(t).all() and np.linalg.norm(t) > 0 and (data.cone @ t >= -1e-12).all()]
        return [data.retract(y) for y in starts], {"method": warm.method, "status": warm.status}

    # -- fit ---------------------------------------------------------------------------
    def _fit(self, problem, demos, rng) -> FittedResult:
        with _BLAS.limit(limits=1, user_api="blas"):
            return self._fit_single_threaded(problem, demos, rng)

    def _fit_single_threaded(self, problem, demos, rng) -> FittedResult:
        data = self._data(problem, demos)
        cp = problem.condensed
        starts, warm_info = self._starts(problem, demos, data, rng)
        lower = _lower_level(problem)

        def solve(active, rows):
            """(P2-7) for one index set from the most feasible start; the next if it fails or degenerates."""
            sub = _Subproblem(lower, data, active, max_iter=self.max_iter, xtol=self.xtol, feas_tol=self.feas_tol)
            points = [pt for pt in (sub.evaluate(y, None) for y in starts) if pt is not None]
            points.sort(key=lambda pt: (pt.violation, pt.phi))
            result = _Solved(rows, FAILED, -np.inf, 0)
            for pt in points:
                attempt = sub.solve(pt, rows)
                result = dataclasses.replace(attempt, iterations=attempt.iterations + result.iterations)
                if result.status in (OPTIMAL, INFEASIBLE):  # a verdict; otherwise try the next start
                    break
            return result

        projection = (_BoxProjection if "box-constraints" in problem.properties else _NLPProjection)(problem, data)
        scale = 0.5 * float(np.sum((data.U @ data.L_u.T) ** 2))
        if data.estimate_x0:
            scale += 0.5 * float(np.sum((data.x0 @ data.L_0.T) ** 2))
        search = _ActiveSetSearch(solve, projection, data.n_demos, cp.n_g, tol=1e-12 * (1.0 + scale),
                                  max_candidates=self.max_candidates)
        fallback = None
        if self.enumeration == "exhaustive":
            search.exhaustive()
        elif self.enumeration == "algorithm":
            try:
                search.algorithm_p2_1()
            except _TooMany:
                fallback = (f"the stopping rule did not end Algorithm P2-1 within {self.max_candidates} index "
                            "sets; the fixed index set of the P2 addendum (Method 1's rule) was added")
                search.fixed(self._method1_rows(cp, data))
        else:
            fallback = "enumeration='fixed': fixed index set of the P2 addendum (Method 1's rule)"
            search.fixed(self._method1_rows(cp, data))
        return self._result(problem, data, search, fallback, warm_info)

    @staticmethod
    def _log_entry(data: _Data, r: _Solved, names) -> dict[str, Any]:
        """One subproblem in the diagnostics; its solution (unit-norm θ, z0) where it has one."""
        entry = {"active": names(r.rows), "bound": r.bound, "status": r.status, "iterations": r.iterations,
                 "log_likelihood": float(r.log_likelihood) if np.isfinite(r.log_likelihood) else None}
        if np.isfinite(r.log_likelihood):
            entry["theta"] = r.point.y[: data.n_params].tolist()
            if data.estimate_x0:
                entry["z0"] = data.z0(r.point.y).tolist()
        return entry

    def _identifiable(self, data: _Data, pt: _Point) -> bool:
        """No admissible direction leaves the residual unchanged to first order.

        Directions are tangent to the sphere (the scale of θ is not identifiable by design)
        and keep the constraints that hold with equality at the solution.
        """
        B = data.tangent_basis(pt.y)
        J, C = data.to_tangent(pt.J, B), data.to_tangent(pt.C, B)
        tight = C[np.abs(pt.c) <= 10 * self.feas_tol]
        if len(tight):
            _, s_c, vt = np.linalg.svd(tight)
            free = vt[np.sum(s_c > 1e-9 * max(s_c.max(), 1.0)):].T
        else:
            free = np.eye(J.shape[1])
        if free.shape[1] == 0:
            return True
        s = np.linalg.svd(J @ free, compute_uv=False)
        return bool(s.min() > self.rank_tol * max(np.linalg.norm(J, 2), 1e-300))

    @staticmethod
    def _method1_rows(cp, data: _Data) -> tuple[tuple[int, int], ...]:
        """Constraints reached by the data, g_i(U, x(0)) >= 0 (the active-set rule of P2-6a)."""
        g = np.asarray(cp.g(data.U.T, data.x0.T)).reshape(cp.n_g, -1).T if cp.n_g else np.zeros((data.n_demos, 0))
        return tuple((d, int(i)) for d in range(data.n_demos) for i in np.flatnonzero(g[d] >= -1e-9))

    def _result(self, problem, data: _Data, search: _ActiveSetSearch, fallback, warm_info) -> FittedResult:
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
            status = FAILED if counts[FAILED] else INFEASIBLE
            diagnostics["error"] = f"no subproblem of {len(search.log)} solved: {counts}"
            return FittedResult(self.name, problem, {}, status, diagnostics=diagnostics)
        pt = best.point
        theta = pt.y[: data.n_params]
        c = problem.normalization.coefficients(problem.param_names)
        if c @ theta > 1e-9 * np.linalg.norm(c):
            theta = problem.normalization.apply(theta, problem.param_names)
        else:
            diagnostics["normalization"] = ("the estimate has c^T theta = 0 (a maximum on the boundary of "
                                            "the parameter cone); theta is reported with unit norm")
        params = {"theta": theta}
        if data.estimate_x0:
            params["z0"] = data.z0(pt.y).copy()
        # a failed subproblem leaves the optimum uncertain unless it got stuck at a feasible
        # point below it (e.g. approaching a θ at which the lower level degenerates)
        doubtful = [r for r in search.log if r.status == FAILED and not (
            r.point is not None and r.point.violation <= self.feas_tol and -r.point.phi < best.log_likelihood)]
        diagnostics["subproblems_doubtful"] = len(doubtful)
        status = INACCURATE if doubtful or fallback else OPTIMAL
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
