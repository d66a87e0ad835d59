"""Apprenticeship learning by matching feature expectations, registered as ``feature-matching``.

Abbeel & Ng, *Apprenticeship learning via inverse reinforcement learning*, ICML 2004 (the
max-margin variant) — reference [42] of thesis chapter IV, §2.1.

Math
----
The demonstrations are assumed to score best under the true objective.  With the feature
expectation of the expert :math:`\\mu_E = \\frac1D\\sum_d \\phi(x_0^{(d)}, U^{(d)})` and that of
the optimal policy for parameters :math:`\\theta^{(i)}` from the *same* initial states,
:math:`\\mu^{(i)} = \\frac1D\\sum_d \\phi(x_0^{(d)}, \\pi_{\\theta^{(i)}}(x_0^{(d)}))` (the empirical
distribution of :math:`x_0`: demonstrations from different initial states are compared only
with plans from those states), iteration :math:`j` solves

.. math::

    \\{t^{(j)}, \\theta^{(j)}\\} = \\arg\\max_{t, \\theta} \\; t                           \\tag{7a}

.. math::

    \\text{s.t.} \\quad \\theta^T\\mu^{(i)} \\ge \\theta^T\\mu_E + t, \\quad i = 0..j-1, \\qquad
    \\|S\\theta\\|_2 \\le 1, \\qquad \\theta \\in \\mathcal C                                \\tag{7b, 7c}

(written for the cost :math:`\\theta^T\\phi` of the spec, i.e. the reward :math:`-\\theta^T\\phi`
of (7)), then computes :math:`\\mu^{(j)}` by solving the forward problem for
:math:`\\theta^{(j)}` from every demonstration's initial state with the spec's optimal-control
solver (``spec.ocp``: exact QP, IPOPT or shooting), so **constraints are respected in the
feature computation** — the advantage the thesis names.  It stops when :math:`t^{(j)} \\le
\\epsilon`.

Choices where [42] and the thesis are silent:

* **Feature scaling** :math:`S = \\operatorname{diag}(s)`.  [42] assumes features in [0, 1];
  here :math:`s_i` is the mean magnitude :math:`\\frac1D\\sum_d|\\phi_i(x_0^{(d)}, U^{(d)})|` of
  feature :math:`i` on the demonstrations, so the ball (7c) weighs every feature in units of
  its own size, :math:`t` is a *relative* gap and ``epsilon`` is unit-free.
* **Admissible cone** :math:`\\mathcal C`.  Unlike an MDP, a forward problem with a negative
  weight on a convex feature is unbounded, so :math:`\\theta` is restricted to the spec's
  admissible parameters.  (7) is homogeneous in :math:`\\theta` apart from the ball, so
  :math:`\\mathcal C` is written as a cone: the lower bounds of the *normalised* parameters,
  :math:`\\theta_i \\ge \\ell_i\\, c^T\\theta / v` for the normalisation :math:`c^T\\theta = v`
  (for :math:`\\ell_i = 0` simply :math:`\\theta_i \\ge 0`), every PSD block
  :math:`\\succeq 0` (an SDP constraint), and
  :math:`c^T\\theta \\ge \\kappa\\,\\|S^{-1}c\\|_2` (``min_normalised``), i.e. the normalised
  direction has at least the share :math:`\\kappa` of the unit ball in scaled units, so
  that every :math:`\\theta^{(j)}` can be normalised and its forward problem is well posed.
  Every :math:`\\theta^{(j)}` is admissible by construction.  (The bound
  :math:`c^T\\theta \\ge \\kappa` on the unscaled :math:`\\theta`, i.e.
  :math:`\\theta_{s,j} \\ge \\kappa s_j` in scaled units, would be infeasible inside the unit
  ball as soon as the normalised feature is larger than :math:`1/\\kappa`, e.g.
  :math:`\\sum_k u_k^2 \\approx 10^3` on a swing-up.)
* **Forward solves** start at the demonstration from the same :math:`x_0`
  (:func:`warm_start`) and are made once per distinct :math:`x_0`.
* **Output.**  [42] returns a set of policies (a mixture).  By minimax duality the dual
  variables :math:`\\lambda` of (7b) are mixture weights with
  :math:`\\theta^T(\\sum_i\\lambda_i\\mu^{(i)} - \\mu_E) \\le t^{(j)}` for every
  :math:`\\theta \\in \\mathcal C` in the ball: the mixture costs at most :math:`t^{(j)}`
  (relative) more than the expert under *every* admissible cost, the true one included.
  That is what status ``"optimal"`` promises (:math:`t^{(j)} \\le \\epsilon`); they are
  reported in the diagnostics.  As a single parameter vector (for ``plan`` and the metrics)
  the estimator returns the :math:`\\theta^{(i)}` whose :math:`\\mu^{(i)}` is closest to
  :math:`\\mu_E` in the scaled norm (the selection step of [42]), normalised by the spec;
  its distance is ``diagnostics["feature_distances"][best_iteration]``.

**Limits.**  Restricted to :math:`\\mathcal C` (not the whole ball of [42]), a small
:math:`t` does not imply :math:`\\sum_i\\lambda_i\\mu^{(i)} \\approx \\mu_E`: if the expert is
beaten under every admissible cost (data outside the model class, e.g. an input bound the
spec does not state), :math:`t` turns negative and the fit stops with a mixture that is
*better* than the expert for every admissible cost, whatever its features.  The estimate of
:math:`\\theta` is not consistent (it is the parameter of one policy of the mixture), and
the feature expectation of noise-free data is matched only as far as the mixture does.

The program is built in cvxpy once per fit with the feature differences as a Parameter
(rows not used yet repeat the first one) and solved by Clarabel.
"""

