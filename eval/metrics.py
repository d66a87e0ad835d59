"""Evaluation metrics (DESIGN.md §5), each with its thesis label.

Metrics compare a fitted result against the ground truth of its environment; they are the
only code besides the experts that reads the truth.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence

import numpy as np

from ioc_envs import DataError, Expert, SolveError
from ioc_envs.core.constraints import LinearConstraint
from methods import FittedResult

__all__ = ["input_error", "parameter_error", "normalized_input_errors", "rollout", "closed_loop_costs",
           "ConstraintIdentification", "constraint_identification"]


def input_error(v_hat, v) -> float:
    """Normalised input error :math:`\\|\\hat V - V\\|_2 / \\|V\\|_2` (P2-19).

    Parameters
    ----------
    v_hat, v : array_like
        Predicted and reference input sequences of equal shape.
    """
    v_hat, v = np.asarray(v_hat, dtype=float), np.asarray(v, dtype=float)
    if v_hat.shape != v.shape:
        raise DataError(f"input sequences differ in shape: {v_hat.shape} vs {v.shape}")
    norm = np.linalg.norm(v)
    if norm == 0:
        raise DataError("the reference input sequence is zero; P2-19 is undefined")
    return float(np.linalg.norm(v_hat - v) / norm)


def parameter_error(theta_hat, theta) -> float:
    """Scale-invariant parameter error :math:`\\|c\\hat\\theta - \\theta\\| / \\|\\theta\\|`.

    :math:`c = \\langle\\hat\\theta, \\theta\\rangle / \\langle\\hat\\theta, \\hat\\theta\\rangle` is the
    best positive-or-negative rescaling of the estimate, so any :math:`\\mu\\theta` with
    :math:`\\mu > 0` scores 0 (costs are scale-invariant).  A zero estimate scores 1.
    """
    theta_hat, theta = np.asarray(theta_hat, dtype=float).ravel(), np.asarray(theta, dtype=float).ravel()
    if theta_hat.shape != theta.shape:
        raise DataError(f"parameter vectors differ in shape: {theta_hat.shape} vs {theta.shape}")
    if not np.isfinite(theta_hat).all():
        raise DataError(f"estimate is not finite: {theta_hat}")
    denom = float(theta_hat @ theta_hat)
    c = float(theta_hat @ theta) / denom if denom > 0 else 0.0
    return float(np.linalg.norm(c * theta_hat - theta) / np.linalg.norm(theta))


def normalized_input_errors(result: FittedResult, expert: Expert, x0s: Sequence) -> np.ndarray:
    """P2-19 error of ``result.plan(x0)`` against the expert's plan, per held-out state.

    Parameters
    ----------
    result : FittedResult
        A successful fit.
    expert : Expert
        The exact expert of the same problem (true parameters).
    x0s : array_like, shape (n, n_x)
        Held-out initial states.

    Returns
    -------
    ndarray, shape (n,)
        One error per state; ``inf`` (the worst score, as in :mod:`eval.evaluate`) where the
        learned objective's plan cannot be solved — count them with ``np.isinf``.

    Raises
    ------
    SolveError
        If the fit itself failed (no plan at all).
    """
    if not result.ok:
        raise SolveError(f"{result.method} fit has status {result.status!r}", result.status)
    errors = []
    for x0 in np.atleast_2d(np.asarray(x0s, dtype=float)):
        reference = expert.plan(x0).inputs
        try:
            errors.append(input_error(result.plan(x0), reference))
        except SolveError:
            errors.append(np.inf)
    return np.array(errors)


def rollout(env, act, x0) -> tuple[np.ndarray, np.ndarray, float]:
    """One closed-loop episode of ``act`` in ``env`` from ``x0``: states, inputs and true cost.

    Parameters
    ----------
    env : gymnasium.Env
        An ioc_envs environment (its reward is minus the true stage cost), reset with
        ``options={"initial_state": x0}``.
    act : callable
        ``act(obs) -> action``, e.g. ``lambda obs: policy.predict(obs, deterministic=True)[0]``;
        actions are clipped to ``env.action_space`` (as the env does) and recorded clipped.
    x0 : array_like, shape (n_x,)

    Returns
    -------
    states : ndarray, shape (T+1, n_x)
        The physical states (the first ``n_x`` observation entries).
    inputs : ndarray, shape (T, n_u)
    cost : float
        Minus the return.
    """
    space = env.action_space
    x0 = np.asarray(x0, dtype=float)
    obs, _ = env.reset(seed=0, options={"initial_state": x0})
    states, inputs, cost, done = [x0], [], 0.0, False
    while not done:
        action = np.clip(np.asarray(act(obs), dtype=float).reshape(space.shape), space.low, space.high)
        obs, reward, terminated, truncated, _ = env.step(action)
        inputs.append(action.reshape(-1))
        states.append(np.asarray(obs, dtype=float)[: len(x0)])
        cost -= float(reward)
        done = terminated or truncated
    return np.array(states), np.array(inputs), cost


def closed_loop_costs(env, act, x0s) -> np.ndarray:
    """True cost (minus the return) of closed-loop episodes of ``act`` in ``env``, per initial state
    (:func:`rollout`); ``x0s`` has shape (n, n_x), the result (n,)."""
    return np.array([rollout(env, act, x0)[2] for x0 in np.atleast_2d(np.asarray(x0s, dtype=float))])


# ---------------------------------------------------------------------- constraint identification
@dataclasses.dataclass(frozen=True)
class ConstraintIdentification:
    """Precision and recall of identified constraints (see :func:`constraint_identification`).

    Attributes
    ----------
    precision, recall : float
    truth : tuple of str
        Labels of the true constraints active in the demonstrations (the truth set).
    true_positives : tuple of str
        Identified labels that match one of them.
    """

    precision: float
    recall: float
    truth: tuple[str, ...]
    true_positives: tuple[str, ...]


def constraint_identification(identified: Sequence[LinearConstraint], true_constraints: Sequence[LinearConstraint],
                              behaviour: Sequence[tuple[np.ndarray, np.ndarray]], *, n_nonlinear: int = 0,
                              active_tol: float = 1e-6, match_tol: float = 1e-2) -> ConstraintIdentification:
    """Precision and recall of the constraints an estimator identified (P1-11, P1-13).

    P1 identifies candidate :math:`j` as a constraint when its multiplier sum
    :math:`\\Lambda_j = \\sum_i \\lambda_{i,j}` (P1-11) exceeds a threshold; the candidates are
    tight around the data, e.g. the input bounds :math:`u \\le g_u`, :math:`-u \\le g_l` (P1-13).
    A constraint that the demonstrations never touch shapes nothing and cannot be identified
    (P1 §3.2: for segments after 0.96 s the pendulum's bound :math:`u \\le 5` is inactive and
    :math:`\\Lambda_1 = 0` is the correct answer; Remark 3).  So the **truth set** :math:`T` is the
    true constraints that are active somewhere in the demonstrator's noise-free behaviour,
    :math:`a^Tz_i - b \\ge -\\text{active\\_tol}\\,(1 + |b|)` at some stage point
    :math:`z_i = [x_i; u_i]`.  An identified constraint is a **true positive** if it is the same
    half-space as a member of :math:`T`: parallel (unit normals within 1e-6) with offsets
    :math:`b/\\|a\\|` within ``match_tol`` :math:`(1 + |b^*/\\|a^*\\||)` (noise in the recorded data
    moves a tight candidate by about the noise level).  Identified constraints that are not
    half-spaces (``n_nonlinear``, e.g. an ellipsoid candidate) match nothing.

    .. math::

        \\text{precision} = \\frac{|\\{\\text{identified true positives}\\}|}{|\\text{identified}|}, \\qquad
        \\text{recall} = \\frac{|\\{c \\in T : \\text{matched}\\}|}{|T|},

    with the conventions precision = 1 when nothing is identified (no false discovery, as the
    false discovery proportion is 0 without discoveries) and recall = 1 when :math:`T` is empty
    (nothing to miss).

    Parameters
    ----------
    identified : sequence of LinearConstraint
        The identified half-spaces on (x, u) (e.g.
        :meth:`methods.candidates.CandidateSet.linear_constraints` of the identified candidates).
    true_constraints : sequence of LinearConstraint
        The env's constraints to identify (:meth:`ioc_envs.EnvParams.constraints_to_identify`).
    behaviour : sequence of (states, inputs)
        The demonstrator's noise-free trajectories of the run (never the estimator's output).
    n_nonlinear : int
        How many further identified constraints are not half-spaces.
    active_tol, match_tol : float
    """
    behaviour = list(behaviour)
    if not behaviour:
        raise DataError("constraint identification needs the demonstrator's behaviour (no trajectories given)")

    def unit(a, b) -> tuple[np.ndarray, float]:
        a = np.asarray(a, dtype=float)
        norm = np.linalg.norm(a)
        return a / norm, b / norm

    def active(c: LinearConstraint) -> bool:
        norm = np.linalg.norm(c.a)
        worst = max(float(c.values(x, u).max()) for x, u in behaviour) / norm
        return worst >= -active_tol * (1.0 + abs(c.b) / norm)

    truth = [c for c in true_constraints if active(c)]
    targets = [unit(c.a, c.b) for c in truth]

    def hits(c: LinearConstraint) -> set[int]:
        a, b = unit(c.a, c.b)
        return {i for i, (a_t, b_t) in enumerate(targets)
                if np.linalg.norm(a - a_t) <= 1e-6 and abs(b - b_t) <= match_tol * (1.0 + abs(b_t))}

    matched = [hits(c) for c in identified]
    positives = tuple(c.label for c, m in zip(identified, matched) if m)
    found = set().union(*matched)
    n_identified = len(matched) + n_nonlinear
    precision = len(positives) / n_identified if n_identified else 1.0
    recall = len(found) / len(truth) if truth else 1.0
    return ConstraintIdentification(precision, recall, tuple(c.label for c in truth), positives)
