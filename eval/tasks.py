"""Benchmark tasks: named, versioned, frozen recipes (DESIGN.md §5).

A :class:`Task` fixes everything a run needs besides the method and the seed: the env and
its keyword arguments, how the data are generated (number of demonstrations, the noise of
P2-3, the demonstrator: the exact expert or the env's misspecified one), the held-out
initial states the fit is evaluated on, and the metrics reported.  Two runs with the same
task, method, configuration and seed compute the same numbers.

Seeds: a run seed ``s`` gives the data seed ``derive_seed(s, "data")`` and the estimator seed
``derive_seed(s, "fit")``.  The data seed does not depend on the method, so every method of a
sweep sees the same demonstrations for the same seed, nor on the noise level, so tasks that
differ only in ``sigma_u``/``sigma_x0`` share z(0) and the noise draws (common random numbers,
see :meth:`ioc_envs.EnvParams.demonstrations`); the same holds across demonstrators.  The
held-out states come from their own fixed seed and are the same for every run of the task,
and the reference they are scored against is always the exact expert (the env's truth).

Adding tasks (other modules, later issues, third-party packages)::

    from eval.tasks import Task, register
    register(Task(name="pendulum-clean", env_id="ioc_envs/Pendulum-v0", n_demos=1,
                  description="P1 §3 pendulum, noise-free"))

Built-in tasks live in the modules listed in :data:`SUITES` (one per env, imported on first
lookup); a third-party package exposes a module (or a Task or a list of Tasks) under the
entry-point group ``ioc_bench.tasks``.  Change a task's recipe only together with its
``version``: the store refuses a changed definition under an old name and version.

A task with another data kind (ratings, requirement logs) subclasses :class:`Task`, sets
``data_kind`` and overrides :meth:`Task.data`.
"""

from __future__ import annotations

import dataclasses
import functools
import hashlib
import importlib
import json
import math
from importlib import metadata
from typing import Any, ClassVar

import numpy as np

import ioc_envs
from eval.evaluate import METRICS
from ioc_envs import DEMONSTRATORS, ConfigError, UnknownNameError

__all__ = ["Task", "SUITES", "ENTRY_POINT_GROUP", "register", "get", "names", "all_tasks",
           "derive_seed", "canonical_json", "FrozenDict", "freeze", "thaw"]

ENTRY_POINT_GROUP = "ioc_bench.tasks"

#: modules whose import registers built-in tasks (one module per env)
SUITES: tuple[str, ...] = ("eval.suites.constrained_lq", "eval.suites.lqr", "eval.suites.manipulation",
                           "eval.suites.pendulum", "eval.suites.driving", "eval.suites.gait")

_TASKS: dict[str, Task] = {}
_loaded = False

_STREAMS = {"data": 0, "fit": 1}


def canonical_json(obj: Any) -> str:
    """Canonical JSON (sorted keys, no spaces, no NaN) used for run keys and definitions."""
    return json.dumps(obj, sort_keys=True, separators=(",", ":"), allow_nan=False)


def derive_seed(seed: int, stream: str) -> int:
    """Seed of one random stream (``"data"`` or ``"fit"``) of run seed ``seed``."""
    return int(np.random.SeedSequence([int(seed), _STREAMS[stream]]).generate_state(1)[0])


class FrozenDict(tuple):
    """A dict frozen to its sorted ``(key, value)`` pairs (hashable, picklable)."""


def freeze(value):
    """JSON-like value -> hashable equivalent (dicts become :class:`FrozenDict`, lists tuples)."""
    if isinstance(value, dict):
        return FrozenDict(sorted((str(k), freeze(v)) for k, v in value.items()))
    if isinstance(value, (list, tuple)):
        return tuple(freeze(v) for v in value)
    if isinstance(value, np.generic):
        return value.item()
    return value


def thaw(value):
    """Inverse of :func:`freeze` (tuples become lists)."""
    if isinstance(value, FrozenDict):
        return {k: thaw(v) for k, v in value}
    if isinstance(value, tuple):
        return [thaw(v) for v in value]
    return value


def _check_int(name: str, value, minimum: int) -> int:
    if not isinstance(value, (int, np.integer)) or isinstance(value, bool) or value < minimum:
        raise ConfigError(f"task {name} must be an integer >= {minimum}, got {value!r}")
    return int(value)


def _check_sigma(name: str, value) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float, np.floating)) \
            or not math.isfinite(value) or value < 0:
        raise ConfigError(f"task {name} must be a finite non-negative number, got {value!r}")
    return float(value)


