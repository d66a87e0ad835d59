"""``ioc_envs/GaitSettings-v0``: adapting the settings of a gait trainer to walk a subject physiologically (P3).

### Description

The Lokomat gait trainer of P3 walks a passive subject along reference trajectories of hip
and knee that its input settings define (Table P3-1).  Here the subject is a MuJoCo model
(:mod:`ioc_envs.envs.gait.plant`: a sagittal two-leg body scaled from Winter's anthropometric
table, stiff position servos at hip and knee, the pelvis held by the frame, a treadmill belt
under passive feet with contact and friction, bodyweight support as a vertical force on the
pelvis).  An episode is one closed-loop trial of P3 §6: it starts from the initial settings of
one of the ten test scenarios of Table P3-6 (settings that make the subject's gait show the
scenario's observation, :mod:`ioc_envs.envs.gait.scenarios`), and each step adapts one setting
by one step (or stops).  After each adaptation the subject walks 15 gait cycles (3 of
transient), the Lokomat measures the 48 features of Table P3-3 on the gait-index windows of
Figure P3-5 (with sensor noise, :mod:`ioc_envs.envs.gait.features`), and a hidden therapist
rates each of the four phases 1, 2 or 3 (P3 §4.2, with rater noise,
:mod:`ioc_envs.envs.gait.therapists`).

### Action Space

``Discrete(15)`` (P3 §5: "15 options"):

| action      | adaptation                                              |
|-------------|---------------------------------------------------------|
| 0           | stop (no adaptation; the trial ends)                    |
| 2k+1        | setting k up by its step (k = 0..6, Table P3-1 order)   |
| 2k+2        | setting k down by its step                              |

Settings: 0 hip range of motion (3°), 1 hip offset (1°), 2 knee range of motion (3°), 3 knee
offset (1°), 4 treadmill speed (0.1 km/h), 5 orthosis speed (0.01), 6 bodyweight support
(continuous on the device; 5 kg here).  Guidance force 100 % and pelvic 0 cm are fixed.  An
adaptation beyond a setting's range (Table P3-1) leaves it at the limit (``info["action"]``
is then zero for it); an invalid action raises :class:`~ioc_envs.DataError`.

### Observation Space

``Box(-inf, inf, (55,), float64)``: the 48 measured features (phases HS, MS, TO, SW; per phase
Table P3-3's hip power mean, hip angle min/max/range, hip torque mean/variance and the same
for the knee; SI units) followed by the 7 settings normalised to [0, 1] by Table P3-1's ranges.

### Rewards

The change of the therapist's rating sum :math:`r_{HS} + r_{MS} + r_{TO} + r_{SW}` (4..12,
Figure P3-7) caused by the adaptation; 0 for stop.

### Starting State

Options of ``reset``: ``subject`` (a test subject ``test-01`` .. ``test-10`` of Table P3-7, or a
training subject), ``therapist`` (``therapist-1`` or ``therapist-2``, who rates and straps the
subject in for the whole episode, P3 §6.3), ``scenario`` (1..10 of Table P3-6) or
``initial_settings`` (7 values, instead of a scenario).  Missing options are drawn from
``self.np_random`` (a scenario among those the plant produces on the subject).

### Episode End

Terminated on stop; truncated after ``max_adaptations`` adaptations (default 20).

### Info

``ratings`` (4 phase ratings), ``rating_sum``, ``ratings_consumed`` (4 per rated evaluation,
the initial one included), ``physiological`` (whether the gait is physiological: every
phase within the therapists' tolerance, noise-free), ``settings`` (Table P3-1 units),
``action`` (the applied setting change), ``subject``, ``therapist``, ``scenario``,
``adaptations``.

### Arguments

``gymnasium.make("ioc_envs/GaitSettings-v0", subjects="test", max_adaptations=20)``;
``subjects`` is ``"test"``, ``"training"`` or ``"all"`` (the subjects ``reset`` draws from).

### Data

The ratings data kind (P3-2): :func:`ioc_envs.envs.gait.collection.collect_ratings` rates the
32 sets of Table P3-2 for each training subject (:class:`ioc_envs.Ratings`).  The env's spec
(:meth:`GaitSettingsParams.build_spec`) states the settings as the state (bounds: Table P3-1's
ranges), the adaptations as inputs (bounds: the steps) and a quadratic family in the
normalised settings; the thesis method learns its reward in feature space from the ratings.

### Measured relations (where the plant departs from P3)

Each setting moves the feature it physically should (tests/ioc_envs/envs/gait/test_plant.py):
hip ROM up widens the hip's swing range, hip offset up shifts the hip's minimum at push-off
towards flexion, knee ROM up raises the peak swing flexion by the same angle, knee offset up
raises the stance knee flexion, treadmill speed up increases the hip's flexing torque at
push-off (the belt pulls the foot back), orthosis speed up increases the hip power in
swing, bodyweight support up raises the mean knee torque at heel strike (less load to hold).
The heuristics of P3 §2.1 and Table P3-6 hold only in part: late heel strike follows a larger
hip offset (as in P3), but a larger hip range of motion makes the heel strike *earlier* on
this plant; slipping grows with a mismatch of treadmill and orthosis speed in either
direction; knee buckling appears under low support and also when the belt drags the foot
(faster belt); bouncing is weak (the frame damps the pelvis) and is produced by a larger hip
range of motion rather than by speed or support on most subjects.  The plant produces 81 of
the 100 (test subject, scenario) pairs (:func:`ioc_envs.envs.gait.scenarios.available`):
scenario 9 (large steps with an early heel strike) on no test subject (they need opposite hip
settings, measured in :mod:`ioc_envs.envs.gait.scenarios`); scenario 1 not on
test-01 and test-09, 3 not on test-09 and test-10, 5 not on test-03 and test-10, 8 not on
test-09 and test-10, 10 not on test-02.  Where the opposite of Table P3-6's rule does not
cause the observation, a single setting does (mostly the hip range of motion: bouncing and
slipping come with a larger one, knee buckling with a smaller one on several subjects).

### Version History

* v0: initial version (issue 15).

Thesis source: P3 (Tables P3-1 to P3-7, Figures P3-5 to P3-7).
"""

