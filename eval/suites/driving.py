"""Tasks on ``ioc_envs/DrivingTrack-v0`` (P4): personalising a motion planner from driving logs.

One task per synthetic driver of Table P4-3 and task of P4 §9 — Task 1 (15 min, right lane,
no traffic) and Task 2 (15 min, both lanes, the seven obstacle vehicles of Table P4-2) — plus
Task 1 driven by the misspecified pure-pursuit driver (scored against Driver 1's truth, the
env's default: outside the model class nothing recovers it, which is the point).  A run's
data are one drive (data kind ``driving-log``); the estimators of that kind (the three
variants of P4) are scored by parameter recovery against the assigned truth: the relative
error of Q, R (``covariance_error``) and of θ = (s, n_c, d_min, t_s)
(``requirement_param_error``), and their mean (``driving_param_error``, primary); and by
the fit's planner against the driver (``profile_error``: the particle-filter planner with
the learned parameters drives 1.5 min of the task's track through the true env, its
velocity, centerline distance and lateral acceleration along the lap against those of the
run's drive, P4 Figures P4-6/P4-7).  Version 2 added ``profile_error``.  A run takes tens
of seconds (a 15 min drive, a fit, 180 planned steps), so these are not in ``ioc-bench
quick``; its small variant ``driving-driver3-task1-quick`` is Driver 3 (the driver whose drive
stays inside the driver model) on 3 min of Task 1, scored by parameter recovery only (about
1 s of CPU per run with Variants II and III).
"""

from __future__ import annotations

import dataclasses
from typing import ClassVar

import ioc_envs
from eval.tasks import Task, derive_seed, register

ENV = "ioc_envs/DrivingTrack-v0"
METRICS = ("driving_param_error", "covariance_error", "requirement_param_error", "profile_error")


@dataclasses.dataclass(frozen=True)
class DrivingTask(Task):
    """A task of driving logs: ``n_demos`` drives of ``minutes`` each (the env's episode)."""

    data_kind: ClassVar[str] = "driving-log"
    version: int = 2
    metrics: tuple[str, ...] = METRICS
    quick: bool = False

    def data(self, seed: int) -> list:
        """The drives of run seed ``seed`` (the data stream of :func:`eval.tasks.derive_seed`)."""
        return ioc_envs.driving_logs(self.env_id, self.n_demos, seed=derive_seed(seed, "data"),
                                     demonstrator=self.demonstrator, **self.kwargs)

    def demonstrator_behaviour(self, seed: int) -> list:
        """The drives themselves: the driver model is stochastic, there is no noise-free behaviour."""
        return self.data(seed)


for number in range(1, 6):
    for task, traffic in ((1, "none"), (2, "table-p4-2")):
        register(DrivingTask(name=f"driving-driver{number}-task{task}", env_id=ENV,
                             env_kwargs={"driver": f"driver{number}", "traffic": traffic, "minutes": 15.0},
                             description=f"P4: Driver {number} of Table P4-3, Task {task} (15 min"
                                         f"{', Table P4-2 traffic' if task == 2 else ', no traffic'})"))
register(DrivingTask(name="driving-misspecified-task1", env_id=ENV, demonstrator="misspecified",
                     env_kwargs={"driver": "driver1", "traffic": "none", "minutes": 15.0},
                     description="P4 Task 1 driven by a pure-pursuit preview driver (outside the model of P4-8)"))
register(DrivingTask(name="driving-driver3-task1-quick", env_id=ENV, quick=True, metrics=METRICS[:3],
                     env_kwargs={"driver": "driver3", "traffic": "none", "minutes": 3.0},
                     description="P4: Driver 3, 3 min of Task 1, parameter recovery only (the quick variant)"))
