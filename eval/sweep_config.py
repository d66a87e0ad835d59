"""Sweeps: tasks x methods x seeds, from a YAML file or built in Python.

A sweep file (``yaml.safe_load``; every error names the file, the line and the key)::

    name: lq-comparison            # optional, for reports
    tasks: [lq-linear-clean, lq-nonlinear-noisy]     # registered task names, or: all
    methods:                       # registered names, "module:Class", or {name, label, config}
      - kkt-relaxed
      - name: kkt-relaxed
        label: kkt-relaxed (tol 1e-6)
        config: {active_tol: 1.0e-6}   # write floats with a dot: YAML reads 1e-6 as a string
      - name: gail                 # a budget series: one entry per value of one config key,
        budgets: {total_timesteps: [10000, 30000, 100000]}   # labelled "gail [total_timesteps=10000]" ...
    seeds: 10                      # a count (seeds 0..9) or a list of seeds
    time_limit: 120                # seconds per run (optional, default 600)

A **budget series** is the same method and configuration at several values of the one
configuration key that sets its compute (env steps of GAIL/AIRL ``total_timesteps``, DAgger
``rounds``, BC ``n_epochs``, ``maxent-sampled`` ``n_samples``, ``guided-cost``
``n_iterations``); its entries are labelled ``"LABEL [KEY=VALUE]"``
(:func:`budget_entries`, read back by :func:`budget_point`), which is how the
compute-to-error curves (:mod:`eval.budget_curves`) find the points of one curve.

In Python (e.g. a reproduction recipe with its own, unregistered tasks)::

    from eval.sweep_config import Sweep, MethodEntry
    sweep = Sweep(tasks=[task_a, task_b], methods=[MethodEntry.resolve("kkt-relaxed")],
                  seeds=range(100))
"""

from __future__ import annotations

import dataclasses
import importlib
import math
import pathlib
import re
from collections.abc import Sequence
from typing import Any

import yaml

import eval.tasks as task_registry
import methods
from eval.tasks import FrozenDict, Task, freeze, thaw
from ioc_envs import ConfigError, IOCError, UnknownNameError
from methods import Estimator

__all__ = ["MethodEntry", "Sweep", "budget_entries", "budget_point", "load_sweep", "parse_sweep",
           "DEFAULT_TIME_LIMIT"]

DEFAULT_TIME_LIMIT = 600.0
_BUDGET_LABEL = re.compile(r"^(?P<curve>.+) \[(?P<key>[A-Za-z_][A-Za-z0-9_]*)=(?P<value>[^\]]+)\]$")


@dataclasses.dataclass(frozen=True)
class MethodEntry:
    """One method of a sweep: registry name (or ``"module:Class"``), display label, config.

    Build it with :meth:`resolve`, which checks the name and the configuration.
    """

    name: str
    label: str
    config: tuple = FrozenDict()
    estimator: type[Estimator] | None = dataclasses.field(default=None, compare=False, repr=False)

    def __post_init__(self):
        if isinstance(self.config, dict):
            object.__setattr__(self, "config", freeze(self.config))
        if self.estimator is None:
            object.__setattr__(self, "estimator", methods.get(self.name))

    @property
    def kwargs(self) -> dict[str, Any]:
        """The configuration as a dict."""
        return thaw(self.config)

    @classmethod
    def resolve(cls, name: str, label: str | None = None, config: dict | None = None) -> MethodEntry:
        """Look up the estimator and validate its configuration.

        ``name`` is a registry name, or ``"module:Class"`` for an estimator class that is
        importable but not registered (it is registered under that name).

        Raises
        ------
        UnknownNameError, ConfigError
            Unknown name, unimportable class, or a configuration the estimator rejects.
        """
        if not isinstance(name, str) or not name:
            raise ConfigError(f"a method name must be a non-empty string, got {name!r}")
        if ":" in name:
            module, _, attr = name.partition(":")
            try:
                estimator = getattr(importlib.import_module(module), attr)
            except (ImportError, AttributeError) as exc:
                raise UnknownNameError(f"cannot import estimator {name!r}: {exc}") from None
            methods.register(estimator, name=name)
        config = dict(config or {})
        methods.make(name, **config)   # unknown keys or invalid values fail here, in the parent
        if label is None:
            label = name if not config else f"{name}({', '.join(f'{k}={v}' for k, v in sorted(config.items()))})"
        return cls(name, str(label), freeze(config), methods.get(name))