from __future__ import annotations

import dataclasses
from typing import Any, ClassVar

import casadi as ca
import gymnasium as gym
import numpy as np
from gymnasium import spaces

from ioc_envs.core.problem import ProblemSpec
from ioc_envs.envs.base import Demonstrator, EnvParams
from ioc_envs.envs.gait.features import N_FEATURES
from ioc_envs.envs.gait.scenarios import draw, scenario_settings
from ioc_envs.envs.gait.session import Session
from ioc_envs.envs.gait.settings import LOWER, N_SETTINGS, SETTING_NAMES, STEPS, UPPER, check_settings, normalise
from ioc_envs.envs.gait.subjects import subject, subject_names
from ioc_envs.envs.gait.therapists import THERAPISTS
from ioc_envs.errors import ConfigError, DataError

__all__ = ["GaitSettingsParams", "GaitSettingsEnv", "N_ACTIONS", "STOP", "adaptation"]

N_ACTIONS = 2 * N_SETTINGS + 1
STOP = 0
ENV_ID = "ioc_envs/GaitSettings-v0"


def adaptation(action: int) -> np.ndarray:
    """The setting change (7,) of a discrete action (zero for stop).

    Raises
    ------
    DataError
        If ``action`` is not an integer in 0..14.
    """
    a = np.asarray(action)
    if a.shape != () or a.dtype.kind not in "iu" or not 0 <= int(a) < N_ACTIONS:
        raise DataError(f"GaitSettings-v0 actions are integers 0..{N_ACTIONS - 1}, got {action!r}")
    a = int(a)
    change = np.zeros(N_SETTINGS)
    if a != STOP:
        k, down = divmod(a - 1, 2)
        change[k] = -STEPS[k] if down else STEPS[k]
    return change


@dataclasses.dataclass(frozen=True)
class GaitSettingsParams(EnvParams):
    """Parameters of ``GaitSettings-v0`` (see the module docstring).

    Parameters
    ----------
    subjects : str
        The subject group ``reset`` draws from: ``"test"`` (Table P3-7), ``"training"`` or ``"all"``.
    max_adaptations : int
        Adaptations per trial before truncation.
    """

    env_id: ClassVar[str] = ENV_ID
    truth_fields: ClassVar[tuple[str, ...]] = ()
    data_kinds: ClassVar[tuple[str, ...]] = ("ratings",)

    subjects: str = "test"
    max_adaptations: int = 20

    def __post_init__(self):
        subject_names(self.subjects)
        if not (isinstance(self.max_adaptations, int) and self.max_adaptations >= 1):
            raise ConfigError(f"max_adaptations must be a positive integer, got {self.max_adaptations!r}")

    def build_spec(self) -> ProblemSpec:
        """The settings (Table P3-1 units) as the state, adaptations as the inputs, one per step.

        State bounds are the ranges of Table P3-1, input bounds the adaptation steps (what the
        ratings method normalises with, P3 §4.4).  The objective family is quadratic in the
        normalised settings, :math:`\\sum_k \\theta_k (\\tilde s_k - \\tfrac12)^2` — what
        settings-space baselines may fit; the therapists' rating is no member of it (its truth is
        the hidden therapist model).
        """
        span = UPPER - LOWER

        def features(x, u):
            return ca.vertcat(*[((x[k] - LOWER[k]) / span[k] - 0.5) ** 2 for k in range(N_SETTINGS)])

        return ProblemSpec.from_stage_cost(
            name=ENV_ID, n_x=N_SETTINGS, n_u=N_SETTINGS, horizon=self.max_adaptations,
            dynamics=lambda x, u: x + u, stage_features=features,
            param_names=tuple(f"q_{n}" for n in SETTING_NAMES), input_bounds=(-STEPS, STEPS),
            state_bounds=(LOWER, UPPER),
            description="gait trainer: 7 settings (Table P3-1) -> 48 gait features + therapist ratings (P3)",
            env_id=ENV_ID, env_kwargs=self.family_kwargs())

    def truth(self) -> dict[str, np.ndarray]:
        """The hidden physiological settings (n_subjects, 7) of the group, for evaluation code only."""
        return {"physiological_settings": np.array([subject(n).physiological for n in subject_names(self.subjects)])}

    def sample_initial_state(self, rng: np.random.Generator) -> np.ndarray:
        """Normalised initial settings of a random scenario on a random subject of the group."""
        name = subject_names(self.subjects)[rng.integers(len(subject_names(self.subjects)))]
        return normalise(draw(name, rng)[1])

    def stage_costs(self, states: np.ndarray, inputs: np.ndarray) -> np.ndarray:
        raise ConfigError(f"{ENV_ID} has no true stage cost: its reward is the therapists' rating change")

    def misspecified_demonstrator(self) -> Demonstrator:
        raise ConfigError(f"{ENV_ID} generates ratings, not demonstrations")

    def expert(self):
        raise ConfigError(f"{ENV_ID} generates ratings, not demonstrations: it has no optimal controller")


