"""Evaluation metrics (DESIGN.md §5), each with its thesis label.

Metrics compare a fitted result against the ground truth of its environment; they are the
only code besides the experts that reads the truth.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Sequence
from typing import TYPE_CHECKING

import numpy as np

from ioc_envs import DataError, SolveError
from ioc_envs.core.constraints import LinearConstraint, StageConstraint, violated
from ioc_envs.envs.driving.vehicle import Vehicle
from methods import FittedResult

if TYPE_CHECKING:
    from ioc_envs import Expert

__all__ = ["input_error", "parameter_error", "normalized_input_errors", "Behaviour", "NO_CONTINUATION", "behaviour",
           "closed_loop_costs", "ConstraintIdentification", "constraint_identification", "phase_rewards",
           "pairwise_reward_differences", "good_bad_accuracy", "steady_state_errors", "adaptation_cases",
           "driving_profile", "profile_error", "PROFILE_BINS"]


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
    """P2-19 error of the open-loop plans ``result.plan(x0)`` against the expert's plans, per state.

    A check of an estimator's plans on their own (unit tests, recipes that compare plans);
    benchmark scores execute every behaviour through the true plant instead
    (:func:`behaviour`, :mod:`eval.evaluate`).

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


@dataclasses.dataclass(frozen=True)
class Behaviour:
    """One episode of a behaviour executed through the true plant (:func:`behaviour`).

    Attributes
    ----------
    requested : ndarray, shape (T, n_u)
        The inputs the behaviour asked for (a plan's inputs, a policy's actions).
    inputs : ndarray, shape (T, n_u)
        The inputs the env applied (its action rule: clipped to the action space).
    states : ndarray, shape (T+1, n_x)
        The physical states (the first ``n_x`` observation entries).
    cost : float
        True cost of the episode: minus the return.
    cost_to_go : float
        True optimal cost after the episode from its last state
        (:meth:`ioc_envs.EnvParams.cost_to_go`; 0 for finite-horizon problems; ``inf`` where
        the true constraints admit no continuation).
    violations : tuple of str
        The true constraints the behaviour violated: an input bound it exceeded (which the
        env clipped), a true constraint its trajectory left, :data:`NO_CONTINUATION` (see
        :func:`behaviour`).
    """

    requested: np.ndarray
    inputs: np.ndarray
    states: np.ndarray
    cost: float
    cost_to_go: float = 0.0
    violations: tuple[str, ...] = ()

    @property
    def total_cost(self) -> float:
        """The episode's cost plus the optimal cost after it: what regret compares."""
        return self.cost + self.cost_to_go


#: the violation of a behaviour whose end state admits no feasible continuation (cost-to-go ``inf``)
NO_CONTINUATION = "no feasible continuation from the end state"


def _exceeded_bounds(requested: np.ndarray, low: np.ndarray, high: np.ndarray, tol: float) -> list[str]:
    """Labels of the action bounds that ``requested`` (T, n_u) exceeds by more than ``tol`` (relative)."""
    out = []
    for j in range(requested.shape[1]):
        for op, bound, excess in (("<=", high[j], requested[:, j] - high[j]), (">=", low[j], low[j] - requested[:, j])):
            if np.isfinite(bound) and excess.max(initial=-np.inf) > tol * (1.0 + abs(bound)):
                out.append(f"u{j} {op} {bound:g}")
    return out


