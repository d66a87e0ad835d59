"""Synthetic subjects of the gait study of P3: bodies and their physiological settings.

P3 §4.2 collected ratings from 16 nondisabled subjects (158-193 cm, 52-93 kg) and tested the
controller on 10 further subjects with the body types of Table P3-7.  The synthetic subjects
here have those bodies: the training bodies are a seeded draw in the thesis' ranges
(:data:`TRAINING_BODIES`), the test bodies are Table P3-7's (:data:`TEST_BODIES`).

Each subject's **physiological settings** (the "initial physiological gait", IPG, that the
therapists tune first, P3 §4.2) depend on the body and on the individual:

* treadmill speed :math:`v^* = 1.9\\,\\sqrt{L / 0.86\\,\\mathrm{m}}` km/h (walking at the same
  Froude number :math:`v^2 / gL` for the leg length :math:`L`), plus an individual deviation
  (s.d. 0.1 km/h), within the 1.4-2.3 km/h of the closed-loop trials (P3 §6.1);
* hip range of motion :math:`42° - 4°(L - 0.86\\,\\mathrm{m})/0.1\\,\\mathrm{m}` (taller
  subjects reach their stride with smaller angles), hip offset 3°, knee offset 3°, each with
  an individual deviation (s.d. one step of Table P3-1);
* bodyweight support 30 % of the body weight (s.d. 3 kg);
* orthosis speed: the cadence at which the feet move with the belt — the orthosis speed on
  the grid of Table P3-1 that minimises the foot's slipping plus :data:`DRAG_WEIGHT` times
  its dragging on the plant (a coarse and a fine search over the grid, each candidate walked
  on the MuJoCo plant), so the physiological gait neither slips nor drags;
* knee range of motion 60° (s.d. one step), raised step by step (at most
  :data:`MAX_KNEE_STEPS`) until the toe clears the belt in mid swing (long feet need more
  knee flexion).

All are rounded to the steps of Table P3-1.  Their walk on the plant (nominal straps) is the
reference the therapists rate against (:mod:`ioc_envs.envs.gait.therapists`).
"""

from __future__ import annotations

import dataclasses
import functools

import numpy as np

from ioc_envs.envs.gait.anthropometry import Body
from ioc_envs.envs.gait.observed import describe
from ioc_envs.envs.gait.plant import GaitPlant
from ioc_envs.envs.gait.settings import LOWER, STEPS, UPPER, snap
from ioc_envs.errors import ConfigError

__all__ = ["Subject", "TRAINING_BODIES", "TEST_BODIES", "subject", "subject_names", "physiological_settings"]

#: Table P3-7: height [cm], weight [kg] of the ten test subjects
TEST_BODIES = ((193, 93), (195, 100), (163, 53), (175, 85), (172, 68), (190, 85), (167, 85), (180, 75),
               (167, 64), (161, 48))
#: 16 training bodies in P3 §4.2's ranges (158-193 cm, 52-93 kg), drawn once with seed 1893
TRAINING_BODIES = tuple(
    (float(h), float(w)) for h, w in zip(
        np.round(np.r_[158.0, 193.0, np.random.default_rng(1893).uniform(158, 193, 14)]),
        np.round(np.r_[52.0, 93.0, np.random.default_rng(1894).uniform(52, 93, 14)])))
#: seed of the individual deviations of the physiological settings
SUBJECT_SEED = 3
#: weight of dragging against slipping [m/s] when the physiological cadence is sought
DRAG_WEIGHT = 0.5
#: share of the mid-swing window with the toe on the belt that still counts as clearing it
CLEAR_SWING = 0.02
#: at most this many knee ROM steps are added for clearance
MAX_KNEE_STEPS = 5


@dataclasses.dataclass(frozen=True)
class Subject:
    """A synthetic subject: name, body and physiological settings (Table P3-1 units)."""

    name: str
    body: Body
    physiological: np.ndarray

    def plant(self, strap: float = 1.0) -> GaitPlant:
        """The subject in the gait trainer with straps of tightness ``strap``."""
        return GaitPlant(self.body, strap=strap)


def subject_names(group: str = "all") -> tuple[str, ...]:
    """Names of the ``"training"`` (``train-01`` ..), ``"test"`` (``test-01`` ..) or ``"all"`` subjects."""
    train = tuple(f"train-{i + 1:02d}" for i in range(len(TRAINING_BODIES)))
    test = tuple(f"test-{i + 1:02d}" for i in range(len(TEST_BODIES)))
    groups = {"training": train, "test": test, "all": train + test}
    if group not in groups:
        raise ConfigError(f"unknown subject group {group!r}; valid: {sorted(groups)}")
    return groups[group]


def _body(name: str) -> Body:
    group, _, number = name.partition("-")
    table = {"train": TRAINING_BODIES, "test": TEST_BODIES}.get(group)
    if table is None or not number.isdigit() or not 1 <= int(number) <= len(table):
        raise ConfigError(f"unknown subject {name!r}; valid: {subject_names()}")
    return Body(*table[int(number) - 1])


def _individual(name: str) -> np.ndarray:
    """Seeded individual deviations (standard normal, 7) of subject ``name``."""
    index = subject_names().index(name)
    return np.random.default_rng([SUBJECT_SEED, index]).standard_normal(7)


def _flaws(plant: GaitPlant, settings: np.ndarray) -> tuple[float, float]:
    """Slipping [m/s] and dragging (share of mid swing) of a short walk."""
    d = describe(plant.walk(settings, n_cycles=8, transient=3))
    return d["slipping"], d["dragging"]


def physiological_settings(name: str) -> np.ndarray:
    """The physiological settings (7,) of subject ``name`` (see the module docstring)."""
    body, z = _body(name), _individual(name)
    leg = body.leg_length
    s = np.array([42.0 - 4.0 * (leg - 0.86) / 0.1, 3.0, 60.0, 3.0, 1.9 * np.sqrt(leg / 0.86), 0.45,
                  0.30 * body.weight_kg])
    s += z * np.array([STEPS[0], STEPS[1], STEPS[2], STEPS[3], 0.1, 0.0, 3.0])
    s[4] = np.clip(s[4], 1.4, 2.3)
    s = snap(s)
    s[6] = np.clip(np.round(s[6] / STEPS[6]) * STEPS[6], LOWER[6], UPPER[6])
    plant = GaitPlant(body)

    def flaws(knee_rom, orthosis_speed):
        trial = s.copy()
        trial[2], trial[5] = knee_rom, orthosis_speed
        slip, drag = _flaws(plant, trial)
        return slip + DRAG_WEIGHT * drag

    # orthosis speed: the least slipping and dragging on a coarse grid, then on the steps around it
    coarse = np.round(np.arange(0.20, 0.80 + 1e-9, 0.05), 2)
    best = coarse[np.argmin([flaws(s[2], v) for v in coarse])]
    fine = np.round(np.arange(max(best - 0.04, LOWER[5]), min(best + 0.04, UPPER[5]) + 1e-9, STEPS[5]), 2)
    s[5] = fine[np.argmin([flaws(s[2], v) for v in fine])]
    # knee range of motion: enough flexion for the foot to clear the belt in swing
    for _ in range(MAX_KNEE_STEPS):
        if _flaws(plant, s)[1] <= CLEAR_SWING or s[2] + STEPS[2] > UPPER[2]:
            break
        s[2] += STEPS[2]
    return np.clip(s, LOWER, UPPER)


@functools.lru_cache(maxsize=None)
def subject(name: str) -> Subject:
    """The subject ``name`` (cached; its physiological settings need a few plant walks)."""
    return Subject(name, _body(name), physiological_settings(name))
