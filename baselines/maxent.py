"""Shared pieces of the maximum-entropy baselines of thesis chapter IV §2.2.

Math
----
The spec's objective is a cost :math:`\\theta^T\\phi(x_0, U)`; the maximum-entropy model (8)
of [39] is stated for the reward :math:`r_w(x_0, U) = -w^T\\phi(x_0, U)`,

.. math::

    p(U \\mid x_0, w) = \\frac{\\exp(r_w(x_0, U))}{Z_w(x_0)}, \\qquad
    Z_w(x_0) = \\int \\exp(r_w(x_0, \\tilde U))\\, d\\tilde U .                       \\tag{8}

**Scale.**  The forward problem is invariant to the scale of the cost, which is why the spec
fixes it by a normalisation :math:`c^T\\theta = v`.  The likelihood (8) is not: writing
:math:`w = \\beta\\theta` with :math:`\\theta` normalised, :math:`\\beta > 0` is the
*rationality* (inverse temperature) of the demonstrator.  The baselines maximise over
:math:`w` — over :math:`\\theta` and :math:`\\beta` jointly, as [39], [41], [53], [54] do —
and report the normalised :math:`\\theta = w/\\beta`, which is what ``plan(x0)`` and the
scale-invariant metrics use.  On noise-free demonstrations the likelihood keeps increasing as
:math:`\\beta \\to \\infty` (a perfectly rational demonstrator), so :math:`\\beta` is capped at
``max_rationality``; whether the cap is active is reported in the diagnostics.

**Coordinates.**  With the normalised parametrisation :math:`\\theta = \\theta_0 + E\\eta`,
:math:`\\eta \\ge \\ell` of :func:`methods.kkt_relaxed.normalised_parametrisation`, the
coordinates :math:`y = (\\xi, \\beta)`, :math:`\\xi = \\beta(\\eta - \\ell_f)` (:math:`\\ell_f` is
:math:`\\ell` with :math:`-\\infty` replaced by 0) give

.. math::

    w = T y, \\qquad T = [\\,E \\;\\; \\theta_0 + E\\ell_f\\,], \\qquad
    \\xi_i \\ge 0 \\;(\\ell_i \\text{ finite}), \\quad 0 \\le \\beta \\le \\beta_{max} .

Both the admissible parameters and the cap are simple bounds, so the projected Newton solver
of :mod:`methods.projected_newton` applies, and the map is linear, so a likelihood concave
in :math:`w` stays concave in :math:`y`.

**Sampled partition functions** (10), (11).  With samples :math:`U^{(k)}` and log weights
:math:`a_k` (0 for (10), :math:`\\log z_k - \\log K` for (11)),

.. math::

    \\ell(w) = \\sum_d \\Big[-w^T\\phi_d - \\log\\sum_k \\exp(a_{dk} - w^T\\Phi_{dk})\\Big]
               - \\tfrac{\\lambda}{2}\\|w\\|^2 ,

a log-sum-exp of affine functions (concave), with gradient
:math:`\\sum_d (-\\phi_d + \\mathbb{E}_{\\pi_d}\\Phi_d) - \\lambda w` and Hessian
:math:`-\\sum_d \\operatorname{Cov}_{\\pi_d}\\Phi_d - \\lambda I`, where :math:`\\pi_d` are the
softmax weights of the samples.  The optional Gauss prior :math:`\\lambda` is the ridge prior
of chapter IV ("Discussion of the prior").
"""

from __future__ import annotations

import numpy as np

from ioc_envs import ProblemSpec
from methods.base import FAILED, INACCURATE, OPTIMAL, FittedResult
from methods.normalised import normalised_parametrisation
from methods.projected_newton import AscentResult

__all__ = ["RewardScale", "sampled_log_likelihood", "fitted_result"]


