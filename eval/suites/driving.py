"""Tasks on ``ioc_envs/DrivingTrack-v0`` (P4): personalising a motion planner from driving logs.

One task per synthetic driver of Table P4-3 and task of P4 §9 — Task 1 (15 min, right lane,
no traffic) and Task 2 (15 min, both lanes, the seven obstacle vehicles of Table P4-2) — plus
Task 1 driven by the misspecified pure-pursuit driver (scored against Driver 1's truth, the
env's default: outside the model class nothing recovers it, which is the point).  A run's
data are one drive (data kind ``driving-log``); the estimators of that kind (the three
variants of P4) are scored by parameter recovery against the assigned truth: the relative
error of Q, R (``covariance_error``) and of θ = (s, n_c, d_min, t_s)
(``requirement_param_error``), and their mean (``driving_param_error``, primary).  A run
takes seconds (a 15 min drive, a fit), so none is in ``ioc-bench quick``.
"""

from __future__ import annotations

import dataclasses
from typing import ClassVar

import ioc_envs
from eval.tasks import Task, derive_seed, register

ENV = "ioc_envs/DrivingTrack-v0"
METRICS = ("driving_param_error", "covariance_error", "requirement_param_error")


@dataclasses.dataclass(frozen=True)
class DrivingTask(Task):
    """A task of driving logs: ``n_demos`` drives of ``minutes`` each (the env's episode)."""

    data_kind: ClassVar[str] = "driving-log"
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
