"""Estimator registry: ``methods.make(name, **config)`` and ``methods.names()``.

Mirrors ``gymnasium.make``.  Three sources, in this order of precedence:

1. estimators registered at run time with :func:`register`;
2. the built-in table below (thesis methods in ``methods``, reviewed IRL methods and deep
   baselines in ``baselines``), imported lazily on first use so that ``import methods``
   stays cheap and never pulls in torch; those that need an optional extra (the deep
   baselines: ``pip install "ioc-bench[deep]"``) are listed without it, :func:`unavailable`
   says why they cannot be made, and :func:`get` raises
   :class:`~ioc_envs.MissingDependencyError` naming the extra;
3. third-party packages exposing an entry point in the group ``ioc_bench.estimators``::

       [project.entry-points."ioc_bench.estimators"]
       my-method = "my_package.module:MyEstimator"
"""

from __future__ import annotations

import dataclasses
import importlib
from importlib import metadata

from ioc_envs import ConfigError, MissingDependencyError, UnknownNameError
from ioc_envs.data import kinds as data_kinds

from methods import extras
from methods.base import Estimator

__all__ = ["ENTRY_POINT_GROUP", "register", "names", "get", "make", "unavailable"]

ENTRY_POINT_GROUP = "ioc_bench.estimators"

_BUILTIN: dict[str, str] = {
    "kkt-relaxed": "methods.kkt_relaxed:KKTRelaxed",
    "shortest-path": "methods.shortest_path:ShortestPath",
    "kkt-finite-horizon": "methods.kkt_finite_horizon:KKTFiniteHorizon",
    "ml-finite-horizon": "methods.ml_finite_horizon:MLFiniteHorizon",
    "kkt-ml": "methods.kkt_ml:KKTML",
    "kkt-ml-x0": "methods.kkt_ml:KKTMLX0",
    "kalman-inverse-i": "methods.kalman_inverse.estimators:KalmanInverseI",
    "kalman-inverse-ii": "methods.kalman_inverse.estimators:KalmanInverseII",
    "kalman-inverse-iii": "methods.kalman_inverse.estimators:KalmanInverseIII",
    "riccati-convex": "methods.riccati:RiccatiConvex",
    "riccati-ml": "methods.riccati:RiccatiML",
    "ratings-reward": "methods.ratings_reward:RatingsReward",
    "feature-matching": "baselines.feature_matching:FeatureMatching",
    "maxent-local": "baselines.maxent_local:MaxEntLocal",
    "maxent-sampled": "baselines.maxent_sampled:MaxEntSampled",
    "guided-cost": "baselines.guided_cost:GuidedCost",
    "airl": "baselines.imitation_adapters:AIRL",
    "bc": "baselines.imitation_adapters:BC",
    "dagger": "baselines.imitation_adapters:DAgger",
    "gail": "baselines.imitation_adapters:GAIL",
}
#: built-in estimators that need an optional extra (:mod:`methods.extras`)
_BUILTIN_EXTRA: dict[str, str] = {name: "deep" for name in ("airl", "bc", "dagger", "gail")}
_RUNTIME: dict[str, type[Estimator]] = {}


def register(cls: type[Estimator], *, name: str | None = None) -> type[Estimator]:
    """Register an estimator class (usable as a decorator); returns the class.

    Raises
    ------
    ConfigError
        If ``cls`` is no Estimator subclass or takes an unregistered data kind.
    """
    _check_estimator(cls, name or getattr(cls, "name", repr(cls)))
    _RUNTIME[name or cls.name] = cls
    return cls


def _check_estimator(cls, name: str) -> None:
    if not (isinstance(cls, type) and issubclass(cls, Estimator)):
        raise ConfigError(f"{name!r} does not name an Estimator subclass: {cls!r}")
    if cls.data_kind not in data_kinds.names():
        raise ConfigError(f"estimator {name!r} takes data kind {cls.data_kind!r}, which is not registered; "
                          f"known kinds: {data_kinds.names()} (ioc_envs.data.kinds.register adds one)")


def _entry_points() -> dict[str, metadata.EntryPoint]:
    return {ep.name: ep for ep in metadata.entry_points(group=ENTRY_POINT_GROUP)}


def names() -> list[str]:
    """Names of all available estimators, sorted."""
    return sorted(set(_RUNTIME) | set(_BUILTIN) | set(_entry_points()))


def unavailable(name: str) -> str | None:
    """Why the listed estimator ``name`` cannot be made here (a missing extra), or None.

    Decided without importing the estimator's module (nor torch).

    Raises
    ------
    UnknownNameError
        If no estimator has this name.
    """
    if name not in names():
        raise UnknownNameError(f"unknown method {name!r}; available: {names()}")
    if name in _RUNTIME or name not in _BUILTIN_EXTRA:
        return None
    try:
        extras.require(_BUILTIN_EXTRA[name], f"the {name} baseline")
    except MissingDependencyError as exc:
        return str(exc)
    return None


def get(name: str) -> type[Estimator]:
    """The estimator class registered as ``name``.

    Raises
    ------
    UnknownNameError
        If no estimator has this name.
    MissingDependencyError
        If it needs an optional extra that is not installed (the message names the extra).
    """
    if name in _RUNTIME:
        return _RUNTIME[name]
    if name in _BUILTIN:
        if name in _BUILTIN_EXTRA:
            extras.require(_BUILTIN_EXTRA[name], f"the {name} baseline")
        module, attr = _BUILTIN[name].split(":")
        cls = getattr(importlib.import_module(module), attr)
    else:
        eps = _entry_points()
        if name not in eps:
            raise UnknownNameError(f"unknown method {name!r}; available: {names()}")
        cls = eps[name].load()
    _check_estimator(cls, name)
    return cls


def make(name: str, **config) -> Estimator:
    """Instantiate estimator ``name`` with its configuration keywords.

    Raises
    ------
    UnknownNameError
        If no estimator has this name.
    ConfigError
        If a keyword is unknown or has an invalid value.
    """
    cls = get(name)
    fields = [f.name for f in dataclasses.fields(cls) if f.init] if dataclasses.is_dataclass(cls) else []
    unknown = sorted(set(config) - set(fields))
    if unknown:
        raise ConfigError(f"{name} got unknown config key(s) {unknown}; valid: {fields}")
    return cls(**config)