class RewardScale:
    """The free-scale coordinates :math:`y = (\\xi, \\beta)` of the reward weights :math:`w = Ty`.

    Parameters
    ----------
    problem : ProblemSpec
        Supplies the normalisation and the admissible lower bounds.
    max_rationality : float
        Cap :math:`\\beta_{max}` of the rationality.

    Attributes
    ----------
    T : ndarray, shape (p, p)
    lower, upper : ndarray, shape (p,)
        Bounds of ``y``.
    """

    def __init__(self, problem: ProblemSpec, max_rationality: float):
        self.max_rationality = float(max_rationality)
        self._theta0, self._E, j = normalised_parametrisation(problem)
        ell = np.delete(problem.lower_bounds(), j)
        self._bounded = np.isfinite(ell)
        self._ell_f = np.where(self._bounded, ell, 0.0)
        self.T = np.hstack([self._E, (self._theta0 + self._E @ self._ell_f)[:, None]])
        self.lower = np.r_[np.where(self._bounded, 0.0, -np.inf), 0.0]
        self.upper = np.r_[np.full(len(ell), np.inf), self.max_rationality]

    def weights(self, y: np.ndarray) -> np.ndarray:
        """Unnormalised reward weights :math:`w = Ty`."""
        return self.T @ y

    def theta(self, y: np.ndarray) -> np.ndarray:
        """The normalised parameter vector :math:`\\theta = w / \\beta` (spec order)."""
        return self.T @ y / y[-1]

    def rationality(self, y: np.ndarray) -> float:
        return float(y[-1])

    def coordinates(self, theta: np.ndarray, beta: float) -> np.ndarray:
        """``y`` for a normalised admissible ``theta`` and rationality ``beta``."""
        eta = np.linalg.lstsq(self._E, theta - self._theta0, rcond=None)[0]
        return np.r_[beta * (eta - self._ell_f), beta]

    def initial_theta(self, rng: np.random.Generator) -> np.ndarray:
        """A random admissible normalised theta: bounded entries ``lower + U(0.5, 1.5)``, others 0."""
        eta = self._ell_f + np.where(self._bounded, rng.uniform(0.5, 1.5, len(self._ell_f)), 0.0)
        return self._theta0 + self._E @ eta

    def lowest_theta(self) -> np.ndarray:
        """The normalised theta with every bounded entry at its lower bound and the others 0."""
        return self._theta0 + self._E @ self._ell_f

    def chain(self, value: float, grad_w: np.ndarray, hess_w: np.ndarray):
        """Objective, gradient and Hessian in ``y`` from those in ``w``."""
        return value, self.T.T @ grad_w, self.T.T @ hess_w @ self.T


def sampled_log_likelihood(w: np.ndarray, phi_demo: np.ndarray, phi_samples: np.ndarray,
                           log_weights: np.ndarray, prior_weight: float = 0.0):
    """The sampled maximum-entropy log-likelihood (10)/(11), its gradient and Hessian in ``w``.

    Parameters
    ----------
    w : ndarray, shape (p,)
        Unnormalised reward weights (reward :math:`-w^T\\phi`).
    phi_demo : ndarray, shape (D, p)
    phi_samples : ndarray, shape (D, K, p)
    log_weights : ndarray, shape (D, K)
        :math:`a_{dk}`: 0 for (10), log importance weight minus :math:`\\log K` for (11).
    prior_weight : float
        :math:`\\lambda` of the Gauss prior.

    Returns
    -------
    value, grad, hess, ess
        ``ess`` (D,) is the effective sample size :math:`1/\\sum_k\\pi_{dk}^2` per demonstration.
    """
    logits = log_weights - phi_samples @ w                     # (D, K)
    top = logits.max(axis=1, keepdims=True)
    expo = np.exp(logits - top)
    total = expo.sum(axis=1, keepdims=True)
    pi = expo / total
    log_z = (top + np.log(total)).ravel()
    mean = np.einsum("dk,dkp->dp", pi, phi_samples)
    centred = phi_samples - mean[:, None, :]
    cov = np.einsum("dk,dkp,dkq->pq", pi, centred, centred)
    value = float(-(phi_demo @ w).sum() - log_z.sum() - 0.5 * prior_weight * w @ w)
    grad = (mean - phi_demo).sum(axis=0) - prior_weight * w
    hess = -cov - prior_weight * np.eye(len(w))
    return value, grad, hess, 1.0 / (pi ** 2).sum(axis=1)


def fitted_result(method: str, problem: ProblemSpec, scale: RewardScale, result: AscentResult | None,
                  diagnostics: dict) -> FittedResult:
    """The fitted result of a likelihood maximisation in the coordinates of ``scale``.

    Status ``"optimal"`` if the ascent converged, ``"optimal_inaccurate"`` at its iteration
    cap, and ``"failed"`` (no theta) if it had no admissible start (``result is None``) or
    ended at rationality 0, where the normalised theta does not exist: the likelihood then
    prefers zero weight on the parameter(s) the normalisation fixes.
    """
    if result is None:
        diagnostics.setdefault("error", "no admissible starting parameters inside the likelihood's domain")
        return FittedResult(method, problem, {}, FAILED, diagnostics=diagnostics)
    beta = scale.rationality(result.y)
    diagnostics.update({"iterations": result.iterations, "rejected_steps": result.rejected,
                        "newton_decrement": float(result.decrement), "log_likelihood": result.value,
                        "rationality": beta, "rationality_capped": bool(beta >= scale.max_rationality * (1 - 1e-12))})
    if not beta > 0:
        fixed = [name for name, _ in problem.normalization.weights]
        diagnostics["error"] = (f"the likelihood is maximal at zero weight on {fixed}, which the normalisation "
                                "fixes: no normalised theta explains the data (are constraints active?)")
        return FittedResult(method, problem, {}, FAILED, diagnostics=diagnostics)
    return FittedResult(method, problem, {"theta": scale.theta(result.y)},
                        OPTIMAL if result.converged else INACCURATE, diagnostics=diagnostics)
