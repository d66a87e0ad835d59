"""Finite-horizon maximum-likelihood IOC (P1 §3.1, [18]), registered as ``ml-finite-horizon``.

Math
----
Probabilistic IOC [18] models a segment as a noisy optimum of the *finite-horizon* problem
over the segment, :math:`p(U \\mid \\theta) \\propto \\exp(-J_\\theta(U))` with
:math:`J_\\theta(U) = \\sum_{i=0}^{e-1}\\theta^T\\phi(F_i(U, x(k)), u_i)` (+ the spec's terminal
cost) and a free end state.  A second-order (Laplace) expansion of :math:`J_\\theta` around the
data gives the log-likelihood

.. math::

    \\log p(U^m \\mid \\theta) \\approx -\\tfrac12\\, g^T H^{-1} g + \\tfrac12 \\log\\det H
        - \\tfrac{n_v}{2}\\log 2\\pi, \\qquad
    g = \\nabla_U J_\\theta(U^m) = G\\theta, \\quad H = \\nabla^2_U J_\\theta(U^m) = \\textstyle\\sum_k \\theta_k H_k ,

both linear in θ — the Laplace log-likelihood (9) of ``maxent-local``, evaluated with its
exact gradient by :func:`methods.laplace.laplace_log_likelihood`.

The likelihood is non-convex in θ (P1 §3.1); it is maximised by projected gradient ascent
(Armijo backtracking along the projection arc, the step doubled after each accepted one) on
the normalised parameters :math:`\\eta`
(:math:`\\theta = \\theta_0 + E\\eta`, the spec's normalisation), projecting onto the lower
bounds (clipping) and the PSD blocks (eigenvalue clipping) and keeping :math:`H \\succ 0`.
The start is the all-ones parameter vector, projected and shrunk towards the normalisation
point until :math:`H \\succ 0`.  (Projected Newton, :mod:`methods.projected_newton`, needs a
box; the PSD blocks are not one, and on the pendulum the maximum lies on their boundary.)

:math:`G` comes from the costate recursion of :mod:`ioc_envs.core.stages`, and :math:`H_k` from the
second-order adjoint

.. math::

    H_k = \\sum_i Z_i^T\\Big(\\nabla^2 h_k + \\sum_m D_{km} s_{im}\\nabla^2 c_m
        + \\sum_a p^{(k)}_{i+1,a}\\nabla^2 f_a\\Big) Z_i
        + S_e^T\\nabla^2\\phi_{T,k}S_e, \\qquad Z_i = \\partial(x_i, u_i)/\\partial U ,

with the costates :math:`p^{(k)}` of feature k; it is exact and costs :math:`O(e^3)`, so
segments are limited to ``max_steps``.  Inputs on the spec's input bounds and at kinks of
input-only absolute values (e.g. :math:`u_i = 0` under :math:`r|u|`) are not stationary
points; they are held fixed and the likelihood is that of the free inputs.  Active state or
general constraints and kinks in state-dependent absolute values are not supported.

A spec whose cost couples steps is fitted on its stage form (:class:`ioc_envs.StageForm`,
lifted state and data, same θ): the lifted :math:`J_\\theta(U)` is the original objective,
so G and H are those of the original problem.  The likelihood has no temperature: on
noise-free data (g = 0 at the truth) it grows with the scale of θ, so with one parameter
fixed by the normalisation the others become large (about 10^2-10^5 on noise-free
``ConstrainedLQ-v0`` demonstrations, with scale-invariant parameter errors of 0.3-0.7).
"""

from __future__ import annotations

import dataclasses
from typing import ClassVar

import numpy as np

from ioc_envs import DataError, ProblemSpec, UnsupportedProblemError
from ioc_envs.core.stages import StageTerms, bound_values, condense, find_kinks, sign_at, stage_functions
from methods.base import INACCURATE, OPTIMAL, FittedResult
from methods.normalised import normalised_parametrisation
from methods.laplace import laplace_factors, laplace_log_likelihood
from methods.normalised import NormalisedEstimator
from methods.shortest_path import learned_params
from methods.validation import check

__all__ = ["MLFiniteHorizon", "laplace_terms"]


