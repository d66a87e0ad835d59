"""Evaluation of a fitted result on a task — the one code path every method goes through.

Every behaviour is executed by the same code, :func:`eval.metrics.behaviour`, through the
**true plant and the env's action rule**, and scored with the **true cost**: from each
held-out initial state :math:`x_0^{(i)}` the env of the task (with its ground truth) is reset
and stepped with

* the inputs of ``result.plan(x0)`` in turn — the open-loop optimal inputs :math:`\\hat V` of
  the learned objective (P2-2), obeying the constraints it identified — for results with
  ``params["theta"]`` (or a ``plan`` of their own); or
* the actions of ``result.policy`` (SB3-style ``predict(obs, deterministic=True)``) for
  policy-learning methods.

Inputs beyond the env's bounds are clipped by the env exactly as for any RL agent
(``info["action_clipped"]``), so a plan that ignores a true bound the spec does not state
(the pendulum's torque limit, P1 §3) is executed clipped, scored with the cost of what was
executed, and **counted** in ``constraint_violations`` — never rewarded.  The reference is the
exact expert's plan from the same state, executed the same way.  Per-state metrics:

* ``input_error`` — :math:`\\|\\hat V - V\\|_2 / \\|V\\|_2` (P2-19) of the applied inputs;
* ``regret`` — true-cost regret :math:`(J(\\hat V) - J(V)) / |J(V)|` of the executed episodes,
  relative to the expert's cost (absolute if that is 0);
* ``state_error`` — RMS state error :math:`\\sqrt{\\frac{1}{n_x T}\\sum_{k=1}^T
  \\|\\hat x_k - x_k\\|^2}` of the learned vs the expert trajectory (P1-17).

A held-out state whose plan or rollout fails (:class:`ioc_envs.SolveError` or another typed
error, a plan that does not cover the horizon with finite numbers, a diverging episode) is a
**plan failure**: it is counted in ``plan_failures``, listed in the details, and scores
``inf`` (the worst value) in the per-state metrics, whose run value is the median over all
held-out states — finite as long as fewer than half of the plans fail.  Never NaN.

Per-run metrics: ``constraint_violations`` — how many held-out behaviours violated a true
constraint (requested an input beyond the env's bounds, or left a true constraint the spec
does not state, :meth:`ioc_envs.EnvParams.constraints_to_identify`, or ended where the true
problem admits no feasible continuation — cost-to-go and regret ``inf``; the violated labels are
in the details); ``param_error`` — the scale-invariant parameter error of ``params["theta"]``
against the truth (:func:`eval.metrics.parameter_error`); ``constraint_precision`` and
``constraint_recall`` — of the constraints a result identifies
(:attr:`methods.FittedResult.identified_constraints`, recorded for results that chose among
candidates, ``constraint_candidates > 0``) against the env's constraints to identify that the
run's demonstrations touch (:func:`eval.metrics.constraint_identification`), with the truth
set in ``details["constraint_truth"]``.  They need the run seed (``evaluate(..., seed=)``),
which regenerates the demonstrator's noise-free behaviour; both are higher-is-better and
the leaderboard does not rank by them (:func:`ranking_metrics`).

Extend with :func:`register_metric`; a metric returns ``None`` where it does not apply
(e.g. ``param_error`` of a policy-only baseline).
"""

from __future__ import annotations

import dataclasses
import functools
import math
from collections.abc import Callable
from typing import Any

import gymnasium as gym
import numpy as np

import ioc_envs
from eval.metrics import (
    Behaviour,
    ConstraintIdentification,
    behaviour,
    constraint_identification,
    driving_profile,
    input_error,
    parameter_error,
    profile_error,
)
from ioc_envs import ConfigError, DataError, IOCError, SolveError
from ioc_envs.envs.driving.requirements import A_BAR
from ioc_envs.envs.driving.track import track_by_name
from methods import FittedResult

__all__ = ["Metric", "METRICS", "TIMINGS", "register_metric", "known_metrics", "ranking_metrics",
           "higher_is_better", "metric_label", "Reference", "reference", "Evaluation", "evaluate",
           "identifies_constraints"]