def behaviour(env, act, x0, *, true_constraints: Sequence[StageConstraint] = (),
              cost_to_go: Callable[[np.ndarray], float] | None = None, tol: float = 1e-6) -> Behaviour:
    """Execute ``act`` from ``x0`` through ``env``: the one path every scored behaviour takes.

    A plan of a learned objective (``act`` returns its inputs in turn) and a policy rollout
    (``act = lambda obs: policy.predict(obs, deterministic=True)[0]``) are executed the same
    way: each requested input goes through the env's action rule (out-of-range inputs are
    clipped, ``info["action"]`` is what it applied), the true plant steps, and the cost is
    minus the return.  A behaviour **violates** a true constraint if it requested an input
    beyond the env's action bounds (by more than ``tol`` relative to the bound: the env
    clipped it, so the behaviour is not what it asked for) or if its trajectory leaves one
    of ``true_constraints`` by more than ``tol`` (:func:`ioc_envs.core.constraints.violated`; a
    constraint on the state alone also at the end state :math:`x_T`), or if it ends where the true problem is infeasible (``cost_to_go`` is ``inf``: every
    continuation leaves a true constraint; :data:`NO_CONTINUATION`).
    An env whose action box is no constraint of its problem (``action_bounds_constrain =
    False``: ``LQR-v0``'s wide box for RL libraries) clips the same way, but counts nothing.

    Parameters
    ----------
    env : gymnasium.Env
        An ioc_envs environment with the task's truth (its reward is minus the true stage
        cost), reset with ``options={"initial_state": x0}``.
    act : callable
        ``act(obs) -> action``.
    x0 : array_like, shape (n_x,)
    true_constraints : sequence of StageConstraint
        True constraints of the env beyond its action bounds, e.g. those the spec does not
        state (:meth:`ioc_envs.EnvParams.constraints_to_identify`).
    cost_to_go : callable, optional
        ``cost_to_go(x_T)``: the true optimal cost after the episode
        (:meth:`ioc_envs.EnvParams.cost_to_go`; ``inf`` if it admits no feasible continuation);
        default 0.
    tol : float

    Raises
    ------
    DataError
        A non-finite or malformed action (the env's rule), or a diverging episode
        (non-finite states or cost).
    """
    space = env.action_space
    x0 = np.asarray(x0, dtype=float).reshape(-1)
    obs, _ = env.reset(seed=0, options={"initial_state": x0})
    states, requested, applied, cost, done = [x0], [], [], 0.0, False
    while not done:
        action = np.asarray(act(obs), dtype=float).reshape(space.shape)
        obs, reward, terminated, truncated, info = env.step(action)
        requested.append(action.reshape(-1))
        applied.append(np.asarray(info["action"], dtype=float).reshape(-1))
        states.append(np.asarray(obs, dtype=float)[: len(x0)])
        cost -= float(reward)
        done = terminated or truncated
    states, requested, applied = np.array(states), np.array(requested), np.array(applied)
    if not (np.isfinite(states).all() and np.isfinite(cost)):
        raise DataError("the behaviour diverges (non-finite states or cost)")
    violations = []
    if getattr(env.unwrapped, "action_bounds_constrain", True):   # LQR-v0's box is no constraint
        violations += _exceeded_bounds(requested, np.asarray(space.low, dtype=float),
                                       np.asarray(space.high, dtype=float), tol)
    violations += [c.label for c in true_constraints if violated(c, states, applied, tol)]
    tail = 0.0 if cost_to_go is None else float(cost_to_go(states[-1]))
    if tail == np.inf:   # the true problem admits no continuation from the end state
        violations.append(NO_CONTINUATION)
    return Behaviour(requested, applied, states, cost, tail, tuple(violations))


def closed_loop_costs(env, act, x0s) -> np.ndarray:
    """True cost (minus the return) of closed-loop episodes of ``act`` in ``env``, per initial state
    (:func:`behaviour`); ``x0s`` has shape (n, n_x), the result (n,)."""
    return np.array([behaviour(env, act, x0).cost for x0 in np.atleast_2d(np.asarray(x0s, dtype=float))])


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


