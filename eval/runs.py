"""One run of a sweep: (task, method, config, seed) -> a :class:`~eval.store.RunRecord`.

:func:`execute` is what a worker does — generate the task's data for the seed, fit the
estimator, evaluate the result with :func:`eval.evaluate.evaluate` — and it never raises for
a failure of the method: an exception becomes status ``error`` (``unsupported`` for
:class:`ioc_envs.UnsupportedProblemError`) with its traceback, a failed solver status is
kept as the estimator reported it.  The backends add ``timeout`` and ``crashed``.

The run key is the hash of the canonical JSON of (task name, task version, method name,
configuration, seed, package version); the display label is not part of it.  Besides the
fit's wall time (``fit_seconds``) a record keeps the CPU seconds of the fit in
``details["fit_cpu_seconds"]`` (the compute axis of :mod:`eval.budget_curves`).
"""

from __future__ import annotations

import dataclasses
import hashlib
import random
import sys
import time
import traceback

import numpy as np

from eval.evaluate import evaluate
from eval.provenance import package_version
from eval.store import ERROR, UNSUPPORTED, RunRecord, jsonable
from eval.sweep_config import MethodEntry
from eval.tasks import Task, canonical_json, derive_seed
from ioc_envs import UnsupportedProblemError

__all__ = ["RunSpec", "execute", "failure", "stored_params"]

_MAX_ERROR_CHARS = 4000


@dataclasses.dataclass(frozen=True)
class RunSpec:
    """Everything a worker needs for one run (picklable; the estimator class travels with it)."""

    task: Task
    method: MethodEntry
    seed: int
    package_version: str = dataclasses.field(default_factory=package_version)

    @property
    def key(self) -> str:
        """Deterministic run key (32 hex digits)."""
        identity = {"task": self.task.name, "task_version": self.task.version, "method": self.method.name,
                    "config": self.method.kwargs, "seed": self.seed, "package_version": self.package_version}
        return hashlib.sha256(canonical_json(identity).encode()).hexdigest()[:32]

    def record(self, status: str, **fields) -> RunRecord:
        """A :class:`RunRecord` of this run with the given status and fields."""
        return RunRecord(key=self.key, task=self.task.name, task_version=self.task.version,
                         method=self.method.name, label=self.method.label, config=self.method.kwargs,
                         seed=self.seed, status=status, package_version=self.package_version, **fields)


def failure(run: RunSpec, status: str, error: str, seconds: float | None = None) -> RunRecord:
    """Record of a run that produced no result (timeout, crash)."""
    return run.record(status, error=error, run_seconds=seconds)


def _seed_globals(seed: int) -> None:
    """Seed the global generators too, so an estimator that (wrongly) uses them stays reproducible."""
    random.seed(seed)
    np.random.seed(seed % 2**32)
    if "torch" in sys.modules:  # the CPU generator directly: torch.manual_seed costs ~1 ms
        sys.modules["torch"].random.default_generator.manual_seed(seed)


def stored_params(result) -> dict:
    """The learned parameters as stored: ``theta`` by parameter name (the spec's order), the rest as JSON."""
    params = jsonable(result.params)
    if "theta" in result.params:
        names = result.problem.param_names
        theta = np.asarray(result.params["theta"], dtype=float).reshape(-1)
        params["theta"] = dict(zip(names, theta.tolist())) if len(theta) == len(names) else theta.tolist()
    return params


def execute(run: RunSpec) -> RunRecord:
    """Generate the data, fit, evaluate; never raises for a failing method."""
    start = time.perf_counter()
    fit_seed = derive_seed(run.seed, "fit")
    _seed_globals(fit_seed)
    try:
        data = run.task.data(run.seed)   # no truth in it: no rewards, the spec's family only
        estimator = run.method.estimator(**run.method.kwargs)  # validated by MethodEntry.resolve
        # an interactive estimator (DAgger) queries the task's exact expert, and only it gets one
        oracle = {"oracle": run.task.env_params().expert()} if estimator.interactive else {}
        cpu = time.process_time()
        result = estimator.fit(run.task.spec(), data, seed=fit_seed, **oracle)
        cpu = time.process_time() - cpu   # every thread of the worker: the compute a fit took
        fields = {"params": stored_params(result), "data_used": jsonable(result.data_used),
                  "fit_seconds": result.fit_seconds,
                  "details": {"diagnostics": jsonable(result.diagnostics), "fit_cpu_seconds": cpu,
                              "identified_constraints": list(result.identified_labels),
                              "active_constraints": list(result.active_constraints)}}
        if result.ok:
            metrics, details = evaluate(result, run.task, seed=run.seed)
            fields["metrics"] = metrics
            fields["details"].update(details)
        else:
            fields["error"] = str(result.diagnostics.get("error", f"{run.method.name} returned status "
                                                                  f"{result.status!r}"))
        status = result.status
    except UnsupportedProblemError as exc:
        status, fields = UNSUPPORTED, {"error": str(exc)}
    except Exception:  # noqa: BLE001 - the run boundary: any failure of a method is a result
        status, fields = ERROR, {"error": traceback.format_exc()[-_MAX_ERROR_CHARS:]}
    return run.record(status, run_seconds=time.perf_counter() - start, **fields)