from __future__ import annotations

import dataclasses
from typing import ClassVar

import cvxpy as cp
import numpy as np

from ioc_envs import Plan, ProblemSpec, SolveError, UnsupportedProblemError

from baselines.features import trajectory_features
from methods.base import FAILED, INACCURATE, OPTIMAL, FittedResult
from methods.normalised import NormalisedEstimator
from methods.validation import check

__all__ = ["FeatureMatching", "feature_scale", "admissible_cone", "warm_start"]


def feature_scale(phi_demo: np.ndarray) -> np.ndarray:
    """:math:`s_i`: mean magnitude of feature i over the demonstrations (D, p).

    A feature that is zero on every demonstration gets ``1e-12`` times the largest scale.

    Raises
    ------
    UnsupportedProblemError
        If every feature is zero on every demonstration.
    """
    scale = np.abs(phi_demo).mean(axis=0)
    if not scale.max() > 0:
        raise UnsupportedProblemError("feature-matching: every feature is zero on every demonstration")
    return np.maximum(scale, 1e-12 * scale.max())


def admissible_cone(problem: ProblemSpec, theta: cp.Variable, scale: np.ndarray, kappa: float) -> list:
    """cvxpy constraints of the cone :math:`\\mathcal C` of the module docstring on unnormalised ``theta``."""
    names, lower = problem.param_names, problem.lower_bounds()
    c, v = problem.normalization.coefficients(names), problem.normalization.value
    cons = [c @ theta >= kappa * np.linalg.norm(c / scale)]
    bounded = np.flatnonzero(np.isfinite(lower))
    if len(bounded):
        cons.append(theta[bounded] >= np.outer(lower[bounded] / v, c) @ theta)
    index = {name: i for i, name in enumerate(names)}
    for _, matrix in problem.psd_blocks:
        block = cp.bmat([[theta[index[name]] for name in row] for row in matrix])
        cons.append(0.5 * (block + block.T) >> 0)
    return cons


def warm_start(problem: ProblemSpec, states: np.ndarray, inputs: np.ndarray):
    """The demonstration as the forward solver's initial guess.

    A nonconvex forward problem (nonlinear dynamics) has several stationary points; started
    at the demonstration, the solver finds the optimum in its basin, the one the expert's
    plan is compared with (from zero inputs IPOPT can stop at a saddle, which the forward
    solver refuses).  The shooting backend takes a (possibly shorter) :class:`ioc_envs.Plan`,
    which an infinite-horizon window needs (it solves ``horizon + tail`` steps); the NLP
    backend an input array; the exact QP ignores it.
    """
    if problem.ocp.backend == "shooting":
        return Plan(inputs, states, np.zeros(0), float("nan"), OPTIMAL, "demonstration")
    return inputs