#: run columns that tables can use like metrics (not deterministic, not in ``metrics``)
TIMINGS = ("fit_seconds", "run_seconds")


@dataclasses.dataclass(frozen=True)
class Metric:
    """A named metric.

    Parameters
    ----------
    name, label, description : str
        Registry name, short column label (with the thesis label), one-line description.
    compute : callable
        ``compute(evaluation)``: for ``per_state`` metrics an array with one value per
        held-out state (``inf`` for plan failures), else a float; ``None`` if not applicable.
    per_state : bool
        Whether the run value is the median over held-out states (the list is kept).
    lower_is_better : bool
    """

    name: str
    label: str
    description: str
    compute: Callable[[Evaluation], Any]
    per_state: bool = False
    lower_is_better: bool = True


METRICS: dict[str, Metric] = {}


def known_metrics() -> list[str]:
    """Everything tables can show: the metrics, ``plan_failures``, the timings."""
    return sorted(METRICS) + ["plan_failures", *TIMINGS]


def higher_is_better(name: str) -> bool:
    """Whether larger values of ``name`` are better (``plan_failures`` and timings are not)."""
    return name in METRICS and not METRICS[name].lower_is_better


def ranking_metrics() -> list[str]:
    """What the leaderboard can rank by: the lower-is-better entries of :func:`known_metrics`.

    Its IQM, bootstrap intervals, probability of improvement and failed runs scored ``inf``
    all read "lower is better"; higher-is-better metrics are shown in tables instead.
    """
    return [m for m in known_metrics() if not higher_is_better(m)]


def metric_label(name: str) -> str:
    """Short human label of a metric name."""
    return METRICS[name].label if name in METRICS else name.replace("_", " ")


def register_metric(metric: Metric) -> Metric:
    """Add a metric to :data:`METRICS` (tasks name metrics from it); returns it."""
    if not isinstance(metric, Metric):
        raise ConfigError(f"only Metric instances can be registered, got {metric!r}")
    METRICS[metric.name] = metric
    return metric


@dataclasses.dataclass(frozen=True)
class Reference:
    """The expert's behaviour on a task's held-out states, executed like every behaviour (once per process)."""

    params: ioc_envs.EnvParams
    x0s: np.ndarray
    behaviours: tuple[Behaviour, ...]

    @property
    def spec(self) -> ioc_envs.ProblemSpec:
        return self.params.spec()



_REFERENCES: dict[tuple, Reference] = {}


def true_env(task) -> gym.Env:
    """The env of ``task`` with its ground truth: the plant every behaviour is executed on."""
    return gym.make(task.env_id, disable_env_checker=True, **task.kwargs)


def reference(task) -> Reference | None:
    """The expert reference of ``task``, computed once per process and env configuration.

    Tasks that differ only in their data (noise, number of demonstrations) share it.
    Behaviours from held-out initial states are defined for demonstration tasks only; tasks of
    other data kinds (ratings, driving logs) are scored by metrics of the fit itself and have no
    reference (None).

    Raises
    ------
    SolveError
        If the expert's behaviour from a held-out state violates a true constraint (the
        expert is exact for the true problem, so this is a defect of the env).
    """
    if task.data_kind != "demonstrations":
        return None
    key = (task.env_id, task.env_kwargs, task.heldout, task.heldout_seed)
    if key not in _REFERENCES:
        params, x0s, env = task.env_params(), task.heldout_states(), true_env(task)
        expert = params.expert()
        behaviours = tuple(_execute(env, expert.plan(x0).inputs, x0, params) for x0 in x0s)
        wrong = [(i, b.violations) for i, b in enumerate(behaviours) if b.violations]
        if wrong:
            raise SolveError(f"{task.env_id}: the expert's behaviour violates true constraints {wrong}", "failed")
        _REFERENCES[key] = Reference(params, x0s, behaviours)
    return _REFERENCES[key]


