"""``ioc-bench quick``: every quick task x every estimator that supports it, in minutes.

The quick tasks are the registered tasks with ``Task.quick`` set (all but those whose runs
take seconds, such as the pendulum's infinite-horizon expert).

1. **Probe** — two runs of each estimator (seeds 0 and 1 on its first supported task; the
   first also pays imports and first compilations) under a short time limit
   (``max_run_seconds``; probes that failed before are tried again).  Estimators that cannot
   be loaded, support no task, or whose probe times out or takes longer than
   ``max_run_seconds`` are left out.
2. **Budget** — the remaining estimators are admitted cheapest first while the estimated
   wall time (faster probe time x their runs / workers) fits into what is left of ``budget``
   seconds after the probes.
3. **Sweep** — the admitted estimators on all their tasks for ``seeds`` seeds (the probes
   are the first runs of it), per-run limit ``4 x max_run_seconds`` (at least 10 s); a run
   that fails or hangs is recorded and the rest goes on.  When the budget is spent anyway
   (runs slower than their probe), the remaining runs are left for the next ``quick``.
4. The comparison table is printed and the leaderboard written; both say what was left out
   and why.

Everything goes to a store (default ``results/quick.sqlite``), so running it again only
computes what is missing.
"""

from __future__ import annotations

import dataclasses
import pathlib
import time
from collections.abc import Callable

import numpy as np
import yaml

import eval.tasks as task_registry
import methods
from eval import report, tables
from eval.runner import execute_runs, plan_runs, run_sweep
from eval.runs import RunSpec
from eval.store import TIMEOUT, Store
from eval.sweep_config import MethodEntry, Sweep

__all__ = ["QuickResult", "quick"]


@dataclasses.dataclass
class QuickResult:
    """What ``quick`` did: included labels, left-out methods with reasons, outputs."""

    included: list[str]
    excluded: dict[str, str]
    table: str
    html: pathlib.Path | None
    md: pathlib.Path | None
    seconds: float


def _entries(excluded: dict[str, str]) -> list[MethodEntry]:
    out = []
    for name in methods.names():
        try:
            out.append(MethodEntry.resolve(name))
        except Exception as exc:  # noqa: BLE001 - a broken third-party estimator must not stop quick
            excluded[name] = f"cannot be loaded: {type(exc).__name__}: {exc}"
    return out


def _probe(entries, supported, db, tasks, excluded, *, workers, seeds, max_run_seconds, budget, progress):
    """Estimated sweep seconds per estimator, and the budget left after probing.

    The first run of an estimator in a worker also pays its imports and first compilations
    (torch, CasADi functions, cvxpy canonicalisation), so a second probe (seed 1, the next run
    of the sweep anyway) measures the steady-state cost; an estimator is charged the faster of
    its two probes.  Either probe over ``max_run_seconds`` leaves it out.
    """
    spent, seconds = 0.0, {}
    for seed in range(min(seeds, 2)):
        probes = [RunSpec(supported[e.label][0], e, seed) for e in entries if e.label not in excluded]
        if not probes:
            break
        summary = execute_runs(probes, db, tasks=tasks, workers=workers, time_limit=max_run_seconds,
                               retry_failed=True, progress=progress, source="<ioc-bench quick: probes>",
                               name="probe")
        spent += summary.seconds
        stored = {r.key: r for r in db.records(keys=[p.key for p in probes])}
        for probe in probes:
            rec, label = stored[probe.key], probe.method.label
            if rec.status == TIMEOUT or (rec.run_seconds or 0.0) > max_run_seconds:
                excluded[label] = f"probe run took more than {max_run_seconds:g} s"
            else:
                seconds[label] = min(seconds.get(label, np.inf), rec.run_seconds or 0.0)
    costs = {label: t * len(supported[label]) * seeds / workers for label, t in seconds.items()
             if label not in excluded}
    return costs, budget - spent


def quick(store="results/quick.sqlite", out="reports/quick", *, workers: int = 2, seeds: int = 10,
          max_run_seconds: float = 5.0, budget: float = 100.0, progress: bool = True,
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
    max_run_seconds : float
        Estimators whose probe run takes longer are left out.
    budget : float
        Wall-time budget in seconds of the probes and the sweep together.
    echo : callable
        Where progress messages go.
    """
    start = time.perf_counter()
    tasks = [t for t in task_registry.all_tasks() if t.quick]
    excluded: dict[str, str] = {}
    supported: dict[str, list] = {}
    entries = []
    for entry in _entries(excluded):
        ok = [t for t in tasks if t.unsupported_reason(entry.estimator) is None]
        if ok:
            entries.append(entry)
            supported[entry.label] = ok
        else:
            excluded[entry.label] = "supports none of the tasks"

    with Store(store) as db:
        echo(f"probing {len(entries)} estimators (two runs each, limit {max_run_seconds:g} s)")
        costs, left = _probe(entries, supported, db, tasks, excluded, workers=workers, seeds=seeds,
                             max_run_seconds=max_run_seconds, budget=budget, progress=progress)
        admitted, total = [], 0.0
        for label in sorted(costs, key=costs.get):
            if total + costs[label] <= left:
                admitted.append(label)
                total += costs[label]
            else:
                excluded[label] = (f"over the quick budget (estimated {costs[label]:.0f} s > "
                                   f"{left - total:.0f} s left)")
        chosen = [e for e in entries if e.label in admitted]
        for label, reason in sorted(excluded.items()):
            echo(f"left out {label}: {reason}")
        if not chosen:
            echo("no estimator fits the quick budget")
            return QuickResult([], excluded, "", None, None, time.perf_counter() - start)

        limit = max(10.0, 4 * max_run_seconds)
        text = yaml.safe_dump({"name": "quick", "tasks": [t.name for t in tasks], "seeds": seeds,
                               "methods": [e.name for e in chosen], "time_limit": limit}, sort_keys=False)
        sweep = Sweep(tasks, chosen, range(seeds), limit, "quick", "<ioc-bench quick>", text)
        summary = run_sweep(sweep, db, workers=workers, progress=progress, budget=max(left, 1.0))
        echo(str(summary))
        labels, keys = [e.label for e in chosen], [r.key for r in plan_runs(sweep)[0]]
        table = tables.render(db, keys=keys)
        notes = [f"Left out of this quick run: {label} ({reason})." for label, reason in sorted(excluded.items())]
        if summary.not_run:
            notes.append(f"{summary.not_run} runs did not fit into the {budget:g} s budget; running "
                         "ioc-bench quick again computes them.")
        html, md = report.build(db, out, keys=keys, title="ioc-bench quick leaderboard", notes=notes)
    return QuickResult(labels, excluded, table, html, md, time.perf_counter() - start)