def constraint_identification(identified: Sequence[StageConstraint], true_constraints: Sequence[LinearConstraint],
                              behaviour: Sequence[tuple[np.ndarray, np.ndarray]], *,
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
    half-spaces (e.g. an ellipsoid candidate) match nothing.

    .. math::

        \\text{precision} = \\frac{|\\{\\text{identified true positives}\\}|}{|\\text{identified}|}, \\qquad
        \\text{recall} = \\frac{|\\{c \\in T : \\text{matched}\\}|}{|T|},

    with the conventions precision = 1 when nothing is identified (no false discovery, as the
    false discovery proportion is 0 without discoveries) and recall = 1 when :math:`T` is empty
    (nothing to miss).

    Parameters
    ----------
    identified : sequence of StageConstraint
        The identified constraints on (x, u) (:attr:`methods.FittedResult.identified_constraints`).
    true_constraints : sequence of LinearConstraint
        The env's constraints to identify (:meth:`ioc_envs.EnvParams.constraints_to_identify`).
    behaviour : sequence of (states, inputs)
        The demonstrator's noise-free trajectories of the run (never the estimator's output).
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

    matched = [hits(c) if isinstance(c, LinearConstraint) else set() for c in identified]
    positives = tuple(c.label for c, m in zip(identified, matched) if m)
    found = set().union(*matched)
    n_identified = len(matched)
    precision = len(positives) / n_identified if n_identified else 1.0
    recall = len(found) / len(truth) if truth else 1.0
    return ConstraintIdentification(precision, recall, tuple(c.label for c in truth), positives)


# ---------------------------------------------------------------- gait metrics (P3 §5)
def phase_rewards(result: FittedResult, features: np.ndarray) -> np.ndarray:
    """Learned rewards :math:`r_j(x)` (N, n_phases) of raw feature rows, from a ratings fit's parameters.

    Reads ``W_<phase>``, ``w_<phase>``, ``b_<phase>``, ``feature_mean``, ``feature_std`` and
    ``columns`` (the feature columns used, phase after phase) of ``result.params``.
    """
    p = result.params
    phases = [k[2:] for k in p if k.startswith("W_")]
    x = ((np.asarray(features, dtype=float) - p["feature_mean"]) / p["feature_std"])[:, p["columns"]]
    out = []
    for xj, phase in zip(np.split(x, len(phases), axis=1), phases):
        W, w, b = p[f"W_{phase}"], p[f"w_{phase}"], float(p[f"b_{phase}"])
        out.append(0.5 * np.einsum("ij,jk,ik->i", xj, W, xj) + xj @ w + b)
    return np.stack(out, axis=1)


def pairwise_reward_differences(rewards, ratings, scale: int = 3) -> dict[tuple[int, int], float]:
    """(P3-8): :math:`\\Delta\\bar r_{nm}`, the mean of :math:`r(x_i) - r(x_j)` over samples rated n and m (n > m).

    Pairs whose rating n or m does not occur are left out.
    """
    rewards, ratings = np.asarray(rewards, dtype=float), np.asarray(ratings)
    out = {}
    for n in range(scale, 1, -1):
        for m in range(n - 1, 0, -1):
            a, b = rewards[ratings == n], rewards[ratings == m]
            if len(a) and len(b):
                out[(n, m)] = float(a.mean() - b.mean())      # the double mean of (P3-8) factorises
    return out


def good_bad_accuracy(rewards, good) -> float:
    """(P3-9): the share of (good, bad) pairs with :math:`r(x_{good}) > r(x_{bad})`; NaN without both kinds."""
    rewards, good = np.asarray(rewards, dtype=float), np.asarray(good, dtype=bool)
    a, b = rewards[good], rewards[~good]
    if not len(a) or not len(b):
        return float("nan")
    return float((a[:, None] > b[None, :]).mean())


def steady_state_errors(predicted, settings) -> np.ndarray:
    """(P3-10): mean absolute error per setting of normalised predicted settings, (n_s,)."""
    return np.abs(np.asarray(predicted, dtype=float) - np.asarray(settings, dtype=float)).mean(axis=0)