def _execute(env: gym.Env, act, x0, params: ioc_envs.EnvParams) -> Behaviour:
    """Execute a behaviour through ``env`` (:func:`eval.metrics.behaviour`), scored with the truth of
    ``params``: its constraints to identify and its cost-to-go.  ``act`` is ``act(obs)`` or an
    open-loop input sequence (T, n_u), applied in turn."""
    if not callable(act):
        inputs = iter(np.asarray(act, dtype=float))

        def act(obs):
            return next(inputs)   # the plan's next input, whatever the observation
    return behaviour(env, act, x0, true_constraints=params.constraints_to_identify(), cost_to_go=params.cost_to_go)


def identifies_constraints(result: FittedResult) -> bool:
    """Whether ``result`` identifies constraints: it chose among candidate constraints (P1-11)."""
    return result.constraint_candidates > 0


def _behaviour(task, seed: int) -> tuple[tuple[np.ndarray, np.ndarray], ...]:
    """(states, inputs) of the demonstrator's noise-free behaviour behind the data of run ``seed``."""
    spec = task.spec()
    return tuple((spec.states(t), spec.inputs(t)) for t in task.demonstrator_behaviour(seed))


class Evaluation:
    """A successful fit on a task, with its learned behaviour on the held-out states.

    Attributes
    ----------
    result : FittedResult
    task : eval.tasks.Task
    ref : Reference
    seed : int or None
        The run seed (for the metrics that need the run's demonstrations).
    mode : {"plan", "policy", None}
        How the behaviour is obtained; None if the result can do neither.
    """

    def __init__(self, result: FittedResult, task, ref: Reference, seed: int | None = None):
        self.result, self.task, self.ref, self.seed = result, task, ref, seed
        own_plan = type(result).plan is not FittedResult.plan
        if "theta" in result.params:
            self.mode = "plan"
        elif result.policy is not None:
            self.mode = "policy"
        else:
            self.mode = "plan" if own_plan else None

    @functools.cached_property
    def behaviours(self) -> list[Behaviour | str]:
        """One :class:`~eval.metrics.Behaviour` per held-out state, or the error text of a failed one."""
        env, params, policy = true_env(self.task), self.ref.params, self.result.policy
        out: list[Behaviour | str] = []
        for x0 in self.ref.x0s:
            try:
                if self.mode == "plan":
                    out.append(_execute(env, self._inputs(self.result.plan(x0)), x0, params))
                else:
                    out.append(_execute(env, lambda obs: policy.predict(obs, deterministic=True)[0], x0, params))
            except IOCError as exc:
                out.append(f"{type(exc).__name__}: {exc}")
        return out

    @functools.cached_property
    def constraint_scores(self) -> ConstraintIdentification | None:
        """Precision/recall of the identified constraints; None if the result identifies none.

        Raises
        ------
        ConfigError
            If the result identifies constraints but the run seed is unknown.
        """
        if not identifies_constraints(self.result):
            return None
        if self.seed is None:
            raise ConfigError("constraint precision/recall need the run seed: evaluate(result, task, seed=...)")
        return constraint_identification(self.result.identified_constraints, self.ref.params.constraints_to_identify(),
                                         _behaviour(self.task, self.seed))

    @property
    def plan_failures(self) -> int:
        return sum(isinstance(b, str) for b in self.behaviours)

    @property
    def violations(self) -> int:
        """Held-out behaviours that violated a true constraint (plan failures are not counted)."""
        return sum(bool(b.violations) for b in self.behaviours if not isinstance(b, str))

    def per_state(self, fn: Callable[[Behaviour, int], float]) -> np.ndarray | None:
        """``fn(behaviour, i)`` for every held-out state i, ``inf`` where the plan failed."""
        if self.mode is None:
            return None
        return np.array([math.inf if isinstance(b, str) else float(fn(b, i))
                         for i, b in enumerate(self.behaviours)])

    def _inputs(self, inputs) -> np.ndarray:
        """Inputs (T, n_u) of a plan; a plan failure unless they cover the horizon, finite."""
        spec = self.ref.spec
        inputs = np.asarray(inputs, dtype=float)
        if inputs.size != spec.horizon * spec.n_u:
            raise DataError(f"the behaviour has inputs of shape {inputs.shape}, the task needs "
                            f"{(spec.horizon, spec.n_u)}")
        if not np.isfinite(inputs).all():
            raise DataError("the behaviour has non-finite inputs")
        return inputs.reshape(spec.horizon, spec.n_u)


