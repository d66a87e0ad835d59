"""Estimators for the runner tests: they misbehave on purpose, or act through a policy.

Importable as ``tests.eval.estimators`` (worker processes and sweep files name them as
``"tests.eval.estimators:Class"``).
"""

from __future__ import annotations

import dataclasses
import os
import time
from typing import ClassVar

import numpy as np

import ioc_envs
from ioc_envs import DataError
from methods import FAILED, OPTIMAL, Estimator, FittedResult
from methods.kkt_relaxed import KKTRelaxed


@dataclasses.dataclass
class Misbehaves(Estimator):
    """Fails on purpose: ``mode`` "raise" (an exception), "hang" (never returns), "fail" (a failed
    solver status, no parameters) or "crash" (kills its own process, like a segfault)."""

    name: ClassVar[str] = "test-misbehaves"
    cost_class: ClassVar[str] = "fast"   # declared for ioc-bench quick (a hang is what its time limit is for)
    mode: str = "raise"

    def _fit(self, problem, demos, rng):
        if self.mode == "hang":
            time.sleep(3600)
        if self.mode == "crash":
            os._exit(3)
        if self.mode == "fail":
            return FittedResult(self.name, problem, {}, FAILED, diagnostics={"error": "solver gave up"})
        raise RuntimeError("deliberate failure in fit")


@dataclasses.dataclass
class Raises(Misbehaves):
    name: ClassVar[str] = "test-raises"


@dataclasses.dataclass
class Hangs(Misbehaves):
    name: ClassVar[str] = "test-hangs"
    mode: str = "hang"


@dataclasses.dataclass
class SlowKKT(KKTRelaxed):
    """kkt-relaxed that sleeps first (so that a sweep can be killed part-way)."""

    name: ClassVar[str] = "test-slow-kkt"
    sleep: float = 0.05

    def _fit(self, problem, demos, rng):
        time.sleep(self.sleep)
        return super()._fit(problem, demos, rng)


@dataclasses.dataclass
class NoisyTheta(Estimator):
    """Uses its seed: theta = truth-free random positive weights (tests seeding determinism)."""

    name: ClassVar[str] = "test-random-theta"

    def _fit(self, problem, demos, rng):
        theta = np.r_[rng.uniform(0.5, 2.0, problem.n_params - 1), 1.0]
        return FittedResult(self.name, problem, {"theta": theta}, OPTIMAL)


class LinearPolicy:
    """u = clip(K^T [obs, 1]) — SB3-style ``predict``."""

    def __init__(self, gain: np.ndarray, low, high):
        self.gain, self.low, self.high = gain, low, high

    def predict(self, obs, state=None, episode_start=None, deterministic=False):
        features = np.append(np.asarray(obs, dtype=float), 1.0)
        return np.clip(features @ self.gain, self.low, self.high), None


@dataclasses.dataclass
class LeastSquaresPolicy(Estimator):
    """Behavioural cloning by least squares: a linear map from observations to inputs."""

    name: ClassVar[str] = "test-lsq-policy"

    def _fit(self, problem, demos, rng):
        obs = np.vstack([problem.observe(x, u)[:-1] for x, u in demos])
        acts = np.vstack([u for _, u in demos])
        features = np.hstack([obs, np.ones((len(obs), 1))])
        gain = np.linalg.lstsq(features, acts, rcond=None)[0]
        lo, hi = problem.input_bounds
        return FittedResult(self.name, problem, {}, OPTIMAL, policy=LinearPolicy(gain, lo, hi))


class ReplayPolicy:
    """Replays the true expert's plan from the episode's first state (an oracle)."""

    def __init__(self, expert, n_x: int):
        self.expert, self.n_x, self.plan, self.k = expert, n_x, None, 0

    def predict(self, obs, state=None, episode_start=None, deterministic=False):
        if obs[-1] == 0.0:  # observe_time: k / T == 0 at reset
            self.plan, self.k = self.expert.plan(obs[: self.n_x]).inputs, 0
        u = self.plan[self.k]
        self.k += 1
        return u, None


def oracle_policy_result(env_id: str = "ioc_envs/ConstrainedLQ-v0", **env_kwargs) -> FittedResult:
    """A result whose policy is the exact expert (the policy path must score zero error)."""
    spec = ioc_envs.spec(env_id, **env_kwargs)
    return FittedResult("oracle", spec, {}, OPTIMAL,
                        policy=ReplayPolicy(ioc_envs.expert(env_id, **env_kwargs), spec.n_x))





@dataclasses.dataclass
class LinearOnly(KKTRelaxed):
    """kkt-relaxed restricted to linear dynamics (tests skipping unsupported pairs)."""

    name: ClassVar[str] = "test-linear-only"
    requires: ClassVar[frozenset[str]] = frozenset({"linear-dynamics"})


@dataclasses.dataclass
class AsksExpert(Estimator):
    """An interactive estimator (like DAgger): the runner hands it the task's expert."""

    name: ClassVar[str] = "test-asks-expert"
    interactive: ClassVar[bool] = True

    def _fit(self, problem, demos, rng, oracle):
        if oracle.problem.name != problem.name:
            raise DataError("oracle of another problem")
        return FittedResult(self.name, problem, {}, OPTIMAL, policy=ReplayPolicy(oracle, problem.n_x))