@dataclasses.dataclass(frozen=True)
class Task:
    """A named, versioned benchmark recipe.

    Parameters
    ----------
    name : str
        Unique name, e.g. ``"lq-linear-noisy"`` (no whitespace).
    env_id : str
        Env id, e.g. ``"ioc_envs/ConstrainedLQ-v0"``.
    env_kwargs : dict
        Keyword arguments of the env (JSON values); stored as sorted pairs, see :attr:`kwargs`.
        The env's parameter class checks them when the task first builds it
        (:meth:`env_params`, which every use of the task's env, spec or data goes through);
        making, registering and listing tasks loads no env module (``ioc-bench tasks``
        starts fast), the env id and data kind are checked against the env's declaration
        (:func:`ioc_envs.env_info`) at once.
    version : int
        Bump it whenever the recipe changes.
    n_demos : int
        Demonstrations per run.
    sigma_u, sigma_x0 : float
        Input and initial-state noise of the demonstrations (P2-3b, P2-3a).
    demonstrator : {"exact", "misspecified"}
        Who makes the demonstrations (:meth:`ioc_envs.EnvParams.demonstrator`): the exact
        expert, or the env's misspecified synthetic human (data outside the estimators' model
        class, DESIGN.md §4).  Part of the definition when not ``"exact"``, so tasks defined
        before the field existed keep their definition.  Interactive estimators (DAgger) query
        the exact expert and are not run on misspecified tasks.
    heldout : int
        Number of held-out evaluation initial states.
    heldout_seed : int
        Seed of the held-out states (fixed per task).
    metrics : tuple of str
        Metric names of :mod:`eval.evaluate` reported for the task; the first is the primary
        one (default of tables and the leaderboard, so it must be lower-is-better).
    description : str
        One line for ``ioc-bench tasks``.
    quick : bool
        Whether ``ioc-bench quick`` includes the task (False for tasks whose runs take
        seconds, e.g. infinite-horizon experts); not part of the recipe's definition.
    """

    data_kind: ClassVar[str] = "demonstrations"

    name: str
    env_id: str
    env_kwargs: Any = dataclasses.field(default_factory=dict)
    version: int = 1
    n_demos: int = 1
    sigma_u: float = 0.0
    sigma_x0: float = 0.0
    demonstrator: str = "exact"
    heldout: int = 20
    heldout_seed: int = 12345
    metrics: tuple[str, ...] = ("input_error", "param_error", "regret", "state_error", "constraint_violations")
    description: str = ""
    quick: bool = True

    def __post_init__(self):
        if not isinstance(self.name, str) or not self.name or any(c.isspace() for c in self.name):
            raise ConfigError(f"task name must be a non-empty string without whitespace, got {self.name!r}")
        kwargs = thaw(self.env_kwargs) if isinstance(self.env_kwargs, FrozenDict) else self.env_kwargs
        if not isinstance(kwargs, dict):
            raise ConfigError(f"task {self.name}: env_kwargs must be a mapping, got {self.env_kwargs!r}")
        object.__setattr__(self, "env_kwargs", freeze(kwargs))
        # unknown env -> typed error now, from its declaration (no env module loaded); the id is stored
        # with its namespace.  The keywords are the env's to check, in env_params().
        info = ioc_envs.env_info(self.env_id)
        object.__setattr__(self, "env_id", info.id)
        if self.data_kind not in info.data_kinds:
            raise ConfigError(f"task {self.name}: {self.env_id} generates {list(info.data_kinds)}, not "
                              f"{self.data_kind!r}")
        object.__setattr__(self, "version", _check_int("version", self.version, 1))
        object.__setattr__(self, "n_demos", _check_int("n_demos", self.n_demos, 1))
        object.__setattr__(self, "heldout", _check_int("heldout", self.heldout, 1))
        object.__setattr__(self, "heldout_seed", _check_int("heldout_seed", self.heldout_seed, 0))
        object.__setattr__(self, "sigma_u", _check_sigma("sigma_u", self.sigma_u))
        object.__setattr__(self, "sigma_x0", _check_sigma("sigma_x0", self.sigma_x0))
        if self.demonstrator not in DEMONSTRATORS:
            raise ConfigError(f"task {self.name}: unknown demonstrator {self.demonstrator!r}; "
                              f"valid: {list(DEMONSTRATORS)}")
        metrics = (self.metrics,) if isinstance(self.metrics, str) else tuple(self.metrics)
        unknown = [m for m in metrics if m not in METRICS]
        if not metrics or unknown:
            raise ConfigError(f"task {self.name}: unknown metric(s) {unknown or metrics}; "
                              f"available: {sorted(METRICS)}")
        if not METRICS[metrics[0]].lower_is_better:
            raise ConfigError(f"task {self.name}: the primary metric {metrics[0]!r} is higher-is-better; "
                              "tables and leaderboards rank by the primary metric, so list a lower-is-better "
                              "one first")
        object.__setattr__(self, "metrics", metrics)

    # ------------------------------------------------------------------ derived
    @property
    def kwargs(self) -> dict[str, Any]:
        """The env keyword arguments as a dict (tuples back to lists)."""
        return thaw(self.env_kwargs)

    @property
    def primary_metric(self) -> str:
        return self.metrics[0]

    def definition(self) -> dict[str, Any]:
        """JSON description of the recipe (stored with every run, compared on resume)."""
        out = {f.name: getattr(self, f.name) for f in dataclasses.fields(self) if f.name != "quick"}
        if self.demonstrator == "exact":   # the default: definitions from before the field are unchanged
            del out["demonstrator"]
        out["env_kwargs"] = self.kwargs
        out["metrics"] = list(self.metrics)
        out["data_kind"] = self.data_kind
        return out

    @property
    def fingerprint(self) -> str:
        """Hash of :meth:`definition`."""
        return hashlib.sha256(canonical_json(self.definition()).encode()).hexdigest()[:16]

    def env_params(self) -> ioc_envs.EnvParams:
        """The env's parameters for :attr:`kwargs`.

        Raises
        ------
        ConfigError
            If the env does not take these keyword arguments or values.
        """
        return ioc_envs.params(self.env_id, **self.kwargs)

    def spec(self) -> ioc_envs.ProblemSpec:
        return self.env_params().spec()

    def heldout_states(self) -> np.ndarray:
        """The held-out evaluation initial states, shape (heldout, n_x)."""
        return ioc_envs.initial_states(self.env_id, self.heldout, seed=self.heldout_seed, **self.kwargs)

    def data(self, seed: int) -> list:
        """The training data of run seed ``seed`` (demonstrations of the noise model P2-3)."""
        return self._demonstrations(seed, self.sigma_u, self.sigma_x0)

    def demonstrator_behaviour(self, seed: int) -> list:
        """The noise-free behaviour behind :meth:`data`: the same demonstrator from the same z(0).

        Evaluation only (e.g. which true constraints the demonstrations touch); estimators get
        :meth:`data`.
        """
        return self._demonstrations(seed, 0.0, 0.0)

    def _demonstrations(self, seed: int, sigma_u: float, sigma_x0: float) -> list:
        return list(_demonstrations(self, seed, sigma_u, sigma_x0))

    def unsupported_reason(self, estimator_cls) -> str | None:
        """Why estimator class ``estimator_cls`` cannot run on this task, or None."""
        if estimator_cls.data_kind != self.data_kind:
            return (f"{estimator_cls.name} learns from {estimator_cls.data_kind!r}, task {self.name} "
                    f"provides {self.data_kind!r}")
        if getattr(estimator_cls, "interactive", False) and self.demonstrator != "exact":
            return (f"{estimator_cls.name} queries the exact expert interactively; task {self.name} is "
                    f"demonstrated by the {self.demonstrator} demonstrator")
        return estimator_cls.unsupported_reason(self.spec())