def budget_entries(name: str, key: str, values: Sequence, label: str | None = None,
                   config: dict | None = None) -> list[MethodEntry]:
    """A budget series: ``name`` with ``config`` and ``key`` set to each of ``values``.

    Entry labels are ``"LABEL [KEY=VALUE]"`` with ``LABEL`` the series' label (default: the
    label :meth:`MethodEntry.resolve` gives ``name`` with ``config``).

    Raises
    ------
    ConfigError
        No values, ``key`` already in ``config``, or a value the estimator rejects.
    """
    config = dict(config or {})
    if not isinstance(key, str) or not _BUDGET_LABEL.match(f"x [{key}=1]"):
        raise ConfigError(f"a budget key must be a configuration name, got {key!r}")
    if key in config:
        raise ConfigError(f"{name}: {key!r} is the budget and cannot also be in the configuration")
    if isinstance(values, (str, bytes)) or not isinstance(values, Sequence) or not values:
        raise ConfigError(f"{name}: the budgets of {key!r} must be a non-empty list of values, got {values!r}")
    label = label or MethodEntry.resolve(name, config=config).label
    return [MethodEntry.resolve(name, f"{label} [{key}={value}]", {**config, key: value}) for value in values]


def budget_point(label: str) -> tuple[str, str, str] | None:
    """``(series label, budget key, budget value)`` of a label made by :func:`budget_entries`,
    None for any other label."""
    match = _BUDGET_LABEL.match(label)
    return None if match is None else (match["curve"], match["key"], match["value"])


@dataclasses.dataclass(frozen=True)
class Sweep:
    """Tasks x methods x seeds, with a per-run time limit.

    Parameters
    ----------
    tasks : sequence of Task
    methods : sequence of MethodEntry
    seeds : sequence of int
    time_limit : float
        Seconds per run; a run over it is killed and recorded as ``timeout``.
    name : str
    source, text : str
        Where the sweep came from and its file text (provenance in the store and reports).
    """

    tasks: tuple[Task, ...]
    methods: tuple[MethodEntry, ...]
    seeds: tuple[int, ...]
    time_limit: float = DEFAULT_TIME_LIMIT
    name: str = "sweep"
    source: str = "<python>"
    text: str = ""

    def __post_init__(self):
        object.__setattr__(self, "tasks", tuple(self.tasks))
        object.__setattr__(self, "methods", tuple(self.methods))
        object.__setattr__(self, "seeds", tuple(int(s) for s in self.seeds))
        if not self.tasks or not self.methods or not self.seeds:
            raise ConfigError("a sweep needs at least one task, one method and one seed")
        for kind, items in (("task", [t.name for t in self.tasks]), ("method label", [m.label for m in self.methods]),
                            ("seed", list(self.seeds))):
            dup = sorted({str(x) for x in items if items.count(x) > 1})
            if dup:
                raise ConfigError(f"duplicate {kind}(s) in the sweep: {dup}")
        entries = [(m.name, m.config) for m in self.methods]
        same = sorted({m.label for m in self.methods if entries.count((m.name, m.config)) > 1})
        if same:
            raise ConfigError(f"method entries {same} are the same method and configuration")
        if any(s < 0 for s in self.seeds):
            raise ConfigError(f"seeds must be non-negative, got {list(self.seeds)}")
        if not (isinstance(self.time_limit, (int, float)) and math.isfinite(self.time_limit) and self.time_limit > 0):
            raise ConfigError(f"time_limit must be a positive number of seconds, got {self.time_limit!r}")


def load_sweep(path) -> Sweep:
    """Read and validate a sweep file (see the module docstring)."""
    path = pathlib.Path(path)
    try:
        text = path.read_text()
    except OSError as exc:
        raise ConfigError(f"cannot read sweep file {path}: {exc}") from None
    return parse_sweep(text, source=str(path))


# ---------------------------------------------------------------------- YAML with line numbers
def _lines(node, path=(), out=None) -> dict[tuple, int]:
    """Path of every key/item -> 1-based line number, from the composed YAML node tree."""
    out = {} if out is None else out
    out.setdefault(path, node.start_mark.line + 1)
    if isinstance(node, yaml.MappingNode):
        for key, value in node.value:
            sub = path + (key.value,)
            out[sub] = key.start_mark.line + 1
            _lines(value, sub, out)
    elif isinstance(node, yaml.SequenceNode):
        for i, item in enumerate(node.value):
            _lines(item, path + (i,), out)
    return out


class _Checker:
    def __init__(self, source: str, lines: dict[tuple, int]):
        self.source, self.lines = source, lines

    def error(self, path: tuple, message: str) -> ConfigError:
        line = self.lines.get(path)
        while line is None and path:
            path = path[:-1]
            line = self.lines.get(path)
        where = "".join(f"[{p}]" if isinstance(p, int) else (f".{p}" if i else str(p)) for i, p in enumerate(path))
        return ConfigError(f"{self.source}:{line or 1}: {where or 'sweep'}: {message}")

    def mapping(self, value, path, allowed: set[str], required: set[str] = frozenset()) -> dict:
        if not isinstance(value, dict):
            raise self.error(path, f"expected a mapping, got {_kind(value)}")
        for key in value:
            if key not in allowed:
                raise self.error(path + (key,), f"unknown key {key!r}; allowed: {sorted(allowed)}")
        for key in sorted(required - set(value)):
            raise self.error(path, f"missing required key {key!r}")
        return value

    def string(self, value, path) -> str:
        if not isinstance(value, str) or not value:
            raise self.error(path, f"expected a non-empty string, got {_kind(value)}")
        return value


