"""Seconds per run of every registered estimator on the quick tasks: the cost classes of ``ioc-bench quick``.

``eval.quick.COST_CLASSES`` declares a cost class per built-in estimator, measured once with
this script (not at every ``quick``, so that which estimators run never depends on the load
of the machine).  Run it again after an estimator got much faster or slower, and update the
table by hand::

    python benchmarks/bench_quick_costs.py [--seeds 2] [--workers 2] [--time-limit 120]

Prints, per estimator, the median and maximum run time (data generation, fit and evaluation,
as ``run_seconds`` of the store) over the quick tasks it supports and the class those imply
(:func:`eval.quick.cost_class_of`), next to the declared class.
"""

from __future__ import annotations

import argparse
import pathlib
import tempfile

import numpy as np

import eval.tasks as task_registry
import methods
from eval.quick import COST_CLASSES, cost_class_of
from eval.runner import run_sweep
from eval.store import Store
from eval.sweep_config import MethodEntry, Sweep


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, default=2)
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--time-limit", type=float, default=120.0)
    parser.add_argument("--method", action="append", help="only these estimators (repeatable)")
    args = parser.parse_args()
    tasks = [t for t in task_registry.all_tasks() if t.quick]
    entries = [MethodEntry.resolve(name) for name in (args.method or methods.names())]
    with tempfile.TemporaryDirectory() as tmp:
        store = pathlib.Path(tmp) / "costs.sqlite"
        sweep = Sweep(tasks, entries, range(args.seeds), args.time_limit, "quick-costs", "<bench_quick_costs>", "")
        print(run_sweep(sweep, store, workers=args.workers, progress=False))
        with Store(store) as db:
            records = db.records()
    print(f"{'estimator':20s} {'runs':>5s} {'median s':>9s} {'max s':>9s}  measured  declared")
    for entry in entries:
        seconds = [r.run_seconds for r in records if r.label == entry.label and r.run_seconds is not None]
        if not seconds:
            print(f"{entry.label:20s} {0:5d}  (supports no quick task)")
            continue
        median, worst = float(np.median(seconds)), float(np.max(seconds))
        print(f"{entry.label:20s} {len(seconds):5d} {median:9.2f} {worst:9.2f}  {cost_class_of(median):8s}  "
              f"{COST_CLASSES.get(entry.name, '-')}")


if __name__ == "__main__":
    main()
