"""``ioc-bench reproduce p2``: the simulation study of P2 §6 (Figures P2-2, P2-3, Table P2-1).

For both systems of ``ConstrainedLQ-v0`` (P2-18a, P2-18b) and every pair (sigma_u, sigma_0) of
the 13 x 13 logarithmic grid of P2 §6.1, each trial draws z(0) ~ N(0, I), makes one
demonstration with the noise model (P2-3) and fits Methods 1, 2 and 3 (``kkt-relaxed``,
``kkt-ml``, ``kkt-ml-x0``); the error is the P2-19 input error of the learned objective's
plan, as the median over held-out initial states.  Methods 2 and 3 are told the noise
levels of the data (Sigma = sigma_u^2 I, Sigma_0 = sigma_0^2 I).

All runs go through the sweep runner into a results store, so an interrupted reproduction
resumes where it stopped, and the figure code reads only the store
(:mod:`eval.p2_figures`).  Trial t of every grid cell uses run seed t, so all cells and
methods share z(0) and the noise draws of a trial (common random numbers).

The thesis runs 1000 trials per cell (about one million fits); the default here is 3, which
takes a few minutes on 2 cores.  ``--trials 1000`` is supported (see the README for the
projected time).
"""

from __future__ import annotations

import pathlib

from eval.p2_figures import METHODS, SIGMA_GRID, SYSTEMS, write_all
from eval.runner import execute_runs
from eval.runs import RunSpec
from eval.store import Store
from eval.sweep_config import MethodEntry
from eval.tasks import Task

__all__ = ["run", "grid_tasks", "DEFAULT_TRIALS", "HELDOUT"]

DEFAULT_TRIALS = 3
#: held-out initial states per run (few: the grid has 338 tasks and every run stores them)
HELDOUT = 5
ENV = "ioc_envs/ConstrainedLQ-v0"


def grid_tasks() -> list[Task]:
    """One task for every system and (sigma_u, sigma_0) cell of P2 §6.1."""
    out = []
    for system in SYSTEMS:
        for i, sigma_u in enumerate(SIGMA_GRID):
            for j, sigma_x0 in enumerate(SIGMA_GRID):
                task = Task(name=f"p2-{system}-u{i:02d}-x{j:02d}", env_id=ENV, env_kwargs={"system": system},
                            sigma_u=sigma_u, sigma_x0=sigma_x0, heldout=HELDOUT, metrics=("input_error",),
                            description=f"P2 §6: {system}, sigma_u = {sigma_u:g}, sigma_0 = {sigma_x0:g}")
                out.append(task)
    return out


def _methods(sigma_u: float, sigma_x0: float) -> list[MethodEntry]:
    """Methods 1-3 of P2 with the noise model of the cell."""
    configs = {"kkt-relaxed": {}, "kkt-ml": {"sigma_u": sigma_u},
               "kkt-ml-x0": {"sigma_u": sigma_u, "sigma_x0": sigma_x0}}
    return [MethodEntry.resolve(name, config=configs[name]) for name in METHODS]


def run(out: pathlib.Path, *, trials: int | None = None, store: pathlib.Path | None = None,
        workers: int = 1) -> list[pathlib.Path]:
    """Compute the missing runs of the P2 study into ``store`` and write its figures into ``out``."""
    trials = DEFAULT_TRIALS if trials is None else trials
    store = pathlib.Path(store or out / "p2.sqlite")
    cells = grid_tasks()
    runs = [RunSpec(task, entry, seed) for task in cells
            for entry in _methods(task.sigma_u, task.sigma_x0) for seed in range(trials)]
    task_of = {task.name: task for task in cells}
    summary = execute_runs(runs, store, tasks=cells, workers=workers, name="p2")
    print(summary)
    keys = {r.key for r in runs}
    with Store(store) as db:
        records = [{"system": task_of[r.task].kwargs["system"], "method": r.method,
                    "sigma_u": task_of[r.task].sigma_u, "sigma_x0": task_of[r.task].sigma_x0,
                    "trial": r.seed, "status": r.status,
                    "error": r.metrics.get("input_error") if r.ok else None, "fit_seconds": r.fit_seconds}
                   for r in db.records(keys=keys)]
    return write_all(records, pathlib.Path(out))
