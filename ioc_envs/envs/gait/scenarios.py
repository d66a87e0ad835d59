"""The test scenarios of Table P3-6: initial settings that make a subject's gait show an observation.

In the closed-loop trials of P3 §6.1 experienced therapists chose, for each subject, initial
settings "until the respective observation was present".  The synthetic therapists do the
same: starting from the subject's physiological settings they move the settings against the
therapists' heuristic rule of the scenario (the rule's opposite causes the flaw it corrects)
one step at a time — each setting of the rule by one step of Table P3-1 per round — until
every observation of the scenario is present on the plant (nominal straps, noise-free).
Where the rule's opposite does not produce the observation on this plant within
:data:`MAX_ROUNDS` rounds, single settings are tried next (each direction, up to
:data:`MAX_ROUNDS` steps), and the first that produces it is taken; :func:`scenario_settings`
reports which.  On this plant scenario 9 (large steps with an *early* heel strike) is produced
on no test subject, and :func:`scenario_settings` raises for it: measured on test-05
(deviations from its physiological walk in the therapists' tolerances), the two observations
need opposite settings:

* a larger step needs more hip flexion at the end of swing (hip range of motion up), and a
  flexed thigh lifts the heel in terminal swing (+1.6 tolerances of step, +0.7 of heel height
  at hip ROM + 12°);
* a lower heel in terminal swing needs hip extension (hip offset down: -3° gives -0.72
  tolerances of heel height) and it shortens the step (-2.9 tolerances);
* the heel cannot drop by much more than one tolerance (15 mm) anyway: the physiological
  terminal-swing heel height of the test subjects is 18-41 mm (test-05: 28.5 mm) and the heel
  meets the belt at about 13 mm, so the lowest heel of a grid over hip ROM (+0° up to its 59° limit), hip
  offset (0 .. -8°), knee ROM (0 .. -18°), treadmill speed (0 .. -0.3 km/h) and bodyweight
  support (0 .. -30 kg) on test-05 is -1.02 tolerances, and only with a step 1.4-2.0
  tolerances *short*; the largest heel drop with a large step is -0.77 tolerances (hip ROM
  +12°, knee ROM -9°, hip offset -3°).

An **observation** is present when its descriptor (:mod:`ioc_envs.envs.gait.observed`)
deviates from the subject's physiological walk by more than the therapists' tolerance
(:data:`~ioc_envs.envs.gait.therapists.TOLERANCES`) in its direction.
"""

from __future__ import annotations

import dataclasses
import functools

import numpy as np

from ioc_envs.envs.gait.observed import describe
from ioc_envs.envs.gait.session import physiological_walk
from ioc_envs.envs.gait.settings import LOWER, N_SETTINGS, SETTING_NAMES, STEPS, UPPER
from ioc_envs.envs.gait.subjects import subject
from ioc_envs.envs.gait.therapists import TOLERANCES
from ioc_envs.errors import ConfigError

__all__ = ["OBSERVATIONS", "SCENARIOS", "Scenario", "observations", "scenario_settings", "available",
           "draw", "MAX_ROUNDS"]

#: observation -> (descriptor, direction in which it is a flaw)
OBSERVATIONS = {
    "limited foot clearance": ("clearance", -1), "short steps": ("step", -1), "large steps": ("step", +1),
    "foot dragging": ("dragging", +1), "late heel strike": ("heel_strike", +1),
    "early heel strike": ("heel_strike", -1), "hip extension": ("hip_extension", +1),
    "bouncing": ("bouncing", +1), "foot slipping": ("slipping", +1), "knee buckling": ("buckling", +1),
}
#: rounds of one step per setting that a scenario's search tries per direction
MAX_ROUNDS = 5


@dataclasses.dataclass(frozen=True)
class Scenario:
    """One row of Table P3-6: the observations and the therapists' heuristic rule (setting index, direction)."""

    number: int
    observations: tuple[str, ...]
    rule: tuple[tuple[int, int], ...]

    @property
    def rule_text(self) -> str:
        return ", ".join(f"{SETTING_NAMES[k]} {'up' if d > 0 else 'down'}" for k, d in self.rule)