class GaitSettingsEnv(gym.Env):
    """The gait-trainer env of P3 (see the module docstring for spaces, reward, options and info)."""

    metadata: ClassVar[dict[str, Any]] = {"render_modes": []}

    def __init__(self, render_mode: str | None = None, **kwargs):
        if render_mode is not None:
            raise ConfigError(f"GaitSettings-v0 has no render modes, got render_mode={render_mode!r}")
        self.render_mode = None
        self.params = GaitSettingsParams.from_kwargs(**kwargs)
        self.action_space = spaces.Discrete(N_ACTIONS)
        self.observation_space = spaces.Box(-np.inf, np.inf, (N_FEATURES + N_SETTINGS,), np.float64)
        self._session: Session | None = None

    def _observe(self, settings: np.ndarray) -> np.ndarray:
        """Evaluate ``settings`` (walk, measure, rate) and return the observation."""
        self._last = self._session.evaluate(settings)
        self._ratings_consumed += self._last.ratings.size
        return np.r_[self._last.features, normalise(settings)].astype(np.float64)

    def _info(self, applied: np.ndarray) -> dict:
        e = self._last
        return {"ratings": e.ratings.copy(), "rating_sum": int(e.ratings.sum()),
                "ratings_consumed": self._ratings_consumed, "physiological": e.physiological,
                "settings": self._settings.copy(), "subject": self._session.subject.name,
                "therapist": self._session.therapist.name, "scenario": self._scenario,
                "adaptations": self._adaptations, "action": applied}

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        options = dict(options or {})
        unknown = sorted(set(options) - {"subject", "therapist", "scenario", "initial_settings"})
        if unknown:
            raise ConfigError(f"GaitSettings-v0 reset got unknown option(s) {unknown}; valid: "
                              "subject, therapist, scenario, initial_settings")
        rng = self.np_random
        names = subject_names(self.params.subjects)
        name = options.get("subject") or names[int(rng.integers(len(names)))]
        therapists = sorted(THERAPISTS)
        rater = options.get("therapist") or therapists[int(rng.integers(len(therapists)))]
        if "initial_settings" in options:
            if options.get("scenario") is not None:
                raise ConfigError("give either a scenario or initial_settings, not both")
            settings, self._scenario = check_settings(options["initial_settings"]), None
        else:
            number = options.get("scenario")
            if number is None:
                number, settings = draw(name, rng)
            else:
                settings = scenario_settings(name, number)[0]
            self._scenario = int(number)
        self._session = Session(name, rater, rng)
        self._ratings_consumed, self._adaptations, self._stopped = 0, 0, False
        self._settings = settings
        obs = self._observe(settings)
        return obs, self._info(np.zeros(N_SETTINGS))

    def step(self, action):
        if self._session is None:
            raise RuntimeError("call reset() before step()")
        if self._adaptations >= self.params.max_adaptations or self._stopped:
            raise RuntimeError("episode is over; call reset()")
        change = adaptation(action)
        if not change.any():
            self._stopped = True
            return np.r_[self._last.features, normalise(self._settings)], 0.0, True, False, self._info(change)
        before = int(self._last.ratings.sum())
        settings = np.clip(self._settings + change, LOWER, UPPER)
        applied, self._settings = settings - self._settings, settings
        self._adaptations += 1
        obs = self._observe(settings)
        info = self._info(applied)
        truncated = self._adaptations >= self.params.max_adaptations
        return obs, float(info["rating_sum"] - before), False, truncated, info
