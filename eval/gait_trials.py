"""Closed-loop trials of P3 §6 (Table P3-7) on ``GaitSettings-v0``: the trials and who adapts the settings.

:func:`closed_loop_trials` runs one trial per (test subject, scenario of Table P3-6 the plant produces on
it), the therapists alternating, until a physiological gait or the trial's end (stop, or 20
adaptations), and reports per trial the adaptations, whether a physiological gait was
reached, the shares of adaptations that improved / did not degrade the rating sum and the
ratings consumed.  Used by ``ioc-bench reproduce p3`` and by the ``gait-closed-loop`` task.

A trial asks an **agent** for one discrete adaptation of
``GaitSettings-v0`` (0 = stop, 2k+1 / 2k+2 = setting k up / down, P3 §5) after every
evaluation; ``begin`` tells it the trial's scenario, ``act`` gets the observation and the
env's ``info`` (whose ``ratings`` a rating-driven agent reads: the env counts every rated
evaluation in ``ratings_consumed``).  ``training_ratings`` is the number of ratings the agent
learned from before the trial (the Table P3-2 collection for a learned model, none here).

* :class:`PolicyAgent` — a fitted result's SB3-style policy (``ratings-reward``, its
  unconstrained-W variant), which reads the observation only (P3 §4.4: no ratings online);
* :class:`RandomAdaptation` — one of the 15 options uniformly at random (seeded), the
  "random choice" of Table P3-5 run in closed loop;
* :class:`TherapistRules` — the therapists' heuristic rules of P3 §2.1 as Table P3-6 states
  them per scenario: the therapist who set the scenario up knows its observation and applies
  the rule's settings in turn, one step each (a setting at its limit is skipped), and stops
  when they rate all four phases physiological (rating 3, P3 §4.2) or every rule setting is
  at its limit;
* :class:`BayesianAdaptation` — Bayesian optimisation of the rating sum over the settings
  (GP-UCB, Srinivas et al. 2010) with the one-step moves of the env: a Gaussian process with
  a squared-exponential kernel on the normalised settings is fitted to the rating sums seen
  in the trial (the ratings it consumes), and the move with the largest upper confidence
  bound :math:`\\mu(s) + \\kappa\\,\\sigma(s)` among the 14 one-step neighbours is taken; it
  stops when all four phases are rated 3.  It learns from no data before the trial.
"""

from __future__ import annotations

import gymnasium as gym
import numpy as np

from ioc_envs.envs.gait.scenarios import SCENARIOS, available
from ioc_envs.envs.gait.settings import LOWER, N_SETTINGS, STEPS, UPPER, normalise
from ioc_envs.errors import ConfigError

__all__ = ["PolicyAgent", "RandomAdaptation", "TherapistRules", "BayesianAdaptation", "STOP", "closed_loop_trials",
           "ENV"]

STOP = 0
ENV = "ioc_envs/GaitSettings-v0"


class PolicyAgent:
    """A policy with SB3's ``predict(obs)`` as a trial agent (it ignores ratings)."""

    def __init__(self, policy, training_ratings: int):
        self.policy, self.training_ratings = policy, int(training_ratings)

    def begin(self, scenario: int | None) -> None:
        """Nothing to prepare: the policy acts on the observation alone."""

    def act(self, obs, info) -> int:
        return int(self.policy.predict(obs)[0])


class RandomAdaptation:
    """One of the 15 options uniformly at random (stop included), seeded."""

    training_ratings = 0

    def __init__(self, seed: int):
        self.rng = np.random.default_rng(seed)

    def begin(self, scenario: int | None) -> None:
        """Nothing to prepare."""

    def act(self, obs, info) -> int:
        return int(self.rng.integers(15))


class TherapistRules:
    """The heuristic rule of the trial's scenario (Table P3-6), applied setting after setting."""

    training_ratings = 0

    def begin(self, scenario: int | None) -> None:
        if scenario is None:
            raise ConfigError("TherapistRules needs the trial's scenario (Table P3-6) to know its rule")
        self.rule, self.turn = SCENARIOS[scenario - 1].rule, 0

    def act(self, obs, info) -> int:
        if (np.asarray(info["ratings"]) == 3).all():
            return STOP
        settings = np.asarray(info["settings"], dtype=float)
        for _ in range(len(self.rule)):
            k, direction = self.rule[self.turn % len(self.rule)]
            self.turn += 1
            if (direction > 0 and settings[k] < UPPER[k]) or (direction < 0 and settings[k] > LOWER[k]):
                return 2 * k + 1 if direction > 0 else 2 * k + 2
        return STOP