def laplace_terms(problem: ProblemSpec, states: np.ndarray, inputs: np.ndarray, kink_tol: float = 1e-9,
                  terms: StageTerms | None = None):
    """Gradient map G and per-parameter Hessians H_k of the finite-horizon cost at the data.

    ``terms`` are the stage terms at the data if already evaluated
    (``stage_functions(problem).evaluate(states, inputs)``).

    Returns
    -------
    G : ndarray, shape (e * n_u, p)
        :math:`\\nabla_U J_\\theta = G\\theta`.
    H : ndarray, shape (p, e * n_u, e * n_u)
        :math:`\\nabla^2_U J_\\theta = \\sum_k \\theta_k H_k`.
    kinks : ndarray of bool, shape (e, n_k)
    """
    stages = stage_functions(problem)
    t = stages.evaluate(states, inputs) if terms is None else terms
    e, n, m, p = len(inputs), problem.n_x, problem.n_u, problem.n_params
    kinks, _ = find_kinks(t.c, states, inputs, kink_tol)
    fx, fu = t.feature_gradients(kinks)
    x_end = states[e]
    G, P = condense(t.A, t.B, fx.transpose(0, 2, 1), fu.transpose(0, 2, 1), stages.terminal_gradient(x_end).T,
                    costates=True)
    n_v = e * m
    S = np.zeros((e + 1, n, n_v))                       # S_i = dx_i / dU
    for i in range(e):
        S[i + 1] = t.A[i] @ S[i]
        S[i + 1][:, i * m:(i + 1) * m] += t.B[i]
    Z = np.zeros((e, n + m, n_v))
    Z[:, :n] = S[:e]
    Z[np.arange(e)[:, None], n + np.arange(m)[None, :], (np.arange(e)[:, None] * m + np.arange(m)[None, :])] = 1.0
    hh, hf, hc = stages.hessians(states, inputs)
    s = sign_at(t.c, kinks)
    W = hh.transpose(1, 0, 2, 3) + np.einsum("km,im,imab->kiab", t.D, s, hc) \
        + np.einsum("iak,iabc->kibc", P[1:e + 1], hf)     # (p, e, n+m, n+m)
    flat = Z.reshape(e * (n + m), n_v)
    H = np.empty((p, n_v, n_v))
    HT = stages.terminal_hessians(x_end)
    for k in range(p):
        H[k] = flat.T @ np.einsum("iab,ibv->iav", W[k], Z).reshape(e * (n + m), n_v)
        H[k] += S[e].T @ HT[k] @ S[e]
        H[k] = 0.5 * (H[k] + H[k].T)
    return G, H, kinks