def evaluate(result: FittedResult, task, *, seed: int | None = None) -> tuple[dict[str, float], dict[str, Any]]:
    """Metrics of a successful fit on ``task`` (the task's metrics plus ``plan_failures``), every
    behaviour executed through the true plant (see the module docstring).

    Parameters
    ----------
    result : FittedResult
    task : eval.tasks.Task
    seed : int, optional
        The run seed of the data ``result`` was fitted on; needed by the constraint metrics.

    Returns
    -------
    metrics : dict
        Run value of every applicable metric of ``task.metrics``, and ``plan_failures``
        (count of held-out states whose plan/rollout failed) when the result can act.
    details : dict
        ``mode``, the per-state values of per-state metrics (``None`` for failures), the
        error text of the first plan failures, the violated constraints per state and, with
        constraint metrics, the truth set.
    """
    ev = Evaluation(result, task, reference(task), seed)
    metrics: dict[str, float] = {}
    details: dict[str, Any] = {"mode": ev.mode}
    for name in task.metrics:
        metric = METRICS[name]
        value = metric.compute(ev)
        if value is None:
            continue
        if metric.per_state:
            value = np.asarray(value, dtype=float)
            details[name] = [None if math.isinf(v) else v for v in value.tolist()]
            value = float(np.median(value))
        metrics[name] = float(value)
    if any(name in metrics for name in _CONSTRAINT_METRICS):
        details["constraint_truth"] = list(ev.constraint_scores.truth)
    if ev.mode is not None and ev.ref is not None:
        metrics["plan_failures"] = ev.plan_failures
        failures = [b for b in ev.behaviours if isinstance(b, str)]
        if failures:
            details["plan_errors"] = failures[:3]
        if "constraint_violations" in metrics:
            details["violations"] = [None if isinstance(b, str) else list(b.violations) for b in ev.behaviours]
    return metrics, details


# ---------------------------------------------------------------------- the metrics
def _input_error(ev: Evaluation):
    return ev.per_state(lambda b, i: input_error(b.inputs, ev.ref.behaviours[i].inputs))


def _regret(ev: Evaluation):
    def relative(b: Behaviour, i: int) -> float:
        best = ev.ref.behaviours[i].total_cost
        return (b.total_cost - best) / abs(best) if best != 0 else b.total_cost - best
    return ev.per_state(relative)


def _state_error(ev: Evaluation):
    return ev.per_state(lambda b, i: np.sqrt(np.mean((b.states[1:] - ev.ref.behaviours[i].states[1:]) ** 2)))  # P1-17


def _constraint_violations(ev: Evaluation):
    return None if ev.mode is None else ev.violations


def _param_error(ev: Evaluation):
    theta_hat = ev.result.params.get("theta")
    truth = ev.ref.params.truth().get("theta")
    if theta_hat is None or truth is None or np.size(theta_hat) != np.size(truth):
        return None
    return parameter_error(theta_hat, truth)


def _constraint_precision(ev: Evaluation):
    return None if ev.constraint_scores is None else ev.constraint_scores.precision


def _constraint_recall(ev: Evaluation):
    return None if ev.constraint_scores is None else ev.constraint_scores.recall


_CONSTRAINT_METRICS = ("constraint_precision", "constraint_recall")


def _driving_errors(ev: Evaluation) -> dict[str, float] | None:
    """Relative errors of a driver's Q, R and requirement parameters θ = (s, n_c, d_min, t_s)
    against the env's truth (Table P4-3); None for results or tasks without them."""
    params = ev.result.params
    if not {"Q", "R", "s", "n_c", "d_min", "t_s"} <= set(params):
        return None
    truth = ioc_envs.truth(ev.task.env_id, **ev.task.kwargs)
    if not {"Q", "R", "s"} <= set(truth):
        return None
    names = ("s", "n_c", "d_min", "t_s")
    theta_hat = np.array([float(params[n]) for n in names])
    theta = np.array([float(truth[n]) for n in names])
    dq, dr = np.linalg.norm(params["Q"] - truth["Q"]), np.linalg.norm(params["R"] - truth["R"])
    cov = float(np.hypot(dq, dr) / np.hypot(np.linalg.norm(truth["Q"]), np.linalg.norm(truth["R"])))
    req = float(np.linalg.norm(theta_hat - theta) / np.linalg.norm(theta))
    return {"covariance_error": cov, "requirement_param_error": req, "driving_param_error": 0.5 * (cov + req)}


