"""Tasks on ``ioc_envs/GaitSettings-v0`` (P3): learning to adapt a gait trainer from therapists' ratings.

A run's data (data kind ``ratings``) are the Table P3-2 collection of the 16 training
subjects — 32 rated sets each, 512 sets and 2048 phase ratings, with the sensor and rater
noise of the run's data seed (:func:`ioc_envs.envs.gait.collection.collect_ratings`).  No
data of a test subject is used for training (P3 §6).  Two tasks score the fit:

* ``gait-ratings-model`` — the offline study of P3 §5 on the test subjects: the Table P3-2
  sets of the ten test subjects of Table P3-7, rated once with a fixed seed (therapists
  alternating), are held out.  ``good_bad_error`` (primary) is one minus the good/bad
  accuracy (P3-9) of the learned phase rewards, averaged over the four phases;
  ``steady_state_error`` the mean over the seven settings of the steady-state errors (P3-10)
  of the learned M, m.
* ``gait-closed-loop`` — the closed-loop trials of P3 §6 (Table P3-7) with the fitted
  controller (:func:`eval.gait_trials.closed_loop_trials`: every scenario the plant produces
  on each test subject, 81 trials): ``unreached`` (primary) is the share of trials that reach
  no physiological gait within 20 adaptations (thesis: 0), ``adaptations_per_trial`` the mean
  adaptations of the reached trials (APT, thesis 6.0) and ``trial_ratings`` the ratings
  consumed per trial (4 per rated evaluation; the 2048 training ratings are the run's
  ``data_used``).

Both need a result with ratings-reward parameters or a policy; a run takes minutes (the
collection walks the MuJoCo plant 512 times, the closed loop up to 21 times per trial), so
neither is in ``ioc-bench quick``.
"""

from __future__ import annotations

import dataclasses
import functools
from typing import ClassVar

import numpy as np

from eval.evaluate import Metric, register_metric
from eval.metrics import good_bad_accuracy, phase_rewards, steady_state_errors
from eval.tasks import Task, derive_seed, register
from ioc_envs import ConfigError

ENV = "ioc_envs/GaitSettings-v0"
#: seed of the held-out ratings of the test subjects (fixed per task)
HELDOUT_SEED = 15


@dataclasses.dataclass(frozen=True)
class GaitRatingsTask(Task):
    """A task of therapists' ratings: the Table P3-2 collection of the training subjects.

    Parameters
    ----------
    training_subjects, test_subjects : tuple of str
        Who is rated for training and who is tested; empty (the default) for the 16 training
        and the 10 test subjects of P3.
    """

    data_kind: ClassVar[str] = "ratings"
    quick: bool = False
    training_subjects: tuple[str, ...] = ()
    test_subjects: tuple[str, ...] = ()

    def __post_init__(self):
        super().__post_init__()
        from ioc_envs.envs.gait.subjects import subject_names

        for field, group in (("training_subjects", "training"), ("test_subjects", "test")):
            names = tuple(getattr(self, field))
            unknown = sorted(set(names) - set(subject_names(group)))
            if unknown:
                raise ConfigError(f"task {self.name}: {field} {unknown} are not {group} subjects "
                                  f"{subject_names(group)}")
            object.__setattr__(self, field, names or subject_names(group))

    def data(self, seed: int):
        """The rated sets of run seed ``seed`` (the data stream of :func:`eval.tasks.derive_seed`)."""
        from ioc_envs.envs.gait.collection import collect_ratings

        return collect_ratings(self.training_subjects, seed=derive_seed(seed, "data"))

    def demonstrator_behaviour(self, seed: int):
        """The ratings themselves: the therapists are noisy, there is no noise-free behaviour."""
        return self.data(seed)


@functools.lru_cache(maxsize=2)
def heldout_ratings(subjects: tuple[str, ...]):
    """The Table P3-2 sets of ``subjects``, rated with :data:`HELDOUT_SEED` (computed once per process)."""
    from ioc_envs.envs.gait.collection import collect_ratings

    return collect_ratings(subjects, seed=HELDOUT_SEED)


