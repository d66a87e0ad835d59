"""The registry of data kinds: what estimators learn from (DESIGN.md §3).

A :class:`DataKind` names a kind of data, the container its items have and the validator
that checks data against a problem before any estimator sees it.  Environments declare
the kinds they generate (:attr:`ioc_envs.EnvParams.data_kinds`), tasks the kind their runs
use, estimators the kind they take (``Estimator.data_kind``); ``Estimator.fit`` validates
its data with the kind's validator.  Built in:

* ``demonstrations`` — :class:`~ioc_envs.data.trajectory.Trajectory` objects (or
  ``imitation``'s) of the spec's problem (states follow the dynamics); the validator returns
  their ``(states, inputs)`` arrays (:meth:`ioc_envs.ProblemSpec.unpack`);
* ``ratings`` — one :class:`~ioc_envs.data.ratings.Ratings` (P3), or several concatenated;
* ``driving-log`` — a non-empty list of :class:`~ioc_envs.data.driving_log.DrivingLog` of one
  driver (P4).

A new kind is one :func:`register` call with its container and validator.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Sequence
from typing import TYPE_CHECKING, Any

from ioc_envs.data.driving_log import DrivingLog
from ioc_envs.data.ratings import Ratings
from ioc_envs.data.trajectory import Trajectory
from ioc_envs.errors import ConfigError, DataError, UnknownNameError

if TYPE_CHECKING:  # only in annotations: core.problem imports data.trajectory, so data must not import core
    from ioc_envs.core.problem import ProblemSpec

__all__ = ["DataKind", "register", "get", "names", "DEMONSTRATIONS", "RATINGS", "DRIVING_LOG"]

DEMONSTRATIONS, RATINGS, DRIVING_LOG = "demonstrations", "ratings", "driving-log"


@dataclasses.dataclass(frozen=True)
class DataKind:
    """A kind of data estimators learn from.

    Parameters
    ----------
    name : str
        Registry name, e.g. ``"ratings"``.
    container : type
        The type of the data's items (what users build and tasks generate).
    validate : callable
        ``validate(problem, data, *, exact_horizon) -> validated``: checks ``data`` against
        ``problem`` and returns what the estimator's ``_fit`` receives; raises
        :class:`~ioc_envs.DataError` for malformed data.  ``exact_horizon`` is the estimator's
        horizon rule (finite-horizon methods need exactly ``problem.horizon`` steps).
    description : str
        One line for ``ioc-bench methods`` and the reports.
    used : callable
        ``used(validated) -> dict``: how much data a fit used (``FittedResult.data_used``),
        e.g. ``{"demonstrations": 2, "transitions": 22}``.
    """

    name: str
    container: type
    validate: Callable[..., Any]
    description: str
    used: Callable[[Any], dict[str, int]]


_KINDS: dict[str, DataKind] = {}


def register(kind: DataKind) -> DataKind:
    """Add a data kind (replacing one of the same name); returns it."""
    if not isinstance(kind, DataKind) or not isinstance(kind.name, str) or not kind.name:
        raise ConfigError(f"only named DataKind instances can be registered, got {kind!r}")
    _KINDS[kind.name] = kind
    return kind


def get(name: str) -> DataKind:
    """The data kind registered as ``name``."""
    if name not in _KINDS:
        raise UnknownNameError(f"unknown data kind {name!r}; available: {names()}")
    return _KINDS[name]


def names() -> list[str]:
    """Names of the registered data kinds, sorted."""
    return sorted(_KINDS)


def _validate_demonstrations(problem: ProblemSpec, data, *, exact_horizon: bool = False):
    return problem.unpack(data, exact_horizon=exact_horizon)


def _validate_ratings(problem: ProblemSpec, data, *, exact_horizon: bool = False) -> Ratings:
    if isinstance(data, Ratings):
        return data
    if isinstance(data, Sequence) and data and all(isinstance(d, Ratings) for d in data):
        return Ratings.concatenate(data)
    raise DataError(f"{problem.name}: ratings data must be a Ratings container (or a list of them), "
                    f"got {type(data).__name__}")


def _validate_driving_logs(problem: ProblemSpec, data, *, exact_horizon: bool = False) -> list[DrivingLog]:
    logs = [data] if isinstance(data, DrivingLog) else data
    if not isinstance(logs, Sequence) or not logs or not all(isinstance(d, DrivingLog) for d in logs):
        raise DataError(f"{problem.name}: driving-log data must be a non-empty list of DrivingLog, "
                        f"got {type(data).__name__}")
    logs = list(logs)
    for i, log in enumerate(logs):
        if log.states.shape[1] != problem.n_x or log.inputs.shape[1] != problem.n_u:
            raise DataError(f"driving log {i}: states/inputs have {log.states.shape[1]}/{log.inputs.shape[1]} "
                            f"columns, {problem.name} has n_x = {problem.n_x}, n_u = {problem.n_u}")
    if len({log.driver for log in logs}) > 1:
        raise DataError(f"{problem.name}: the logs are of several drivers {sorted({g.driver for g in logs})}; "
                        "one fit personalises one driver")
    return logs


register(DataKind(DEMONSTRATIONS, Trajectory, _validate_demonstrations,
                  "demonstrated trajectories (Trajectory: obs T+1 rows, acts T rows)",
                  lambda demos: {"demonstrations": len(demos), "transitions": int(sum(len(u) for _, u in demos))}))
register(DataKind(RATINGS, Ratings, _validate_ratings,
                  "integer ratings per phase of rated behaviours, with rater ids (P3-2)",
                  lambda ratings: {"ratings": int(ratings.labels.size), "rated_samples": len(ratings)}))
register(DataKind(DRIVING_LOG, DrivingLog, _validate_driving_logs,
                  "logged drives: states, inputs, measured requirements, track and traffic (P4)",
                  lambda logs: {"driving_logs": len(logs), "transitions": int(sum(log.steps for log in logs))}))
