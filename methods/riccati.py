"""Inverse LQR from the Riccati equation, registered as ``riccati-convex`` (14) and ``riccati-ml`` (13).

Thesis chapter IV §3.4.  For :math:`x_{k+1} = Ax_k + Bu_k` without constraints and the
infinite-horizon objective :math:`\\sum_{k\\ge0} x_k^TQx_k + u_k^TRu_k`, the optimal policy is
:math:`u_k = Kx_k` with

.. math::

    (B^TPB + R)K + B^TPA = 0, \\qquad A^TPA - P + A^TPBK + Q = 0, \\qquad P \\succ 0 .

The family is read from the spec: linear dynamics give :math:`A, B`; stage features that are
pure quadratic forms :math:`\\phi_i(x, u) = x^TQ_ix + u^TR_iu` give
:math:`Q_\\theta = \\sum_i\\theta_iQ_i`, :math:`R_\\theta = \\sum_i\\theta_iR_i`; the scale is fixed
by the spec's normalisation :math:`c^T\\theta = v` (trace(R) = 1 for ``LQR-v0``).  Neither
method needs segmented trajectories: every recorded pair :math:`(x_k, u_k)` is a sample.

**riccati-convex** ([P5]; noisy optimality condition).  First the least-squares gain
:math:`K = \\arg\\min_{\\tilde K}\\sum_k\\|u_k - \\tilde Kx_k\\|^2` (a weighting
:math:`\\Sigma_u` does not change the unconstrained minimiser, so none is offered), then the
semidefinite program

.. math::

    \\min_{\\theta, P} \\; \\|\\operatorname{vec}\\Lambda_1\\|^2/\\sigma_1^2
        + \\|\\operatorname{vec}\\Lambda_2\\|^2/\\sigma_2^2                              \\tag{14a}

.. math::

    \\Lambda_1 = (B^TPB + R_\\theta)K + B^TPA, \\quad
    \\Lambda_2 = A^TPA - P + A^TPBK + Q_\\theta,                                  \\tag{14b, 14c}

.. math::

    P \\succeq \\epsilon_P I, \\; Q_\\theta \\succeq \\epsilon_Q I, \\; R_\\theta \\succeq \\epsilon_R I,
    \\; \\theta \\ge \\theta_{lower}, \\; c^T\\theta = v                                \\tag{14d}

(cvxpy + Clarabel, built once per spec with :math:`K` as a Parameter; the objective is the
norm of the stacked residuals, which has the same minimiser and is accurate to the solver's
tolerance instead of its square root).  **Polishing:** (14) without (14d) is a linear
least-squares problem; if none of the cone constraints is active at the SDP solution, that
problem is solved exactly and its solution replaces the SDP's when it satisfies (14d), so
noise-free data give the true parameters to machine precision.  **Failure mode:** if the
residual map does not determine :math:`\\theta` (its null space moves :math:`\\theta`, e.g. a
full Q with a single input), the status is ``"ill_posed"``.

**riccati-ml** ([57]; noisy control inputs).  The nonconvex problem

.. math::

    \\min_{\\theta} \\sum_k \\|u_k - K_\\theta x_k\\|^2_{\\Sigma^{-1}}, \\quad K_\\theta \\text{ the
    Riccati gain of } (Q_\\theta, R_\\theta),                                         \\tag{13}

with (13b–d) enforced by computing :math:`P_\\theta, K_\\theta` from the discrete algebraic
Riccati equation.  It is solved by projected Gauss–Newton ascent
(:mod:`methods.projected_newton`) on the normalised parameters with the exact Jacobian of
:math:`K_\\theta`: differentiating the Riccati equation gives the Stein equation
:math:`dP = A_{cl}^T\\,dP\\,A_{cl} + dQ + K^T dR\\,K` (:math:`A_{cl} = A + BK`) and
:math:`dK = -(R + B^TPB)^{-1}(dR\\,K + B^T dP\\,A_{cl})`.  Trial points where
:math:`Q_\\theta \\not\\succeq \\epsilon_Q I`, :math:`R_\\theta \\not\\succeq \\epsilon_R I` or the
Riccati equation has no stabilising solution are rejected.  It starts from the
``riccati-convex`` estimate (``init="convex"``) or from a seeded random admissible point.

Both results plan with the learned policy: ``plan(x0)`` rolls out :math:`u = \\hat Kx` for the
spec's horizon (the infinite-horizon optimum, as the expert of ``LQR-v0``), and ``policy``
is the linear feedback as a Gymnasium/SB3-style policy.
"""

