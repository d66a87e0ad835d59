"""The catalogue of built-in problems: the functional entry points of ``ioc_envs``.

The functions below are the public interface (re-exported by :mod:`ioc_envs`); each env id
of :data:`ioc_envs.registration.ENVS` names the :class:`~ioc_envs.envs.base.EnvParams` of its
module, loaded on first use (:func:`env_ids` and :func:`env_info` load none)::

    import ioc_envs
    spec = ioc_envs.spec("ioc_envs/ConstrainedLQ-v0", system="nonlinear")
    demos = ioc_envs.demonstrations("ioc_envs/ConstrainedLQ-v0", 10, seed=0, sigma_u=0.01)

``truth`` and ``expert`` are for evaluation code only; estimators receive the spec and data.
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING

import numpy as np

from ioc_envs.errors import ConfigError, UnknownNameError
from ioc_envs.registration import ENVS, NAMESPACE, EnvInfo

if TYPE_CHECKING:  # the env modules and the solvers behind them load with the first env they serve
    from ioc_envs.core.problem import ProblemSpec
    from ioc_envs.data.trajectory import Trajectory
    from ioc_envs.envs.base import EnvParams, Expert

__all__ = ["env_ids", "env_info", "params", "spec", "truth", "expert", "initial_states", "demonstrations",
           "driving_logs"]


def _load(target: str):
    module, attr = target.split(":")
    return getattr(importlib.import_module(module), attr)


def _canonical(env_id: str) -> str:
    if not isinstance(env_id, str):
        raise UnknownNameError(f"env id must be a string, got {env_id!r}")
    full = env_id if "/" in env_id else f"{NAMESPACE}/{env_id}"
    if full not in ENVS:
        raise UnknownNameError(f"unknown env {env_id!r}; available: {env_ids()}")
    return full


def env_ids() -> list[str]:
    """Ids of the built-in environments."""
    return sorted(ENVS)


def env_info(env_id: str) -> EnvInfo:
    """The declaration of env ``env_id`` (the namespace may be omitted): its data kinds and the
    facts of its default spec, read without loading the env or building the spec.

    Raises
    ------
    UnknownNameError
        For an unknown id.
    """
    return ENVS[_canonical(env_id)]


def params(env_id: str, **env_kwargs) -> EnvParams:
    """The parameter dataclass of env ``env_id`` for the given keyword arguments."""
    return _load(env_info(env_id).params).from_kwargs(**env_kwargs)


def spec(env_id: str, **env_kwargs) -> ProblemSpec:
    """Problem spec of a task (dimensions, dynamics, features, constraints; no truth)."""
    return params(env_id, **env_kwargs).spec()


def truth(env_id: str, **env_kwargs) -> dict[str, np.ndarray]:
    """Ground-truth parameters of a task. For evaluation code only."""
    return params(env_id, **env_kwargs).truth()


def expert(env_id: str, **env_kwargs) -> Expert:
    """Exact expert of a task. For data generation and evaluation."""
    return params(env_id, **env_kwargs).expert()


def initial_states(env_id: str, n: int, *, seed: int | None, **env_kwargs) -> np.ndarray:
    """``n`` draws (n, n_x) of the nominal initial state, e.g. held-out evaluation states."""
    from ioc_envs.envs.base import check_count

    p, rng = params(env_id, **env_kwargs), np.random.default_rng(seed)
    return np.array([p.sample_initial_state(rng) for _ in range(check_count(n))])


def demonstrations(env_id: str, n: int, *, seed: int | None, sigma_u: float = 0.0, sigma_x0: float = 0.0,
                   demonstrator: str = "exact", rewards: bool = False, **env_kwargs) -> list[Trajectory]:
    """Demonstrations of the exact expert (or the misspecified demonstrator) under the noise model (P2-3).

    Parameters
    ----------
    env_id : str
        E.g. ``"ioc_envs/ConstrainedLQ-v0"`` (the namespace may be omitted).
    n : int
        Number of demonstrations.
    seed : int or None
        Seed of all randomness (initial states and noise).
    sigma_u, sigma_x0 : float
        Standard deviations of the input noise (P2-3b) and initial-state noise (P2-3a).
    demonstrator : {"exact", "misspecified"}
        Who demonstrates: the exact expert (the estimators' model class) or the env's
        misspecified synthetic human (see the env module); same seed, same z(0) and noise.
    rewards : bool
        Attach minus the true stage costs as ``rews`` (``TrajectoryWithRew``, for RL code).
        They are ground truth: the default leaves them out, and the benchmark never hands
        them to an estimator.
    **env_kwargs
        Keyword arguments of the env (e.g. ``system="nonlinear"``).

    Returns
    -------
    list of ioc_envs.data.trajectory.Trajectory
        ``obs`` has T+1 rows, ``acts`` T rows (``TrajectoryWithRew`` with ``rewards=True``).

    Raises
    ------
    ConfigError
        Unknown env keyword, invalid count or noise level, unknown demonstrator.
    """
    return params(env_id, **env_kwargs).demonstrations(n, seed=seed, sigma_u=sigma_u, sigma_x0=sigma_x0,
                                                       demonstrator=demonstrator, rewards=rewards)


def driving_logs(env_id: str, n: int, *, seed: int | None, demonstrator: str = "exact", **env_kwargs) -> list:
    """Drives of the env's synthetic driver (data kind ``driving-log``), e.g. ``DrivingTrack-v0``.

    Parameters
    ----------
    env_id : str
        An env whose :attr:`~ioc_envs.EnvParams.data_kinds` include ``"driving-log"``.
    n : int
        Number of drives (each one episode long).
    seed : int or None
        Seed of all randomness.
    demonstrator : {"exact", "misspecified"}
        The env's driver model or its misspecified driver.

    Returns
    -------
    list of ioc_envs.DrivingLog

    Raises
    ------
    ConfigError
        If the env generates no driving logs, or for invalid arguments.
    """
    p = params(env_id, **env_kwargs)
    if "driving-log" not in p.data_kinds:
        raise ConfigError(f"{p.env_id} generates {list(p.data_kinds)}, not driving logs")
    return p.driving_logs(n, seed=seed, demonstrator=demonstrator)
