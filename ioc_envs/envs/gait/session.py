"""One therapy session: a subject strapped into the gait trainer by a therapist.

A session evaluates settings as the study of P3 does (§4.2): the subject walks until the
gait is in steady state, the Lokomat records the 48 features (with sensor noise) and the
therapist rates the four phases (with rater noise).  The strap tightness of the session is
the therapist's (:meth:`~ioc_envs.envs.gait.therapists.Therapist.session_strap`).
"""

from __future__ import annotations

import dataclasses
import functools

import numpy as np

from ioc_envs.envs.gait.features import SensorNoise, gait_features
from ioc_envs.envs.gait.observed import describe
from ioc_envs.envs.gait.plant import GaitPlant
from ioc_envs.envs.gait.subjects import Subject, subject
from ioc_envs.envs.gait.therapists import Therapist, deviations, therapist

__all__ = ["Evaluation", "Session", "physiological_walk"]


@functools.lru_cache(maxsize=None)
def physiological_walk(name: str) -> dict[str, float]:
    """Descriptors of subject ``name``'s walk at its physiological settings (nominal straps)."""
    s = subject(name)
    return describe(s.plant().walk(s.physiological))


@dataclasses.dataclass(frozen=True)
class Evaluation:
    """The outcome of one setting evaluation.

    Attributes
    ----------
    settings : ndarray (7,)
    features : ndarray (48,)
        Measured features (sensor noise included).
    ratings : ndarray of int (4,)
        The therapist's ratings of HS, MS, TO, SW.
    deviation : ndarray (4,)
        Noise-free phase deviations :math:`D_j` (hidden: for evaluation code).
    descriptors : dict
        What the therapist saw (hidden).
    """

    settings: np.ndarray
    features: np.ndarray
    ratings: np.ndarray
    deviation: np.ndarray
    descriptors: dict

    @property
    def physiological(self) -> bool:
        """Whether the gait is physiological: every phase within tolerance, noise-free."""
        return bool((self.deviation < 1.0).all())


@dataclasses.dataclass
class Session:
    """A subject in the gait trainer with a therapist.

    Parameters
    ----------
    subject : str or Subject
    therapist : str or Therapist
    rng : numpy.random.Generator
        Source of the strap tightness, the sensor noise and the rater noise.
    noise : SensorNoise
    """

    subject: Subject | str
    therapist: Therapist | str
    rng: np.random.Generator
    noise: SensorNoise = SensorNoise()

    def __post_init__(self):
        if isinstance(self.subject, str):
            self.subject = subject(self.subject)
        if isinstance(self.therapist, str):
            self.therapist = therapist(self.therapist)
        self.strap = self.therapist.session_strap(self.rng)
        self.plant = GaitPlant(self.subject.body, strap=self.strap)

    def evaluate(self, settings, *, rate: bool = True) -> Evaluation:
        """Walk ``settings``, measure the features and (if ``rate``) have the therapist rate the phases."""
        walk = self.plant.walk(settings)
        seen = describe(walk)
        deviation = deviations(seen, physiological_walk(self.subject.name))
        ratings = self.therapist.rate(deviation, self.rng) if rate else np.zeros(4, dtype=int)
        return Evaluation(np.array(settings, dtype=float), gait_features(walk, self.rng, self.noise), ratings,
                          deviation, seen)
