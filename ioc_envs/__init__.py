"""ioc_envs — the thesis problems as Gymnasium environments with specs, experts and data.

This package is the bottom layer of ioc-bench and imports nothing from ``methods``,
``baselines`` or ``eval`` (nor torch, ``imitation`` or SB3): RL code may use it alone::

    import gymnasium as gym
    env = gym.make("ioc_envs:ioc_envs/ConstrainedLQ-v0", system="nonlinear")

(gymnasium 0.29 also finds ``"ioc_envs/ConstrainedLQ-v0"`` through the entry-point plugin;
gymnasium 1.x has no plugin hook, there the ids exist once ``ioc_envs`` is imported.)

Estimators use the functional interface::

    import ioc_envs
    spec = ioc_envs.spec("ioc_envs/ConstrainedLQ-v0")
    demos = ioc_envs.demonstrations("ioc_envs/ConstrainedLQ-v0", 5, seed=0, sigma_u=0.01)
"""

import importlib

# Gymnasium first: its plugin loader imports ioc_envs.registration, which must not find this
# package half-initialised in the middle of registering.
import gymnasium  # noqa: F401

from ioc_envs.core.plan import Plan
from ioc_envs.core.problem import Normalization, ProblemSpec, StageForm
from ioc_envs.data import DataKind, DrivingLog, Ratings, TrafficContext, Trajectory, TrajectoryWithRew
from ioc_envs.envs.base import DEMONSTRATORS, Demonstrator, EnvParams, Expert
from ioc_envs.envs.catalog import (
    demonstrations,
    driving_logs,
    env_ids,
    env_info,
    expert,
    initial_states,
    params,
    spec,
    truth,
)
from ioc_envs.errors import (
    ConfigError,
    DataError,
    IOCError,
    MissingDependencyError,
    SolveError,
    SpecError,
    UnknownNameError,
    UnsupportedProblemError,
)
from ioc_envs.registration import EnvInfo, register_envs

#: names whose modules import the solvers' stacks (CasADi, scipy.optimize): loaded on first
#: access (PEP 562), so that ``import ioc_envs`` and the listings of ``ioc-bench`` stay light
_LAZY = {"OptimalControlProblem": "ioc_envs.core.ocp"}


def __getattr__(name: str):
    if name not in _LAZY:
        raise AttributeError(f"module 'ioc_envs' has no attribute {name!r}")
    value = getattr(importlib.import_module(_LAZY[name]), name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(_LAZY))


__version__ = "0.2.0"

register_envs()

__all__ = [
    "DEMONSTRATORS", "ConfigError", "DataError", "DataKind", "Demonstrator", "DrivingLog", "EnvInfo", "EnvParams",
    "Expert", "IOCError", "MissingDependencyError", "Normalization", "OptimalControlProblem", "Plan", "ProblemSpec",
    "Ratings", "SolveError", "SpecError", "StageForm", "TrafficContext", "Trajectory", "TrajectoryWithRew",
    "UnknownNameError", "UnsupportedProblemError", "demonstrations", "driving_logs", "env_ids", "env_info",
    "expert", "initial_states", "params", "register_envs", "spec", "truth",
]