@dataclasses.dataclass
class FeatureMatching(NormalisedEstimator):
    """Abbeel & Ng's max-margin feature-expectation matching (7) with a constrained forward problem.

    Parameters
    ----------
    epsilon : float
        Stop when the margin :math:`t^{(j)}` (relative, scaled units) is at most this.
    max_iter : int
        Iterations (forward solves per distinct initial state).
    min_normalised : float
        :math:`\\kappa`: least share of the normalised direction in the scaled unit ball.
    """

    name: ClassVar[str] = "feature-matching"
    epsilon: float = 1e-3
    max_iter: int = 100
    min_normalised: float = 1e-3

    def __post_init__(self):
        check(self.name, "fraction", epsilon=self.epsilon, min_normalised=self.min_normalised)
        check(self.name, "positive integer", max_iter=self.max_iter)

    def _fit(self, problem, demos, rng) -> FittedResult:
        names = problem.param_names
        x0s = np.stack([x[0] for x, _ in demos])
        inputs = np.stack([u.reshape(-1) for _, u in demos])
        phi_demo = trajectory_features(problem, inputs, x0s)
        mu_e, scale = phi_demo.mean(axis=0), feature_scale(phi_demo)
        # demonstrations from one initial state share the plan of every theta^(i)
        starts, first, counts = np.unique(x0s, axis=0, return_index=True, return_counts=True)
        guesses = [warm_start(problem, *demos[d]) for d in first]

        theta_var, t_var = cp.Variable(problem.n_params), cp.Variable()
        diffs = cp.Parameter((self.max_iter, problem.n_params))          # rows mu^(i) - mu_E
        margin = diffs @ theta_var >= t_var                                 # (7b)
        program = cp.Problem(cp.Maximize(t_var), [margin, cp.norm(cp.multiply(scale, theta_var), 2) <= 1]  # (7c)
                             + admissible_cone(problem, theta_var, scale, self.min_normalised))

        def feature_expectation(theta):
            plans = [problem.ocp.solve(theta, x0, initial_guess=guess) for x0, guess in zip(starts, guesses)]
            v = np.stack([p.inputs.reshape(-1) for p in plans])
            return counts @ trajectory_features(problem, v, starts) / len(demos)

        def normalised(theta):
            return problem.project_params(problem.normalization.apply(theta, names))

        thetas = [normalised(self._start(problem, scale, rng))]
        gaps, rows = [], []
        try:
            for _ in range(self.max_iter):
                rows.append(feature_expectation(thetas[-1]) - mu_e)
                diffs.value = np.vstack([rows, np.repeat(rows[:1], self.max_iter - len(rows), axis=0)])
                program.solve(solver=cp.CLARABEL)
                if program.status not in (cp.OPTIMAL, cp.OPTIMAL_INACCURATE):
                    raise SolveError(f"max-margin program (7): cvxpy status {program.status}", "failed")
                gaps.append(float(t_var.value))
                if gaps[-1] <= self.epsilon:
                    break
                thetas.append(normalised(theta_var.value))
        except SolveError as exc:
            return FittedResult(self.name, problem, {}, FAILED, diagnostics={
                "error": str(exc), "iterations": len(gaps), "gaps": gaps})
        # mixture weights: multipliers of (7b); rows not used yet repeat row 0, so theirs belong to it
        raw = np.maximum(np.asarray(margin.dual_value, dtype=float).ravel(), 0.0)
        weights = raw[: len(rows)].copy()
        weights[0] += raw[len(rows):].sum()
        weights /= max(weights.sum(), np.finfo(float).tiny)
        scaled_rows = np.array(rows) / scale
        distances = np.linalg.norm(scaled_rows, axis=1).tolist()
        best = int(np.argmin(distances))
        diagnostics = {
            "iterations": len(gaps), "gaps": gaps, "feature_distances": distances, "best_iteration": best,
            "thetas": [theta.tolist() for theta in thetas], "mixture_weights": weights.tolist(),
            "mixture_distance": float(np.linalg.norm(weights @ scaled_rows)), "feature_scale": scale.tolist(),
            "forward_solves": len(rows) * len(starts),
        }
        status = OPTIMAL if gaps[-1] <= self.epsilon else INACCURATE
        return FittedResult(self.name, problem, {"theta": thetas[best]}, status, diagnostics=diagnostics)

    @staticmethod
    def _start(problem: ProblemSpec, scale: np.ndarray, rng: np.random.Generator) -> np.ndarray:
        """:math:`\\theta^{(0)}`: every bounded feature (and PSD-block diagonal) weighted ``U(0.5, 1.5)``
        in scaled units, the others 0, moved into :math:`c^T\\theta > 0` if needed (unnormalised)."""
        index = {name: i for i, name in enumerate(problem.param_names)}
        weighted = np.isfinite(problem.lower_bounds())
        for _, matrix in problem.psd_blocks:
            weighted[[index[row[k]] for k, row in enumerate(matrix)]] = True
        start = np.where(weighted, rng.uniform(0.5, 1.5, problem.n_params), 0.0) / scale
        start = np.maximum(start, problem.lower_bounds())
        c = problem.normalization.coefficients(problem.param_names)
        if not c @ start > 0:
            start = start + c * (1.0 - c @ start) / (c @ c)
        return start