# ---------------------------------------------------------------------- registry
def register(task: Task, *, replace: bool = False) -> Task:
    """Add ``task`` to the registry and return it.

    Raises
    ------
    ConfigError
        If it is not a :class:`Task`, or another definition already has its name (pass
        ``replace=True`` to overwrite deliberately).
    """
    if not isinstance(task, Task):
        raise ConfigError(f"only Task instances can be registered, got {task!r}")
    old = _TASKS.get(task.name)
    if old is not None and old != task and not replace:
        raise ConfigError(f"a different task named {task.name!r} is already registered")
    _TASKS[task.name] = task
    return task


def _load_builtin() -> None:
    global _loaded
    if _loaded:
        return
    _loaded = True
    for module in SUITES:
        importlib.import_module(module)
    for ep in metadata.entry_points(group=ENTRY_POINT_GROUP):
        obj = ep.load()
        if isinstance(obj, Task):
            register(obj)
        elif isinstance(obj, (list, tuple)):
            for task in obj:
                register(task)
        # a module entry point registers its tasks on import (ep.load() did it)


def names() -> list[str]:
    """Names of all registered tasks, sorted."""
    _load_builtin()
    return sorted(_TASKS)


def get(name: str) -> Task:
    """The task registered as ``name``."""
    _load_builtin()
    if name not in _TASKS:
        raise UnknownNameError(f"unknown task {name!r}; available: {sorted(_TASKS)}")
    return _TASKS[name]


def all_tasks() -> list[Task]:
    """Every registered task, sorted by name."""
    return [get(n) for n in names()]


@functools.lru_cache(maxsize=4)
def _demonstrations(task: Task, seed: int, sigma_u: float, sigma_x0: float) -> tuple:
    """Demonstrations of a run, cached: a run asks for its data and, to score identified
    constraints, for the noise-free behaviour behind them — one solve on noise-free tasks."""
    return tuple(ioc_envs.demonstrations(task.env_id, task.n_demos, seed=derive_seed(seed, "data"), sigma_u=sigma_u,
                                         sigma_x0=sigma_x0, demonstrator=task.demonstrator, **task.kwargs))