def adaptation_cases(actions, deviations, steps) -> dict[str, np.ndarray]:
    """Cases 1-3 of P3 §5.1 per setting, and the share of stops where no adaptation is needed.

    Parameters
    ----------
    actions : sequence of int
        Chosen discrete adaptations (0 = stop, 2k+1 = setting k up, 2k+2 = down).
    deviations : ndarray (N, n_s)
        :math:`\\Delta s^{ex}_i = s^{ex} - s_i` (the way back to the physiological settings).
    steps : ndarray (n_s,)
        Steps of the settings; the setting of :math:`\\Delta s^{ex}_i` is the one with the most
        steps to go.

    Returns
    -------
    dict
        ``"case1"``, ``"case2"``, ``"case3"``: (n_s,) shares per setting of
        :math:`\\Delta s^{ex}` (NaN for settings that never occur); ``"no_adaptation"``: the share of
        samples with :math:`\\Delta s^{ex} = 0` where the algorithm stops; ``"overall"``: the
        three shares over all samples with a deviation.
    """
    actions, dev, steps = np.asarray(actions, dtype=int), np.asarray(deviations, dtype=float), np.asarray(steps)
    n_s = dev.shape[1]
    counts = np.zeros((3, n_s))
    stops = []
    for a, d in zip(actions, dev):
        if np.allclose(d, 0.0):
            stops.append(a == 0)
            continue
        k = int(np.argmax(np.abs(d) / steps))
        chosen, direction = (a - 1) // 2, 1 if (a - 1) % 2 == 0 else -1
        case = 2 if a == 0 or chosen != k else (0 if direction == np.sign(d[k]) else 1)
        counts[case, k] += 1
    totals = counts.sum(axis=0)
    with np.errstate(invalid="ignore", divide="ignore"):
        shares = counts / totals
    overall = counts.sum(axis=1) / max(totals.sum(), 1)
    return {"case1": shares[0], "case2": shares[1], "case3": shares[2],
            "no_adaptation": float(np.mean(stops)) if stops else float("nan"), "overall": overall}


#: bins of the lap in which the driving profiles (P4 Figures P4-6, P4-7) are averaged
PROFILE_BINS = 40


def driving_profile(track, states, *, bins: int = PROFILE_BINS) -> np.ndarray:
    """Velocity, distance from the right lane's centerline and lateral acceleration averaged in
    ``bins`` equal bins of the lap position (the profiles of P4 Figures P4-6 and P4-7).

    Parameters
    ----------
    track : ioc_envs.envs.driving.track.Track
    states : array_like, shape (T+1, 5)
        Vehicle states :math:`(p_X, p_Y, \\psi, v_x, \\delta)` of a drive.

    Returns
    -------
    ndarray, shape (bins, 3)
        Bin means (m/s, m, m/s²); NaN rows for bins the drive never entered.
    """
    states = np.asarray(states, dtype=float)
    frame = track.project(states[:, :2])
    which = np.minimum((frame.progress / track.length * bins).astype(int), bins - 1)
    values = np.column_stack([states[:, 3], frame.offset - track.lane_offset(0),
                              Vehicle().lateral_acceleration(states)])
    counts = np.bincount(which, minlength=bins)
    sums = np.stack([np.bincount(which, weights=values[:, j], minlength=bins) for j in range(3)], axis=1)
    with np.errstate(invalid="ignore"):
        return sums / counts[:, None]


def profile_error(planner: np.ndarray, driver: np.ndarray, scales) -> float:
    """The planner's profile against the driver's (issue 16 item 10): the mean over the three
    quantities of the RMS over the lap bins of :math:`(\\text{planner} - \\text{driver})/\\text{scale}`.

    Bins are compared where both drives entered them; a planner that entered fewer than half
    of the driver's bins (it stalled or left the lap) scores ``inf``.

    Parameters
    ----------
    planner, driver : ndarray, shape (bins, 3)
        :func:`driving_profile` of the two drives.
    scales : array_like, shape (3,)
        Units of the three quantities (the suite uses v_nom, the lane width and ā).
    """
    planner, driver = np.asarray(planner, dtype=float), np.asarray(driver, dtype=float)
    if planner.shape != driver.shape:
        raise DataError(f"profiles differ in shape: {planner.shape} vs {driver.shape}")
    seen_driver = np.isfinite(driver).all(axis=1)
    shared = seen_driver & np.isfinite(planner).all(axis=1)
    if not seen_driver.any():
        raise DataError("the driver's profile is empty")
    if shared.sum() < 0.5 * seen_driver.sum():
        return float("inf")
    diff = (planner[shared] - driver[shared]) / np.asarray(scales, dtype=float)
    return float(np.mean(np.sqrt(np.mean(diff ** 2, axis=0))))
