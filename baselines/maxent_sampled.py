"""Maximum entropy IRL with a local sampling-based partition function, registered as ``maxent-sampled``.

Kalakrishnan, Pastor, Righetti & Schaal, *Learning objective functions for manipulation*,
ICRA 2013 — reference [53] of thesis chapter IV, §2.2 "Local sampling-based approximation".

Math
----
The partition function of (8) is replaced by a sum over :math:`K` input sequences
:math:`U^{(k)}` sampled in the vicinity of each demonstration :math:`U`:

.. math::

    \\max_w \\; \\sum_d \\Big[ r_w(x_0, U) - \\log \\sum_{k} \\exp\\big(r_w(x_0, U^{(k)})\\big)\\Big]
        - \\tfrac{\\lambda}{2}\\|w\\|^2,
    \\qquad r_w = -w^T\\phi .                                                         \\tag{10}

The design choices the thesis names are configuration: the sampling distribution
(``distribution``, ``sample_std``), the number of samples (``n_samples``; drawn from the
generator seeded by ``fit``'s ``seed``) and the demonstrations used.  Distributions:

* ``"gaussian"`` — :math:`U^{(k)} = U + \\sigma\\varepsilon`, :math:`\\varepsilon \\sim N(0, I)`;
* ``"smooth"`` — :math:`\\varepsilon \\sim N(0, \\Sigma)` per input channel with
  :math:`\\Sigma \\propto (D^T D)^{-1}`, :math:`D` the second-difference matrix over time
  with zero boundary values (the smooth perturbations of [53]'s STOMP-style sampling),
  scaled to unit largest marginal variance.

Constraints are not part of (10) (the thesis notes it); ``clip_to_bounds=True`` projects the
samples onto the input bounds so that at least every sample is feasible.

Scale.  As for every maximum-entropy method the scale :math:`\\beta` of :math:`w` is learned
with :math:`\\theta` (:mod:`baselines.maxent`).  Two details keep (10) bounded on noise-free
data, where the demonstration beats every sample for a whole cone of :math:`w` and the sum
without it would let the log-likelihood grow linearly in :math:`\\beta`:
``include_demo=True`` adds the demonstration to the sum (the normaliser then runs over the
finite set :math:`\\{U, U^{(1)}, \\dots, U^{(K)}\\}`, so (10) is a proper log-probability and
at most 0), and the Gauss prior :math:`\\lambda` of chapter IV ("Discussion of the prior";
[53] uses a Laplace prior, whose kink at 0 would break the Newton solver for signed weights)
fixes the trade-off between margin and scale, like a soft-margin classifier.  The estimate
is therefore approximate even on noise-free data; its accuracy improves with more samples
closer to the demonstration.

**Bias.**  Without importance weights the sum over samples estimates
:math:`K\\,\\mathbb E_q[\\exp r_w]`, not :math:`Z_w`: as :math:`K \\to \\infty`, (10) is the
likelihood of the model :math:`p(U) \\propto q(U)\\exp(r_w(U))`, in which the sampling
distribution :math:`q` (centred at the demonstration) acts as a base measure.  For linear
dynamics and quadratic features the limit has a closed form,
:math:`\\sum_d \\tfrac12\\log|I + B| - \\tfrac12 a_d^T(I + B)^{-1}a_d` with
:math:`a_d = \\sigma L^TJ_d^Tw`, :math:`B = \\sigma^2L^TH_wL` (the tests compare it with many samples): its
maximiser is not the truth, even for noise-free data, unless the scale :math:`\\beta` grows
until :math:`\\beta H_\\theta` dominates :math:`\\sigma^{-2}I` — which the prior prevents.
The estimate depends on the sampling distribution and the prior, as chapter IV expects.

On the damped pendulum of ``tests/systems.py`` (weights :math:`10 : 1 : 0.001` on
:math:`(x_1-\\pi)^2, x_2^2, u^2`, normalised by :math:`r = 1`, so :math:`\\theta = (10^4, 10^3, 1)`)
the defaults fail: a scale at which the samples resolve :math:`r` costs
:math:`\\tfrac\\lambda2\\|w\\|^2` far above the likelihood's range of :math:`D\\log(K+1)`, and (10)
is maximal at zero weight on :math:`u^2` — the one weight the normalisation fixes.  It is not
the sampling scale: perturbations relative to the inputs (|u| up to 28) fail or are worse on
ConstrainedLQ-v0; with ``prior_weight=1e-6`` and ``n_samples=10_000`` the estimate
approaches the truth (error :math:`10^{-4}`), with 200 samples it fails on some seeds.  On
``Pendulum-v0`` the demonstrations sit on the torque bound the spec does not state; (10) has
no constraints and fails the same way.

(10) is concave in :math:`w` (log-sum-exp of affine functions) and is maximised by projected
Newton ascent with its exact gradient and Hessian (:func:`baselines.maxent.sampled_log_likelihood`)
over the admissible weights (:func:`baselines.maxent.maximise_admissible`).
"""