@dataclasses.dataclass
class MLFiniteHorizon(NormalisedEstimator):
    """Finite-horizon maximum likelihood (Laplace approximation) by projected gradient ascent.

    Parameters
    ----------
    step_size : float
        Initial step of the line search (halved on rejection, doubled on acceptance).
    max_iter : int
        Iteration cap; the status is ``"optimal_inaccurate"`` if it is reached.
    tol : float
        Stop when the gradient mapping (projected step over step length, max norm) is below
        ``tol * (1 + |log-likelihood|)``.
    active_tol, kink_tol : float
        Inputs within ``active_tol`` of an input bound, or with a kink argument below
        ``kink_tol``, are held fixed.
    max_steps : int
        Longest admissible segment (the Hessians cost O(e^3)).
    """

    name: ClassVar[str] = "ml-finite-horizon"
    requires: ClassVar[frozenset[str]] = frozenset({"stage-cost"})
    uses_stage_form: ClassVar[bool] = True
    exact_horizon: ClassVar[bool] = False

    step_size: float = 1.0
    max_iter: int = 5000
    tol: float = 1e-7
    active_tol: float = 1e-9
    kink_tol: float = 1e-9
    max_steps: int = 2000

    def __post_init__(self):
        check(self.name, "positive", step_size=self.step_size, tol=self.tol)
        check(self.name, "non-negative", active_tol=self.active_tol, kink_tol=self.kink_tol)
        check(self.name, "positive integer", max_iter=self.max_iter, max_steps=self.max_steps)

    @classmethod
    def unsupported_reason(cls, problem: ProblemSpec) -> str | None:
        reason = super().unsupported_reason(problem)      # stage form, normalisation
        if reason is None:
            _, _, j = normalised_parametrisation(problem)
            if any(problem.param_names[j] in {v for row in matrix for v in row} for _, matrix in problem.psd_blocks):
                reason = (f"{cls.name} projects PSD blocks separately; the normalised parameter "
                          f"{problem.param_names[j]} must not be in one")
        return reason

    # -------------------------------------------------------------- fit
    def _fit(self, problem, demos, rng) -> FittedResult:
        theta0, E, j = normalised_parametrisation(problem)
        keep = np.delete(np.arange(problem.n_params), j)
        spec, data = self.fit_target(problem, demos)          # the stage form if problem needs one
        terms = [self._segment_terms(spec, x, u) for x, u in data]

        def project(eta):
            theta = theta0 + E @ eta
            theta = problem.project_params(theta)
            return theta[keep]

        def value(eta):
            """(9) at eta and the Cholesky factors for its gradient; (-inf, None) where some H is not > 0."""
            factors = laplace_factors(theta0 + E @ eta, terms)
            return (-np.inf, None) if factors is None else \
                (laplace_log_likelihood(theta0 + E @ eta, terms, order=0, factors=factors), factors)

        def gradient(eta, factors):
            return E.T @ laplace_log_likelihood(theta0 + E @ eta, terms, order=1, factors=factors)[1]

        eta = project(np.linalg.lstsq(E, np.ones(problem.n_params) - theta0, rcond=None)[0])
        for _ in range(60):   # shrink towards the normalisation point until H > 0
            current, factors = value(eta)
            if factors is not None:
                break
            eta = 0.5 * eta
        else:
            return FittedResult(self.name, problem, {}, "failed",
                                diagnostics={"error": "no start with a positive definite Hessian"})
        step, status, it = float(self.step_size), INACCURATE, 0
        grad = gradient(eta, factors)
        for it in range(1, self.max_iter + 1):
            while True:   # Armijo along the projection arc
                cand = project(eta + step * grad)
                delta = cand - eta
                cand_value, cand_factors = value(cand)
                if (cand_value >= current + grad @ delta - (delta @ delta) / (2 * step) or step < 1e-300) \
                        and cand_factors is not None:
                    break
                step *= 0.5
            # gradient mapping delta / step: zero exactly at a stationary point of the projected problem
            converged = np.abs(delta).max() / step <= self.tol * (1.0 + abs(current))
            eta, step, current = cand, 2.0 * step, cand_value
            if converged:
                status = OPTIMAL
                break
            grad = gradient(eta, cand_factors)      # from the accepted point's factors: no second Cholesky
        theta = theta0 + E @ eta
        diagnostics = {"log_likelihood": float(current), "iterations": it,
                       "free_inputs": int(sum(len(G) for G, _ in terms))}
        return FittedResult(self.name, problem, learned_params(problem, theta), status, diagnostics=diagnostics)

    def _segment_terms(self, problem: ProblemSpec, states, inputs):
        """(G, H) restricted to the free inputs of one segment."""
        e, m = len(inputs), problem.n_u
        if e > self.max_steps:
            raise DataError(f"{self.name}: a segment of {e} steps exceeds max_steps={self.max_steps} "
                            "(the Laplace approximation needs dense O(e^3) Hessians)")
        t = stage_functions(problem).evaluate(states, inputs)
        kinks, _ = find_kinks(t.c, states, inputs, self.kink_tol)
        if (t.g >= -self.active_tol).any() or any((v >= -self.active_tol).any()
                                                  for v in bound_values(problem.state_bounds, states[1:e])):
            raise UnsupportedProblemError(f"{self.name}: state or general constraints are active on the data; "
                                          "only input bounds are supported")
        if (kinks & (np.abs(t.cx).max(axis=2) > 0)).any():
            raise UnsupportedProblemError(f"{self.name}: a kink of a state-dependent absolute value is hit; "
                                          "only input-only absolute values are supported")
        fixed = np.zeros((e, m), dtype=bool)
        cu = np.abs(t.cu) > 0                                  # (e, n_k, m): inputs each kink involves
        fixed |= (kinks[:, :, None] & cu).any(axis=1)
        if problem.input_bounds is not None:
            lo, hi = problem.input_bounds
            fixed |= (inputs >= hi - self.active_tol) | (inputs <= lo + self.active_tol)
        free = ~fixed.reshape(-1)
        if not free.any():
            raise DataError(f"{self.name}: no free input in a segment (all on bounds or kinks)")
        G, H, _ = laplace_terms(problem, states, inputs, self.kink_tol, terms=t)
        return G[free], H[:, free][:, :, free]