def _kind(value) -> str:
    if value is None:
        return "nothing (null)"
    return f"{type(value).__name__} {value!r:.60}"


def parse_sweep(text: str, source: str = "<string>") -> Sweep:
    """Validate sweep YAML ``text``; errors name ``source``, the line and the key.

    Raises
    ------
    ConfigError
        Invalid YAML, unknown keys, wrong types, unknown tasks or methods, or a method
        configuration the estimator rejects.
    """
    try:
        node = yaml.compose(text, Loader=yaml.SafeLoader)
        data = yaml.safe_load(text)
    except yaml.YAMLError as exc:
        raise ConfigError(f"{source}: not valid YAML: {exc}") from None
    check = _Checker(source, _lines(node) if node is not None else {})
    data = check.mapping(data, (), {"name", "description", "tasks", "methods", "seeds", "time_limit"},
                         {"tasks", "methods", "seeds"})

    name = check.string(data.get("name", pathlib.Path(source).stem or "sweep"), ("name",))
    tasks = _parse_tasks(check, data["tasks"])
    entries = _parse_methods(check, data["methods"])
    seeds = _parse_seeds(check, data["seeds"])
    time_limit = data.get("time_limit", DEFAULT_TIME_LIMIT)
    if isinstance(time_limit, bool) or not isinstance(time_limit, (int, float)) \
            or not math.isfinite(time_limit) or time_limit <= 0:
        raise check.error(("time_limit",), f"expected a positive number of seconds, got {_kind(time_limit)}")
    try:
        return Sweep(tasks, entries, seeds, float(time_limit), name, source, text)
    except ConfigError as exc:
        raise check.error((), str(exc)) from None


def _parse_tasks(check: _Checker, value) -> list[Task]:
    if value == "all":
        return task_registry.all_tasks()
    if not isinstance(value, list) or not value:
        raise check.error(("tasks",), f"expected a non-empty list of task names or 'all', got {_kind(value)}")
    out = []
    for i, name in enumerate(value):
        try:
            out.append(task_registry.get(check.string(name, ("tasks", i))))
        except IOCError as exc:
            raise check.error(("tasks", i), str(exc)) from None
    return out


def _parse_methods(check: _Checker, value) -> list[MethodEntry]:
    if value == "all":
        value = methods.names()
    if not isinstance(value, list) or not value:
        raise check.error(("methods",), f"expected a non-empty list of methods or 'all', got {_kind(value)}")
    out = []
    for i, item in enumerate(value):
        path = ("methods", i)
        budgets = None
        if isinstance(item, str):
            name, label, config = item, None, {}
        else:
            item = check.mapping(item, path, {"name", "label", "config", "budgets"}, {"name"})
            name = check.string(item["name"], path + ("name",))
            label = check.string(item["label"], path + ("label",)) if "label" in item else None
            config = item.get("config") or {}
            if not isinstance(config, dict):
                raise check.error(path + ("config",), f"expected a mapping of estimator options, got {_kind(config)}")
            if "budgets" in item:
                budgets = item["budgets"]
                if not isinstance(budgets, dict) or len(budgets) != 1:
                    raise check.error(path + ("budgets",), "expected one configuration key with a list of "
                                                           f"values, e.g. {{total_timesteps: [10000, 30000]}}, "
                                                           f"got {_kind(budgets)}")
        try:
            if budgets is None:
                out.append(MethodEntry.resolve(name, label, config))
            else:
                (key, values), = budgets.items()
                out.extend(budget_entries(name, key, values, label, config))
        except UnknownNameError as exc:
            raise check.error(path if isinstance(item, str) else path + ("name",), str(exc)) from None
        except IOCError as exc:
            where = path + ("budgets",) if budgets is not None else path + ("config",) if config else path
            raise check.error(where, str(exc)) from None
    return out


def _parse_seeds(check: _Checker, value) -> list[int]:
    def is_int(v) -> bool:
        return isinstance(v, int) and not isinstance(v, bool)
    if is_int(value):
        if value < 1:
            raise check.error(("seeds",), f"a seed count must be >= 1, got {value}")
        return list(range(value))
    if not isinstance(value, list) or not value:
        raise check.error(("seeds",), f"expected a seed count or a non-empty list of seeds, got {_kind(value)}")
    for i, seed in enumerate(value):
        if not is_int(seed) or seed < 0:
            raise check.error(("seeds", i), f"expected a non-negative integer seed, got {_kind(seed)}")
    return value