from __future__ import annotations

import dataclasses
from typing import ClassVar

import numpy as np

from baselines.features import trajectory_features
from baselines.maxent import MaxEntEstimator, RewardScale, fitted_result, maximise_admissible, sampled_log_likelihood
from methods.base import FittedResult
from methods.validation import check, check_choice

__all__ = ["MaxEntSampled", "perturbation_factor"]

DISTRIBUTIONS = ("gaussian", "smooth")


def perturbation_factor(distribution: str, horizon: int, n_u: int) -> np.ndarray:
    """Factor :math:`L` (n_v, n_v) with :math:`\\varepsilon = L\\,\\text{N}(0, I)` of unit largest marginal variance.

    Inputs are flattened row-major over time (``v_0, v_1, ...``), so channel ``j`` of step
    ``k`` is entry ``k * n_u + j``.
    """
    if distribution == "gaussian":
        return np.eye(horizon * n_u)
    D = np.zeros((horizon + 2, horizon))
    idx = np.arange(horizon)
    D[idx, idx], D[idx + 1, idx], D[idx + 2, idx] = 1.0, -2.0, 1.0
    cov = np.linalg.inv(D.T @ D)
    cov /= cov.diagonal().max()
    return np.kron(np.linalg.cholesky(cov), np.eye(n_u))


@dataclasses.dataclass
class MaxEntSampled(MaxEntEstimator):
    """Maximum entropy IRL with a sampled local partition function (10) [53].

    Parameters
    ----------
    n_samples : int
        Samples per demonstration.
    distribution : {"gaussian", "smooth"}
        Sampling distribution of the perturbations (see module docstring).
    sample_std : float
        Largest standard deviation of a perturbation, in input units.
    include_demo : bool
        Count the demonstration itself in the partition sum.
    clip_to_bounds : bool
        Project the samples onto the input bounds.
    prior_weight : float
        :math:`\\lambda` of the Gauss prior on the reward weights (0 allowed).
    max_rationality : float
        Cap of the scale :math:`\\beta`.
    tol : float
        Newton-decrement tolerance.
    max_iter : int
        Newton iterations.
    """

    name: ClassVar[str] = "maxent-sampled"
    n_samples: int = 200
    distribution: str = "gaussian"
    sample_std: float = 0.1
    include_demo: bool = True
    clip_to_bounds: bool = False
    prior_weight: float = 1e-3
    max_rationality: float = 1e12
    tol: float = 1e-12
    max_iter: int = 200

    def __post_init__(self):
        check_choice(self.name, "distribution", self.distribution, DISTRIBUTIONS)
        check(self.name, "positive integer", n_samples=self.n_samples, max_iter=self.max_iter)
        check(self.name, "positive", sample_std=self.sample_std, max_rationality=self.max_rationality, tol=self.tol)
        check(self.name, "non-negative", prior_weight=self.prior_weight)

    def _fit(self, problem, demos, rng) -> FittedResult:
        scale = RewardScale(problem, self.max_rationality)
        inputs = np.stack([u.reshape(-1) for _, u in demos])      # (D, n_v)
        x0s = np.stack([x[0] for x, _ in demos])
        D, n_v, K = len(demos), inputs.shape[1], self.n_samples
        factor = self.sample_std * perturbation_factor(self.distribution, problem.horizon, problem.n_u)
        samples = inputs[:, None, :] + rng.standard_normal((D, K, n_v)) @ factor.T
        if self.clip_to_bounds:
            samples = np.clip(samples, *problem.condensed.variable_bounds())
        phi_demo = trajectory_features(problem, inputs, x0s)
        phi_samples = trajectory_features(problem, samples.reshape(D * K, n_v),
                                          np.repeat(x0s, K, axis=0)).reshape(D, K, -1)
        if self.include_demo:
            phi_samples = np.concatenate([phi_samples, phi_demo[:, None, :]], axis=1)
        log_weights = np.zeros(phi_samples.shape[:2])

        def objective(w):
            return sampled_log_likelihood(w, phi_demo, phi_samples, log_weights, self.prior_weight)[:3]

        used, result = maximise_admissible(objective, scale.initial_theta(rng), 1.0, scale, tol=self.tol,
                                           max_iter=self.max_iter)
        return fitted_result(self.name, problem, used, result, {"samples_per_demo": int(phi_samples.shape[1])})
