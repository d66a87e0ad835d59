"""``ioc-bench quick``: every quick task x every estimator of the admitted cost classes.

The quick tasks are the registered tasks with ``Task.quick`` set (all but those whose runs
take seconds, such as the pendulum's infinite-horizon expert).

Which estimators run is decided from **declared cost classes**, never from timing probes,
so that the same command gives the same table on any machine and under any load:

* a built-in estimator's class is in :data:`COST_CLASSES`, measured once with
  ``benchmarks/bench_quick_costs.py`` (median seconds of one run — data generation, fit and
  evaluation — over the quick tasks; :data:`COST_LIMITS` turns seconds into a class);
* a third-party estimator declares its own as the class attribute ``cost_class``
  (``"fast"``, ``"medium"`` or ``"slow"``); one that declares none is left out, saying so.

``quick`` runs the estimators whose class is in ``classes`` (default :data:`QUICK_CLASSES`,
i.e. everything but ``slow``: GAIL, AIRL and DAgger train for tens of seconds per run) on
every quick task they support for ``seeds`` seeds, with a per-run time limit (a run that
fails or hangs is recorded with its status and the rest goes on), prints the comparison
table and writes the leaderboard; both say what was left out and why.

Everything goes to a store (default ``results/quick.sqlite``), so running it again only
computes what is missing.
"""

from __future__ import annotations

import dataclasses
import math
import pathlib
import time
from collections.abc import Callable, Sequence

import yaml

import eval.tasks as task_registry
import methods
from eval import report, tables
from eval.runner import plan_runs, run_sweep
from eval.store import Store
from eval.sweep_config import MethodEntry, Sweep
from ioc_envs import ConfigError

__all__ = ["QuickResult", "quick", "COST_CLASSES", "COST_LIMITS", "QUICK_CLASSES", "cost_class",
           "cost_class_of", "DEFAULT_TIME_LIMIT"]

#: upper limit of the median wall seconds per run of each cost class, in order (as measured on the
#: loaded 2-core development machine, where runs take about three times as long as on an idle one)
COST_LIMITS = {"fast": 2.0, "medium": 20.0, "slow": math.inf}
#: the classes ``ioc-bench quick`` runs unless told otherwise
QUICK_CLASSES = ("fast", "medium")
#: per-run time limit of ``quick`` in seconds (far above any medium run: a hang, not a slow run)
DEFAULT_TIME_LIMIT = 120.0
#: built-in estimators, measured once with benchmarks/bench_quick_costs.py --workers 2 (--seeds 2; the
#: deep baselines --seeds 1 --time-limit 60) on 2026-12-18, median seconds per run in the comments
COST_CLASSES = {
    "kkt-relaxed": "fast",          # 0.43
    "maxent-sampled": "fast",       # 0.42
    "kkt-ml": "fast",               # 0.48
    "kkt-finite-horizon": "fast",   # 0.53
    "kkt-ml-x0": "fast",            # 0.56
    "maxent-local": "fast",         # 0.59
    "shortest-path": "fast",        # 0.76
    "riccati-ml": "fast",           # 0.80 (LQR tasks only)
    "feature-matching": "fast",     # 0.82
    "riccati-convex": "fast",       # 1.26 (LQR tasks only)
    "ml-finite-horizon": "fast",    # 1.96
    "guided-cost": "medium",        # 2.75
    "bc": "medium",                 # 13.3
    "gail": "slow",                 # 58 (runs at the 60 s limit)
    "airl": "slow",                 # > 60 (timed out)
    "dagger": "slow",               # > 60 (timed out)
    # classed by their fits alone, measured with benchmarks/bench_kalman_inverse.py (30 min of
    # driving) and the P3 collection; the quick task driving-driver3-task1-quick (3 min) takes
    # about 1 s of CPU per run with II and III, 3.7 s with I
    "kalman-inverse-i": "medium",   # 3.5 (fit)
    "kalman-inverse-ii": "fast",    # 0.66 (fit)
    "kalman-inverse-iii": "fast",   # 0.37 (fit)
    "ratings-reward": "slow",       # 108 (collecting the 512 rated sets of Table P3-2)
}


def cost_class_of(seconds: float) -> str:
    """The cost class of a median run time in seconds (:data:`COST_LIMITS`)."""
    return next(name for name, limit in COST_LIMITS.items() if seconds <= limit)