class BayesianAdaptation:
    """GP-UCB over the settings from the rating sums of the trial (see the module docstring).

    Parameters
    ----------
    length_scale : float
        Kernel length scale in normalised settings (about two steps of a knee setting).
    signal, noise : float
        Prior standard deviation of the rating sum and of a rating (rater noise).
    kappa : float
        Weight of the posterior standard deviation in the upper confidence bound.
    """

    training_ratings = 0

    def __init__(self, length_scale: float = 0.15, signal: float = 3.0, noise: float = 1.0, kappa: float = 2.0):
        self.length_scale, self.signal, self.noise, self.kappa = length_scale, signal, noise, kappa

    def begin(self, scenario: int | None) -> None:
        self.seen, self.sums = [], []

    def _kernel(self, a, b):
        d2 = ((a[:, None, :] - b[None, :, :]) ** 2).sum(-1)
        return self.signal ** 2 * np.exp(-0.5 * d2 / self.length_scale ** 2)

    def posterior(self, candidates: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """GP posterior mean and standard deviation of the rating sum at normalised ``candidates`` (n, 7);
        the prior mean is the mean of the rating sums seen."""
        x, y = np.array(self.seen), np.array(self.sums, dtype=float)
        prior = y.mean()
        K = self._kernel(x, x) + self.noise ** 2 * np.eye(len(x))
        k = self._kernel(candidates, x)
        factor = np.linalg.cholesky(K)
        alpha = np.linalg.solve(factor.T, np.linalg.solve(factor, y - prior))
        v = np.linalg.solve(factor, k.T)
        variance = np.maximum(self.signal ** 2 - (v ** 2).sum(0), 0.0)
        return prior + k @ alpha, np.sqrt(variance)

    def act(self, obs, info) -> int:
        settings = np.asarray(info["settings"], dtype=float)
        self.seen.append(normalise(settings))
        self.sums.append(float(np.sum(info["ratings"])))
        if (np.asarray(info["ratings"]) == 3).all():
            return STOP
        actions, candidates = [], []
        for k in range(N_SETTINGS):
            for sign, action in ((+1, 2 * k + 1), (-1, 2 * k + 2)):
                moved = settings.copy()
                moved[k] = np.clip(moved[k] + sign * STEPS[k], LOWER[k], UPPER[k])
                if moved[k] != settings[k]:
                    actions.append(action)
                    candidates.append(normalise(moved))
        mean, std = self.posterior(np.array(candidates))
        return actions[int(np.argmax(mean + self.kappa * std))]


def closed_loop_trials(agent, subjects, label: str) -> list[dict]:
    """One row per trial of Table P3-7 for ``agent`` on ``subjects`` (see the module docstring).

    Subject i's trial of scenario n is rated by therapist ``(i + n) % 2 + 1`` and seeded with
    ``1000 i + n``; a trial ends at the first physiological gait (``info["physiological"]``),
    on stop or after the env's ``max_adaptations``.
    """
    env, rows = gym.make(ENV), []
    for i, name in enumerate(subjects):
        for number in available(name):
            therapist = ("therapist-1", "therapist-2")[(i + number) % 2]
            obs, info = env.reset(seed=1000 * i + number, options={"subject": name, "scenario": number,
                                                                   "therapist": therapist})
            sums, reached_at, done = [info["rating_sum"]], None, False
            agent.begin(number)
            while not done and reached_at is None:
                obs, _, terminated, truncated, info = env.step(agent.act(obs, info))
                done = terminated or truncated
                if not terminated:
                    sums.append(info["rating_sum"])
                if info["physiological"]:
                    reached_at = info["adaptations"]
            change = np.diff(sums)
            rows.append({"method": label, "subject": name, "scenario": number, "therapist": therapist,
                         "adaptations": info["adaptations"], "reached": reached_at is not None,
                         "improved": float(np.mean(change > 0)) if len(change) else np.nan,
                         "not_degraded": float(np.mean(change >= 0)) if len(change) else np.nan,
                         "ratings_consumed": info["ratings_consumed"], "training_ratings": agent.training_ratings})
    return rows
