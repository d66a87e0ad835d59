"""Maximum entropy IOC with a local (Laplace) approximation, registered as ``maxent-local``.

Levine & Koltun, *Continuous inverse optimal control with locally optimal examples*, ICML
2012 — reference [41] of thesis chapter IV, §2.2 "Local approximation of reward function".

Math
----
The reward :math:`r_w(x_0, U) = -w^T\\phi(x_0, U)` is expanded to second order in the input
sequence around each demonstration (states eliminated through the dynamics, so the
derivatives are taken *through* the dynamics),

.. math::

    r_w(x_0, \\tilde U) \\approx r_w(x_0, U) + (\\tilde U - U)^T g_w
        + \\tfrac12 (\\tilde U - U)^T H_w (\\tilde U - U), \\qquad
    g_w = -J_\\phi^T w, \\quad H_w = -\\textstyle\\sum_i w_i \\nabla^2_U \\phi_i ,

which makes the partition function of (8) a Gaussian integral and the log-likelihood of one
demonstration

.. math::

    \\log p(U \\mid x_0, w) \\approx \\tfrac12 g_w^T H_w^{-1} g_w + \\tfrac12 \\log|-H_w|
        - \\tfrac{n_v}{2}\\log 2\\pi ,                                                  \\tag{9}

summed over demonstrations.  :math:`J_\\phi` and :math:`\\nabla^2_U\\phi_i` are exact (CasADi,
compiled once per spec).  For linear dynamics and a quadratic reward the expansion is exact,
so (9) *is* the likelihood (8) — the thesis' remark — and on noise-free data the estimate
recovers the true parameters (see below).

Optimisation.  :math:`g_w = -J_\\phi^T w` and :math:`H_w` are linear in :math:`w`; with
:math:`G = J_\\phi^T` and :math:`H_i = \\nabla^2_U\\phi_i`, (9) is the shared Laplace
log-likelihood :func:`methods.laplace.laplace_log_likelihood` (also used by
``ml-finite-horizon``), which gives its exact gradient and Hessian in :math:`w`.

The objective is concave in :math:`w` on :math:`\\{H_w \\prec 0\\}` (a matrix-fractional term
and a log-determinant), and is maximised by projected Newton ascent
(:mod:`methods.projected_newton`) over the scale and the normalised parameters jointly
(:mod:`baselines.maxent`).  **Failure mode:** outside :math:`\\{H_w \\prec 0\\}` (9) is
undefined (the Gaussian integral diverges); a trial step at which the Cholesky factorisation
of :math:`-H_w` fails for any demonstration is rejected and shortened, and the count of
rejections is reported.  If no admissible starting point has :math:`H_w \\prec 0`, the fit
fails with status ``"failed"``.

Scale and noise-free data.  On exactly optimal demonstrations of an unconstrained LQ
problem :math:`g_w = 0` at the truth and (9) grows like :math:`\\tfrac{n_v}{2}\\log\\beta`
along the true direction, so the rationality :math:`\\beta` runs to ``max_rationality`` and
the direction error is :math:`O(1/\\beta_{max})`.

Input bounds.  The Laplace approximation integrates over all of :math:`\\mathbb{R}^{n_v}` and
ignores constraints (``active_bounds="ignore"``, the method of [41]; the thesis expects it to
deteriorate where bounds are active because there :math:`g_w \\ne 0` at the truth).  With
``active_bounds="condition"`` the demonstration's inputs that sit on a bound are held fixed
and the partition function integrates over the free inputs only (the Laplace approximation on
the face of the feasible box that holds the demonstration), which restores exactness for
box-constrained LQ data.
"""

from __future__ import annotations

import dataclasses
from typing import ClassVar

import numpy as np

from baselines.features import reward_derivatives
from baselines.maxent import MaxEntEstimator, RewardScale, fitted_result, maximise_admissible
from methods.base import ILL_POSED, FittedResult
from methods.laplace import laplace_log_likelihood
from methods.validation import check, check_choice

__all__ = ["MaxEntLocal", "demonstration_terms"]


def demonstration_terms(jac, hess, free) -> list[tuple[np.ndarray, np.ndarray]]:
    """Per-demonstration terms ``(G, H)`` of (9) (:func:`methods.laplace.laplace_log_likelihood`).

    Parameters
    ----------
    jac : ndarray, shape (D, p, n_v)
        :math:`\\partial\\phi/\\partial U`.
    hess : ndarray, shape (D, p, n_v, n_v)
        :math:`\\nabla^2_U\\phi_i`.
    free : ndarray, shape (D, n_v), bool
        Inputs the partition function integrates over; the terms are restricted to them.
    """
    return [(J[:, f].T, Hd[:, f][:, :, f]) for J, Hd, f in zip(jac, hess, free)]


@dataclasses.dataclass
class MaxEntLocal(MaxEntEstimator):
    """Levine & Koltun's maximum entropy IOC with the Laplace approximation (9).

    Parameters
    ----------
    active_bounds : {"ignore", "condition"}
        How inputs of a demonstration that sit on an input bound enter (see module docstring).
    bound_tol : float
        An input within this distance of (or beyond) a bound counts as on it.
    max_rationality : float
        Cap of the scale :math:`\\beta` of the reward weights.
    tol : float
        Newton-decrement tolerance (relative to the log-likelihood).
    max_iter : int
        Newton iterations.
    """

    name: ClassVar[str] = "maxent-local"
    active_bounds: str = "ignore"
    bound_tol: float = 1e-9
    max_rationality: float = 1e12
    tol: float = 1e-12
    max_iter: int = 200

    def __post_init__(self):
        check_choice(self.name, "active_bounds", self.active_bounds, ("ignore", "condition"))
        check(self.name, "positive", bound_tol=self.bound_tol, max_rationality=self.max_rationality, tol=self.tol)
        check(self.name, "positive integer", max_iter=self.max_iter)

    def _free_inputs(self, problem, inputs: np.ndarray) -> np.ndarray:
        if self.active_bounds == "ignore":
            return np.ones(inputs.shape, dtype=bool)
        lo, hi = problem.condensed.variable_bounds()
        return (inputs > lo + self.bound_tol) & (inputs < hi - self.bound_tol)

    def _fit(self, problem, demos, rng) -> FittedResult:
        scale = RewardScale(problem, self.max_rationality)
        inputs = np.stack([u.reshape(-1) for _, u in demos])
        x0s = np.stack([x[0] for x, _ in demos])
        free = self._free_inputs(problem, inputs)
        if not free.any():
            return FittedResult(self.name, problem, {}, ILL_POSED,
                                diagnostics={"error": "every demonstrated input sits on a bound"})
        _, jac, hess = reward_derivatives(problem, inputs, x0s)
        terms = demonstration_terms(jac, hess, free)

        result = None
        for theta_start in (scale.initial_theta(rng), scale.lowest_theta()):
            used, result = maximise_admissible(lambda w: laplace_log_likelihood(w, terms), theta_start, 1.0, scale,
                                               tol=self.tol, max_iter=self.max_iter)
            if result is not None:
                break
        diagnostics = {"free_inputs": int(free.sum())}
        if result is None:
            diagnostics["error"] = "no admissible starting parameters with a negative definite reward Hessian"
        return fitted_result(self.name, problem, used, result, diagnostics)