#: Table P3-6 (settings: 0 hip ROM, 1 hip offset, 2 knee ROM, 3 knee offset, 4 speed, 5 orthosis speed, 6 BWS)
SCENARIOS = (
    Scenario(1, ("limited foot clearance",), ((2, +1),)),
    Scenario(2, ("short steps",), ((0, +1), (4, +1))),
    Scenario(3, ("foot dragging",), ((4, -1), (5, +1))),
    Scenario(4, ("large steps", "late heel strike"), ((0, -1), (1, -1))),
    Scenario(5, ("short steps", "hip extension"), ((0, +1), (1, +1))),
    Scenario(6, ("bouncing",), ((4, -1), (6, -1))),
    Scenario(7, ("foot slipping",), ((2, -1), (5, -1))),
    Scenario(8, ("knee buckling",), ((2, +1), (6, +1))),
    Scenario(9, ("large steps", "early heel strike"), ((0, -1), (1, +1), (4, +1))),
    Scenario(10, ("large steps", "late heel strike", "foot slipping"), ((0, -1), (1, -1), (2, -1), (5, -1))),
)


def observations(walked: dict[str, float], physiological: dict[str, float]) -> tuple[str, ...]:
    """The observations of :data:`OBSERVATIONS` present in a walk, compared with the physiological one."""
    return tuple(name for name, (k, sign) in OBSERVATIONS.items()
                 if sign * (walked[k] - physiological[k]) > TOLERANCES[k])


def _direction(moves) -> np.ndarray:
    d = np.zeros(N_SETTINGS)
    for k, sign in moves:
        d[k] = -sign * STEPS[k]          # against the rule
    return d


def scenario_settings(name: str, number: int) -> tuple[np.ndarray, str]:
    """Initial settings (7,) of scenario ``number`` for subject ``name`` and how they were found.

    Returns
    -------
    settings : ndarray (7,)
    found_by : str
        ``"rule"`` (the opposite of Table P3-6's rule) or ``"<setting> up|down"`` (a single setting).

    Raises
    ------
    ConfigError
        Unknown scenario, or no searched direction produces the observation on this subject.
    """
    if not isinstance(number, (int, np.integer)) or isinstance(number, bool) or not 1 <= number <= len(SCENARIOS):
        raise ConfigError(f"unknown scenario {number!r}; Table P3-6 has scenarios 1..{len(SCENARIOS)}")
    found = _search(name, int(number))
    if found is None:
        raise ConfigError(f"no initial settings produce the observations {SCENARIOS[number - 1].observations} "
                          f"of scenario {number} on subject {name}")
    return found[0].copy(), found[1]


def draw(name: str, rng: np.random.Generator) -> tuple[int, np.ndarray]:
    """A random scenario that the plant produces on subject ``name``: its number and initial settings.

    The scenarios are tried in a random order (drawn from ``rng``) and the first produced is
    taken, so only the scenarios before it are searched.

    Raises
    ------
    ConfigError
        If the plant produces no scenario on this subject.
    """
    for number in rng.permutation(len(SCENARIOS)) + 1:
        found = _search(name, int(number))
        if found is not None:
            return int(number), found[0].copy()
    raise ConfigError(f"the plant produces no scenario of Table P3-6 on subject {name}")


def available(name: str) -> tuple[int, ...]:
    """The scenarios of Table P3-6 that the plant produces on subject ``name``."""
    return tuple(sc.number for sc in SCENARIOS if _search(name, sc.number) is not None)


@functools.lru_cache(maxsize=None)
def _search(name: str, number: int) -> tuple[np.ndarray, str] | None:
    """The search of :func:`scenario_settings` (cached, failures included); None if nothing produces it."""
    scenario, s = SCENARIOS[number - 1], subject(name)
    reference, plant = physiological_walk(name), s.plant()
    tried = set()

    def produces(settings) -> bool:
        key = tuple(settings)
        if key in tried:
            return False
        tried.add(key)
        return set(scenario.observations) <= set(observations(describe(plant.walk(settings)), reference))

    # the rule's opposite, all its settings one step per round
    rule = _direction(scenario.rule)
    for rounds in range(1, MAX_ROUNDS + 1):
        settings = np.clip(s.physiological + rounds * rule, LOWER, UPPER)
        if produces(settings):
            return settings, "rule"
    # single settings
    for k in range(N_SETTINGS):
        for sign in (+1, -1):
            for rounds in range(1, MAX_ROUNDS + 1):
                settings = np.clip(s.physiological + rounds * sign * STEPS[k] * np.eye(N_SETTINGS)[k], LOWER, UPPER)
                if produces(settings):
                    return settings, f"{SETTING_NAMES[k]} {'up' if sign > 0 else 'down'}"
    return None