def _has_reward_model(ev) -> bool:
    return ev.task.data_kind == "ratings" and {"M", "m", "columns"} <= set(ev.result.params)


def _good_bad_error(ev):
    """1 - (P3-9) on the held-out test subjects, mean over the phases."""
    if not _has_reward_model(ev):
        return None
    held = heldout_ratings(ev.task.test_subjects)
    rewards = phase_rewards(ev.result, held.features)
    good = held.labels == held.scale
    return 1.0 - float(np.mean([good_bad_accuracy(rewards[:, j], good[:, j]) for j in range(len(held.phases))]))


def _steady_state_error(ev):
    """Mean over the settings of (P3-10) on the held-out test subjects."""
    if not _has_reward_model(ev):
        return None
    held, p = heldout_ratings(ev.task.test_subjects), ev.result.params
    lo, hi = ev.task.spec().state_bounds
    x = ((held.features - p["feature_mean"]) / p["feature_std"])[:, p["columns"]]
    return float(np.mean(steady_state_errors(x @ p["M"].T + p["m"], (held.settings - lo) / (hi - lo))))


def _trials(ev):
    """The closed-loop trials of the fitted policy, run once per evaluation (all three metrics read them)."""
    if ev.task.data_kind != "ratings" or ev.result.policy is None:
        return None
    if not hasattr(ev, "gait_trials"):
        from eval.gait_trials import PolicyAgent, closed_loop_trials  # the plant: not for listing the tasks

        agent = PolicyAgent(ev.result.policy, ev.result.data_used.get("ratings", 0))
        ev.gait_trials = closed_loop_trials(agent, ev.task.test_subjects, ev.result.method)
    return ev.gait_trials


def _unreached(ev):
    rows = _trials(ev)
    return None if rows is None else float(np.mean([not r["reached"] for r in rows]))


def _adaptations_per_trial(ev):
    rows = _trials(ev)
    if rows is None:
        return None
    reached = [r["adaptations"] for r in rows if r["reached"]]
    return float(np.mean(reached)) if reached else float(ev.task.kwargs.get("max_adaptations", 20))


def _trial_ratings(ev):
    rows = _trials(ev)
    return None if rows is None else float(np.mean([r["ratings_consumed"] for r in rows]))


#: the metrics of the two tasks: name -> (label, description, compute)
GAIT_METRICS = {
    "good_bad_error": ("P3-9 good/bad error", "1 - good/bad accuracy (P3-9) of the learned phase rewards on the test "
                       "subjects' Table P3-2 ratings, mean over phases", _good_bad_error),
    "steady_state_error": ("P3-10 steady-state error", "mean over the settings of the steady-state errors (P3-10) "
                           "on the test subjects' Table P3-2 sets", _steady_state_error),
    "unreached": ("trials without a physiological gait", "share of the closed-loop trials (Table P3-7, every "
                  "scenario on every test subject) without a physiological gait within 20 adaptations", _unreached),
    "adaptations_per_trial": ("APT", "mean adaptations until a physiological gait over the reached closed-loop "
                              "trials (Table P3-7; 20 if none is reached)", _adaptations_per_trial),
    "trial_ratings": ("ratings per trial", "ratings consumed per closed-loop trial (4 per rated evaluation)",
                      _trial_ratings),
}
for _name, (_label, _description, _compute) in GAIT_METRICS.items():
    register_metric(Metric(_name, _label, _description, _compute))

register(GaitRatingsTask(name="gait-ratings-model", env_id=ENV, metrics=("good_bad_error", "steady_state_error"),
                         description="P3 §5: reward and steady-state models from the training subjects' "
                                     "Table P3-2 ratings, scored on the test subjects' ratings"))
register(GaitRatingsTask(name="gait-closed-loop", env_id=ENV,
                         metrics=("unreached", "adaptations_per_trial", "trial_ratings"),
                         description="P3 §6 / Table P3-7: closed-loop trials from every scenario on the ten test "
                                     "subjects, counted in ratings"))