from __future__ import annotations

import dataclasses
import functools
from typing import ClassVar

import casadi as ca
import cvxpy as cp
import numpy as np
import scipy.linalg

from ioc_envs import ConfigError, ProblemSpec, SolveError, UnsupportedProblemError
from ioc_envs.envs.lqr import lqr_gain
from methods.admissible import parameter_constraints
from methods.base import FAILED, ILL_POSED, INACCURATE, OPTIMAL, FittedResult
from methods.normalised import normalised_parametrisation
from methods.normalised import NormalisedEstimator
from methods.numerics import RANK_RTOL, null_space, numerical_rank, shared_null_directions
from methods.projected_newton import maximise
from methods.rollout import policy_rollout
from methods.validation import check, check_choice

__all__ = ["LQModel", "lq_model", "LinearPolicy", "LinearFeedbackResult", "RiccatiConvex", "RiccatiML"]


# ---------------------------------------------------------------------------- the LQ family
@dataclasses.dataclass(frozen=True)
class LQModel:
    """Matrices of an unconstrained LQ spec: dynamics and the basis of :math:`Q_\\theta, R_\\theta`.

    Attributes
    ----------
    A : ndarray, shape (n_x, n_x)
    B : ndarray, shape (n_x, n_u)
    Q_basis : ndarray, shape (p, n_x, n_x)
    R_basis : ndarray, shape (p, n_u, n_u)
    """

    A: np.ndarray
    B: np.ndarray
    Q_basis: np.ndarray
    R_basis: np.ndarray

    def weights(self, theta: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """:math:`(Q_\\theta, R_\\theta)`."""
        return np.tensordot(theta, self.Q_basis, 1), np.tensordot(theta, self.R_basis, 1)


@functools.lru_cache(maxsize=32)
def lq_model(problem: ProblemSpec) -> LQModel:
    """Extract :math:`A, B, Q_i, R_i` from a spec (exact CasADi derivatives, checked at random points).

    Raises
    ------
    UnsupportedProblemError
        Constraints, a terminal cost, affine terms, state-input cross terms, or stage features
        that are not quadratic forms.
    """
    n_x, n_u = problem.n_x, problem.n_u
    if problem.condensed.n_g:
        raise UnsupportedProblemError(f"{problem.name} has constraints; the Riccati methods need an unconstrained problem")
    if problem.stage_features is None or problem.terminal_features is not None:
        raise UnsupportedProblemError(f"{problem.name}: the Riccati methods need stage features and no terminal cost")
    x, u = ca.SX.sym("x", n_x), ca.SX.sym("u", n_u)
    w = ca.vertcat(x, u)
    f = problem.condensed.step(x, u)
    phi = problem.stage_features(x, u)
    phi = ca.vertcat(*phi) if isinstance(phi, (list, tuple)) else ca.SX(phi)
    fns = ca.Function("lq", [w], [f, ca.jacobian(f, w), phi, ca.jacobian(phi, w),
                                  ca.vertcat(*[ca.hessian(phi[i], w)[0] for i in range(problem.n_params)])])
    f0, AB, phi0, dphi0, hess = (np.asarray(a) for a in fns(np.zeros(n_x + n_u)))
    M = 0.5 * hess.reshape(problem.n_params, n_x + n_u, n_x + n_u)
    rng = np.random.default_rng(0)
    for point in rng.standard_normal((3, n_x + n_u)):
        f_p, _, phi_p, _, _ = (np.asarray(a).ravel() for a in fns(point))
        exact = (np.allclose(f_p, AB @ point, rtol=1e-9, atol=1e-9)
                 and np.allclose(phi_p, np.einsum("i,pij,j->p", point, M, point), rtol=1e-9, atol=1e-9))
        if not exact:
            raise UnsupportedProblemError(f"{problem.name}: dynamics must be linear and stage features quadratic "
                                          "forms x'Q_i x + u'R_i u without affine terms")
    if np.abs(f0).max() > 0 or np.abs(phi0).max() > 0 or np.abs(dphi0).max() > 0:
        raise UnsupportedProblemError(f"{problem.name}: affine terms in the dynamics or features are not supported")
    if np.abs(M[:, :n_x, n_x:]).max() > 1e-12:
        raise UnsupportedProblemError(f"{problem.name}: state-input cross terms are not supported by (13), (14)")
    return LQModel(AB[:, :n_x], AB[:, n_x:], M[:, :n_x, :n_x], M[:, n_x:, n_x:])


# ---------------------------------------------------------------------------- results
class LinearPolicy:
    """The feedback :math:`u = Kx` with the ``predict`` signature of SB3 policies.

    Parameters
    ----------
    gain : ndarray, shape (n_u, n_x)
        Applied to the first ``n_x`` entries of an observation.
    """

    def __init__(self, gain: np.ndarray):
        self.gain = np.asarray(gain, dtype=float)

    def predict(self, observation, state=None, episode_start=None, deterministic: bool = True):
        obs = np.asarray(observation, dtype=float)
        x = obs[..., : self.gain.shape[1]]
        return x @ self.gain.T, state


@dataclasses.dataclass
class LinearFeedbackResult(FittedResult):
    """Result of an infinite-horizon LQ method: plans by rolling out :math:`u = \\hat Kx`."""

    def plan(self, x0) -> np.ndarray:
        if not self.ok:
            raise SolveError(f"{self.method} fit has status {self.status!r}; no plan", self.status)
        return policy_rollout(self.problem, self.policy, x0)[1]


def _transitions(demos) -> tuple[np.ndarray, np.ndarray]:
    """All recorded pairs: states (N, n_x) and inputs (N, n_u)."""
    return np.vstack([x[: len(u)] for x, u in demos]), np.vstack([u for _, u in demos])


def _result(method, problem, model: LQModel, theta: np.ndarray, status: str, diagnostics: dict) -> FittedResult:
    """Fitted result with theta, Q, R and the Riccati P, K of the learned weights."""
    Q, R = model.weights(theta)
    try:
        K, P = lqr_gain(model.A, model.B, Q, R)
    except SolveError as exc:
        diagnostics["error"] = f"learned weights have no stabilising LQR solution: {exc}"
        return LinearFeedbackResult(method, problem, {}, FAILED, diagnostics=diagnostics)
    return LinearFeedbackResult(method, problem, {"theta": theta, "Q": Q, "R": R, "P": P, "K": K}, status,
                                diagnostics=diagnostics, policy=LinearPolicy(K))


class _RiccatiEstimator(NormalisedEstimator):
    """Common support declaration of the Riccati methods."""

    requires: ClassVar[frozenset[str]] = frozenset({"linear-dynamics", "quadratic-cost", "stage-cost"})
    exact_horizon: ClassVar[bool] = False

    @classmethod
    def check_problem(cls, problem: ProblemSpec) -> None:
        lq_model(problem)

    @staticmethod
    def _gain(problem, demos) -> tuple[np.ndarray, np.ndarray, np.ndarray | None]:
        """States, inputs and the least-squares gain :math:`\\arg\\min_K \\sum_k\\|u_k - Kx_k\\|^2`
        (None if the states do not span the state space)."""
        X, U = _transitions(demos)
        if numerical_rank(X) < problem.n_x:
            return X, U, None
        return X, U, np.linalg.lstsq(X, U, rcond=None)[0].T


# ---------------------------------------------------------------------------- (14)
def _sym_basis(n: int) -> np.ndarray:
    """Basis (n(n+1)/2, n, n) of symmetric matrices."""
    out = []
    for i in range(n):
        for j in range(i, n):
            E = np.zeros((n, n))
            E[i, j] = E[j, i] = 1.0
            out.append(E)
    return np.array(out)


def _residuals(model: LQModel, K: np.ndarray, P: np.ndarray, theta: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """:math:`\\Lambda_1, \\Lambda_2` of (14b, 14c)."""
    A, B = model.A, model.B
    Q, R = model.weights(theta)
    return (B.T @ P @ B + R) @ K + B.T @ P @ A, A.T @ P @ A - P + A.T @ P @ B @ K + Q


@functools.lru_cache(maxsize=16)
def _riccati_sdp(problem: ProblemSpec, eps_p: float, eps_q: float, eps_r: float, sigma1: float, sigma2: float):
    """The SDP (14) of one spec, with the gain K as a Parameter."""
    model = lq_model(problem)
    A, B = model.A, model.B
    n_x, n_u, p = problem.n_x, problem.n_u, problem.n_params
    theta, P = cp.Variable(p), cp.Variable((n_x, n_x), symmetric=True)
    K = cp.Parameter((n_u, n_x), name="K")
    Q = sum(theta[i] * model.Q_basis[i] for i in range(p))
    R = sum(theta[i] * model.R_basis[i] for i in range(p))
    lam1 = (B.T @ P @ B + R) @ K + B.T @ P @ A                                  # (14b)
    lam2 = A.T @ P @ A - P + A.T @ P @ B @ K + Q                                # (14c)
    objective = cp.norm(cp.hstack([cp.vec(lam1, order="F") / sigma1, cp.vec(lam2, order="F") / sigma2]), 2)
    cons = [P >> eps_p * np.eye(n_x), Q >> eps_q * np.eye(n_x), R >> eps_r * np.eye(n_u),     # (14d)
            *parameter_constraints(problem, theta)]
    return cp.Problem(cp.Minimize(objective), cons), theta, P, K


@dataclasses.dataclass
class RiccatiConvex(_RiccatiEstimator):
    """Convex inverse LQR (14): least-squares gain, then an SDP on the Riccati residuals.

    Parameters
    ----------
    eps_p, eps_q, eps_r : float
        :math:`\\epsilon_P, \\epsilon_Q, \\epsilon_R` of (14d) (in the units of the normalisation).
    sigma1, sigma2 : float
        Standard deviations of the residual noise :math:`\\Lambda_1, \\Lambda_2` (:math:`\\Sigma_i = \\sigma_i^2 I`).
    rank_tol : float
        Relative singular-value threshold of the identifiability check (the rank rule of
        :mod:`methods.numerics`).
    """

    name: ClassVar[str] = "riccati-convex"
    eps_p: float = 1e-6
    eps_q: float = 0.0
    eps_r: float = 1e-6
    sigma1: float = 1.0
    sigma2: float = 1.0
    rank_tol: float = RANK_RTOL

    def __post_init__(self):
        check(self.name, "non-negative", eps_p=self.eps_p, eps_q=self.eps_q, eps_r=self.eps_r, rank_tol=self.rank_tol)
        check(self.name, "positive", sigma1=self.sigma1, sigma2=self.sigma2)

    def _fit(self, problem, demos, rng) -> FittedResult:
        model = lq_model(problem)
        X, U, K = self._gain(problem, demos)
        if K is None:
            return LinearFeedbackResult(self.name, problem, {}, ILL_POSED, diagnostics={
                "error": "the recorded states do not span the state space: the gain is not determined"})
        diagnostics = {"gain_residual": float(np.linalg.norm(U - X @ K.T))}
        theta, status = self.solve(problem, K, diagnostics)
        if theta is None:
            return LinearFeedbackResult(self.name, problem, {}, status, diagnostics=diagnostics)
        return _result(self.name, problem, model, theta, status, diagnostics)

    def solve(self, problem: ProblemSpec, K: np.ndarray, diagnostics: dict) -> tuple[np.ndarray | None, str]:
        """Solve (14) for a given gain; returns ``(theta, status)`` and fills ``diagnostics``."""
        model = lq_model(problem)
        program, theta_var, P_var, K_par = _riccati_sdp(problem, float(self.eps_p), float(self.eps_q),
                                                        float(self.eps_r), float(self.sigma1), float(self.sigma2))
        K_par.value = K
        try:
            # no warm start: the program is cached per spec, and Clarabel would update the solver of
            # the previous fit (its scaling) instead of starting afresh, so fits would depend on each other
            program.solve(solver=cp.CLARABEL, warm_start=False)
        except cp.error.SolverError as exc:
            diagnostics["error"] = f"Clarabel failed on (14): {exc}"
            return None, FAILED
        diagnostics["sdp_status"] = program.status
        if program.status not in (cp.OPTIMAL, cp.OPTIMAL_INACCURATE) or theta_var.value is None:
            diagnostics["error"] = f"SDP (14) status {program.status}"
            return None, program.status if program.status == "infeasible" else FAILED
        theta, P = problem.project_params(theta_var.value), np.asarray(P_var.value)   # solver round-off
        M, c = self._linear_map(problem, model, K)
        null = null_space(c[None, :])  # directions with c^T theta = 0
        polished = self._polish(problem, model, M, c, null)
        diagnostics["polished"] = polished is not None and self._cone_active(problem, model, theta, P) is False
        if diagnostics["polished"]:
            theta, P = polished
        lam1, lam2 = _residuals(model, K, P, theta)
        diagnostics.update({"residual_1": float(np.linalg.norm(lam1)), "residual_2": float(np.linalg.norm(lam2))})
        if not self._identifiable(problem, M, c):
            return theta, ILL_POSED
        return theta, OPTIMAL if program.status == cp.OPTIMAL else INACCURATE

    # -- the linear least-squares problem behind (14) ------------------------------------
    def _linear_map(self, problem, model, K) -> tuple[np.ndarray, np.ndarray]:
        """Matrix of (vech P, theta) -> weighted (vec Lambda_1, vec Lambda_2), and the normalisation row."""
        cols = []
        basis = _sym_basis(problem.n_x)
        zero_p, zero_t = np.zeros((problem.n_x, problem.n_x)), np.zeros(problem.n_params)
        for E in basis:
            cols.append(self._weighted(*_residuals(model, K, E, zero_t)))
        for e in np.eye(problem.n_params):
            cols.append(self._weighted(*_residuals(model, K, zero_p, e)))
        c = problem.normalization.coefficients(problem.param_names)
        return np.array(cols).T, np.r_[np.zeros(len(basis)), c]

    def _weighted(self, lam1, lam2) -> np.ndarray:
        return np.r_[lam1.ravel(order="F") / self.sigma1, lam2.ravel(order="F") / self.sigma2]

    def _polish(self, problem, model, M, c, null):
        """Exact minimiser of (14a) under (14b, 14c) and the normalisation only, if it satisfies (14d).

        ``M, c`` are :meth:`_linear_map` of the gain, ``null`` a basis of the null space of ``c``.
        """
        z0 = c * problem.normalization.value / (c @ c)
        z = z0 + null @ np.linalg.lstsq(M @ null, -M @ z0, rcond=None)[0]
        n_sym = len(c) - problem.n_params
        P = np.tensordot(z[:n_sym], _sym_basis(problem.n_x), 1)
        theta = z[n_sym:]
        return None if self._cone_active(problem, model, theta, P) is not False else (theta, P)

    def _cone_active(self, problem, model, theta, P) -> bool:
        """Whether any constraint of (14d) or of the spec's PSD blocks is active or violated (with a
        small margin)."""
        Q, R = model.weights(theta)
        margin = 1e-7 * (1.0 + np.abs(theta).max())
        lower = problem.lower_bounds()
        blocks = [np.linalg.eigvalsh(M).min() for M in problem.psd_matrices(theta).values()]
        return bool(np.linalg.eigvalsh(P).min() <= self.eps_p + margin
                    or np.linalg.eigvalsh(Q).min() <= self.eps_q + margin
                    or np.linalg.eigvalsh(R).min() <= self.eps_r + margin
                    or min(blocks, default=np.inf) <= margin
                    or (theta[np.isfinite(lower)] < lower[np.isfinite(lower)]).any())

    def _identifiable(self, problem, M, c) -> bool:
        """No direction of theta with c^T theta = 0 is compensated by a change of P: the
        residual map determines theta (:func:`methods.numerics.shared_null_directions`)."""
        n_sym = len(c) - problem.n_params
        in_theta = null_space(c[None, n_sym:])           # theta directions along the normalisation
        directions, _ = shared_null_directions([(M[:, n_sym:] @ in_theta, M[:, :n_sym])], rtol=self.rank_tol)
        return directions.shape[1] == 0


# ---------------------------------------------------------------------------- (13)
@dataclasses.dataclass
class RiccatiML(_RiccatiEstimator):
    """Maximum-likelihood inverse LQR (13): input residuals of the Riccati gain, nonconvex.

    Parameters
    ----------
    input_std : tuple of float, optional
        Per-input standard deviations of :math:`\\Sigma = \\text{diag}(\\sigma^2)`; default
        identity (a common scale does not change the estimate).
    init : {"convex", "random"}
        Start at the ``riccati-convex`` estimate or at a seeded random admissible point.
    eps_p, eps_q, eps_r : float
        :math:`\\epsilon_P, \\epsilon_Q, \\epsilon_R` of (13d).
    tol : float
        Newton-decrement tolerance.
    max_iter : int
        Gauss–Newton iterations.
    """

    name: ClassVar[str] = "riccati-ml"
    input_std: tuple[float, ...] | None = None
    init: str = "convex"
    eps_p: float = 1e-6
    eps_q: float = 0.0
    eps_r: float = 1e-6
    tol: float = 1e-14
    max_iter: int = 100

    def __post_init__(self):
        check_choice(self.name, "init", self.init, ("convex", "random"))
        check(self.name, "non-negative", eps_p=self.eps_p, eps_q=self.eps_q, eps_r=self.eps_r, tol=self.tol)
        check(self.name, "positive integer", max_iter=self.max_iter)
        if self.input_std is not None:
            std = np.asarray(self.input_std, dtype=float).ravel() if np.ndim(self.input_std) else None
            if std is None or not (np.isfinite(std).all() and (std > 0).all()):
                raise ConfigError(f"{self.name}: input_std must be positive numbers, got {self.input_std!r}")

    def _fit(self, problem, demos, rng) -> FittedResult:
        model = lq_model(problem)
        theta0, E, j = normalised_parametrisation(problem, allow_bounded=True)
        lower = np.delete(problem.lower_bounds(), j)   # the bound of theta_j is in the objective's domain
        X, U, K_ls = self._gain(problem, demos)
        if K_ls is None:
            return LinearFeedbackResult(self.name, problem, {}, ILL_POSED, diagnostics={
                "error": "the recorded states do not span the state space: the gain is not determined"})
        std = np.ones(problem.n_u) if self.input_std is None else np.asarray(self.input_std, dtype=float).ravel()
        if std.shape != (problem.n_u,):
            raise ConfigError(f"{self.name}: input_std needs {problem.n_u} entries, got {self.input_std!r}")
        diagnostics = {}
        start = self._start(problem, K_ls, j, lower, rng, diagnostics)
        objective = functools.partial(self._objective, problem, model, X, U / std, std, theta0, E)
        result = maximise(objective, start, lower, np.full(len(lower), np.inf), tol=self.tol, max_iter=self.max_iter)
        if result is None:
            diagnostics["error"] = "the starting point has no stabilising Riccati solution"
            return LinearFeedbackResult(self.name, problem, {}, FAILED, diagnostics=diagnostics)
        diagnostics.update({"iterations": result.iterations, "rejected_steps": result.rejected,
                            "input_residual": float(np.sqrt(-2 * result.value)),
                            "gain_residual_least_squares": float(np.linalg.norm(U - X @ K_ls.T))})
        return _result(self.name, problem, model, theta0 + E @ result.y,
                       OPTIMAL if result.converged else INACCURATE, diagnostics)

    def _start(self, problem, K_ls, j, lower, rng, diagnostics) -> np.ndarray:
        """Free parameters eta of the starting point (the convex estimate, or random)."""
        if self.init == "convex":
            convex = RiccatiConvex(eps_p=self.eps_p, eps_q=self.eps_q, eps_r=self.eps_r)
            theta, status = convex.solve(problem, K_ls, {})
            diagnostics["init_status"] = status
            if theta is not None:
                return np.maximum(np.delete(theta, j), lower)
        return np.where(np.isfinite(lower), lower + rng.uniform(0.5, 1.5, len(lower)), 0.0)

    def _objective(self, problem, model, X, U_scaled, std, theta0, E, eta):
        """-1/2 ||residual||^2 with its gradient and Gauss–Newton Hessian in eta; None outside (13d)
        or outside the spec's admissible set (lower bounds, PSD blocks)."""
        theta = theta0 + E @ eta
        Q, R = model.weights(theta)
        if (problem.inadmissibility(theta, tol=0.0) is not None or np.linalg.eigvalsh(Q).min() < self.eps_q
                or np.linalg.eigvalsh(R).min() < self.eps_r):
            return None
        try:
            K, P = lqr_gain(model.A, model.B, Q, R)
        except SolveError:
            return None
        if np.linalg.eigvalsh(P).min() < self.eps_p:
            return None
        A_cl = model.A + model.B @ K
        G = R + model.B.T @ P @ model.B
        jac = []
        for dtheta in E.T:  # directional derivatives of K along each free parameter
            dQ, dR = model.weights(dtheta)
            dP = scipy.linalg.solve_discrete_lyapunov(A_cl.T, dQ + K.T @ dR @ K)
            dK = -np.linalg.solve(G, dR @ K + model.B.T @ dP @ A_cl)
            jac.append(-((X @ dK.T) / std).ravel())
        J = np.array(jac).T
        r = (U_scaled - (X @ K.T) / std).ravel()
        return -0.5 * float(r @ r), -J.T @ r, -J.T @ J