def cost_class(name: str, estimator_cls) -> str | None:
    """The declared cost class of estimator ``name``: its ``cost_class`` attribute, else :data:`COST_CLASSES`.

    Raises
    ------
    ConfigError
        If the estimator declares a class that is not one of :data:`COST_LIMITS`.
    """
    declared = getattr(estimator_cls, "cost_class", None) or COST_CLASSES.get(name)
    if declared is not None and declared not in COST_LIMITS:
        raise ConfigError(f"estimator {name!r} declares cost class {declared!r}; one of {list(COST_LIMITS)}")
    return declared


@dataclasses.dataclass
class QuickResult:
    """What ``quick`` did: included labels, left-out methods with reasons, outputs."""

    included: list[str]
    excluded: dict[str, str]
    table: str
    html: pathlib.Path | None
    md: pathlib.Path | None
    seconds: float


def _choose(tasks, classes: Sequence[str]) -> tuple[list[MethodEntry], dict[str, str]]:
    """The estimators of the admitted cost classes that support a quick task, and why the others not."""
    chosen, excluded = [], {}
    for name in methods.names():
        try:
            entry = MethodEntry.resolve(name)
            declared = cost_class(name, entry.estimator)
        except Exception as exc:  # noqa: BLE001 - a broken third-party estimator must not stop quick
            excluded[name] = f"cannot be loaded: {type(exc).__name__}: {exc}"
            continue
        if not any(t.unsupported_reason(entry.estimator) is None for t in tasks):   # no class would admit it
            excluded[name] = "supports none of the quick tasks"
        elif declared is None:
            excluded[name] = "declares no cost class (class attribute cost_class = 'fast', 'medium' or 'slow')"
        elif declared not in classes:
            excluded[name] = f"cost class {declared!r}; run it with ioc-bench sweep, or quick --classes {declared}"
        else:
            chosen.append(entry)
    return chosen, excluded


def quick(store="results/quick.sqlite", out="reports/quick", *, workers: int = 2, seeds: int = 10,
          classes: Sequence[str] = QUICK_CLASSES, time_limit: float = DEFAULT_TIME_LIMIT, progress: bool = True,
          echo: Callable[[str], None] = print) -> QuickResult:
    """Run the quick comparison (see the module docstring) and write its report.

    Parameters
    ----------
    store, out : path
        Results store and report directory.
    workers : int
        Local worker processes.
    seeds : int
        Seeds per (task, method).
    classes : sequence of str
        Cost classes to run (of :data:`COST_LIMITS`).
    time_limit : float
        Per-run limit in seconds; a slower run is recorded as ``timeout``.
    echo : callable
        Where progress messages go.

    Raises
    ------
    ConfigError
        An unknown cost class.
    """
    unknown = sorted(set(classes) - set(COST_LIMITS))
    if unknown:
        raise ConfigError(f"unknown cost class(es) {unknown}; choose from {list(COST_LIMITS)}")
    start = time.perf_counter()
    tasks = [t for t in task_registry.all_tasks() if t.quick]
    chosen, excluded = _choose(tasks, classes)
    for label, reason in sorted(excluded.items()):
        echo(f"left out {label}: {reason}")
    if not chosen:
        echo(f"no estimator of the cost classes {list(classes)} supports a quick task")
        return QuickResult([], excluded, "", None, None, time.perf_counter() - start)
    with Store(store) as db:
        text = yaml.safe_dump({"name": "quick", "tasks": [t.name for t in tasks], "seeds": seeds,
                               "methods": [e.name for e in chosen], "time_limit": time_limit}, sort_keys=False)
        sweep = Sweep(tasks, chosen, range(seeds), time_limit, "quick", "<ioc-bench quick>", text)
        summary = run_sweep(sweep, db, workers=workers, progress=progress)
        echo(str(summary))
        planned = plan_runs(sweep)[0]
        labels, keys, swept = [e.label for e in chosen], [r.key for r in planned], {r.task.name for r in planned}
        by_metric: dict[str, list[str]] = {}     # one table per primary metric: P2-19 error, P4 error, ...
        for t in tasks:
            if t.name in swept:
                by_metric.setdefault(t.metrics[0], []).append(t.name)
        groups = sorted(by_metric.items(), key=lambda group: -len(group[1]))     # the largest table first
        table = "\n".join(tables.render(db, keys=keys, tasks=names, metric=metric) for metric, names in groups)
        notes = [f"Left out of this quick run: {label} ({reason})." for label, reason in sorted(excluded.items())]
        html, md = report.build(db, out, keys=keys, title="ioc-bench quick leaderboard", notes=notes)
    return QuickResult(labels, excluded, table, html, md, time.perf_counter() - start)