#: minutes a fit's planner drives for ``profile_error`` (at least one lap of the oval at 30 km/h)
PROFILE_MINUTES = 1.5


def _profile_error(ev: Evaluation):
    """The fit's planner driving the task's track from the drive's start, through the true env for
    :data:`PROFILE_MINUTES`, against the run's drive: :func:`eval.metrics.profile_error` in units of
    (v_nom, lane width, ā); None without a policy, a driving task or the run seed."""
    if ev.task.data_kind != "driving-log" or ev.result.policy is None or ev.seed is None:
        return None
    log = ev.task.data(ev.seed)[0]
    track = track_by_name(log.context.track)
    env = gym.make(ev.task.env_id, disable_env_checker=True, **{**ev.task.kwargs, "minutes": PROFILE_MINUTES})
    planned = behaviour(env, lambda obs: ev.result.policy.predict(obs, deterministic=True)[0], log.states[0])
    return profile_error(driving_profile(track, planned.states), driving_profile(track, log.states),
                         (float(log.targets[1]), track.lane_width, A_BAR))


def _driving_metric(name: str):
    def compute(ev: Evaluation):
        errors = _driving_errors(ev)
        return None if errors is None else errors[name]
    return compute

register_metric(Metric("input_error", "P2-19 input error", "median over held-out states of "
                       "||V_hat - V|| / ||V|| (P2-19)", _input_error, per_state=True))
register_metric(Metric("regret", "true-cost regret", "median over held-out states of the relative "
                       "excess true cost of the learned behaviour over the expert", _regret, per_state=True))
register_metric(Metric("state_error", "P1-17 state RMS", "median over held-out states of the RMS "
                       "state error vs the expert trajectory (P1-17)", _state_error, per_state=True))
register_metric(Metric("constraint_violations", "true-constraint violations", "held-out behaviours that "
                       "violated a true constraint: an input beyond the env's bounds (executed clipped) or a "
                       "trajectory outside a true constraint the spec does not state", _constraint_violations))
register_metric(Metric("param_error", "parameter error", "scale-invariant error ||c theta_hat - theta|| "
                       "/ ||theta||", _param_error))
register_metric(Metric("covariance_error", "P4 Q, R error", "||(Q_hat, R_hat) - (Q, R)||_F / ||(Q, R)||_F "
                       "against the driver's Table P4-3 covariances", _driving_metric("covariance_error")))
register_metric(Metric("requirement_param_error", "P4 theta error", "||theta_hat - theta|| / ||theta|| of "
                       "theta = (s, n_c, d_min, t_s) against Table P4-3", _driving_metric("requirement_param_error")))
register_metric(Metric("driving_param_error", "P4 parameter error", "mean of the covariance and requirement "
                       "parameter errors (P4 Table P4-3)", _driving_metric("driving_param_error")))
register_metric(Metric("profile_error", "P4 profile error", "the fit's planner against the driver: mean over "
                       "velocity, centerline distance and lateral acceleration of the RMS over 40 lap bins of their "
                       "difference in units of v_nom, the lane width and a_bar (Figures P4-6, P4-7)", _profile_error))
register_metric(Metric("constraint_precision", "P1-11 constraint precision", "share of the identified "
                       "constraints (Lambda_j >= threshold, P1-11) that are true constraints active in the "
                       "demonstrations", _constraint_precision, lower_is_better=False))
register_metric(Metric("constraint_recall", "P1-11 constraint recall", "share of the true constraints active "
                       "in the demonstrations that are identified (P1-11)", _constraint_recall,
                       lower_is_better=False))
