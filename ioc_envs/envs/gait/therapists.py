"""The hidden therapist model: ratings 1/2/3 per gait phase from the gait actually walked.

P3 §4.2 rates each of the four phases HS, MS, TO, SW with

* 1 — safe, but not physiological;
* 2 — safe, not entirely physiological gait cycle;
* 3 — safe and physiological gait cycle.

A synthetic therapist compares the walk (:func:`ioc_envs.envs.gait.observed.describe`) with
the subject's physiological walk (its physiological settings on the plant with nominal
straps) and scores each phase by a deviation

.. math::

    D_j = \\sum_{k \\in K_j} \\Big(\\frac{d_k - d_k^*}{\\tau_k}\\Big)^2
        + \\sum_{k \\in F_j} \\Big(\\frac{\\max(0,\\, \\sigma_k(d_k - d_k^*))}{\\tau_k}\\Big)^2

over the descriptors :math:`K_j` a therapist judges in phase :math:`j` (two-sided: too large
and too small are both wrong) and the flaws :math:`F_j` (one-sided, direction
:math:`\\sigma_k`: more slipping, dragging, buckling, bouncing, less clearance), with the
tolerances :math:`\\tau_k` of :data:`TOLERANCES`.  The rating is 3 if :math:`\\tilde D_j < 1`,
2 if :math:`\\tilde D_j < 4`, else 1, where :math:`\\tilde D_j = D_j e^{\\sigma \\varepsilon} /
\\rho` carries the rater noise (:math:`\\varepsilon \\sim N(0,1)`) and the therapist's
strictness :math:`\\rho`.  The gait is **physiological** (``info["physiological"]``) when the
noise-free :math:`D_j < 1` in all four phases.

Two therapists differ slightly (:data:`THERAPISTS`): therapist 2 is stricter and noisier,
and straps the subject more loosely (P3 §6.3: the tightness of the straps differs between
therapists), which changes the plant — the servo coupling of
:class:`~ioc_envs.envs.gait.plant.GaitPlant` — for a whole session (drawn once per session
around the therapist's mean).
"""

from __future__ import annotations

import dataclasses

import numpy as np

from ioc_envs.data.ratings import GAIT_PHASES
from ioc_envs.errors import ConfigError

__all__ = ["Therapist", "THERAPISTS", "TOLERANCES", "PHASE_CRITERIA", "deviations", "therapist"]

#: tolerance of each descriptor: a deviation of one tolerance is "not entirely physiological"
TOLERANCES = {"heel_strike": 0.015, "step": 0.05, "hip_flexion": 4.0, "hip_extension": 4.0, "knee_swing": 6.0,
              "knee_stance": 4.0, "buckling": 5.0, "clearance": 0.012, "dragging": 0.08, "slipping": 0.06,
              "bouncing": 0.012}
#: per phase: (two-sided descriptors, one-sided flaws with their bad direction)
PHASE_CRITERIA = {
    "HS": (("heel_strike", "step", "hip_flexion"), (("buckling", +1),)),
    "MS": (("knee_stance",), (("buckling", +1), ("bouncing", +1), ("slipping", +1))),
    "TO": (("hip_extension",), (("slipping", +1), ("dragging", +1))),
    "SW": (("knee_swing", "hip_flexion"), (("clearance", -1), ("dragging", +1))),
}


def deviations(walked: dict[str, float], physiological: dict[str, float]) -> np.ndarray:
    """The noise-free deviations :math:`D_j` (4,) of a walk from the physiological one, phases HS, MS, TO, SW."""
    out = []
    for phase in GAIT_PHASES:
        two_sided, flaws = PHASE_CRITERIA[phase]
        d = sum(((walked[k] - physiological[k]) / TOLERANCES[k]) ** 2 for k in two_sided)
        d += sum((max(0.0, sign * (walked[k] - physiological[k])) / TOLERANCES[k]) ** 2 for k, sign in flaws)
        out.append(d)
    return np.array(out)


@dataclasses.dataclass(frozen=True)
class Therapist:
    """A synthetic therapist.

    Parameters
    ----------
    name : str
    strictness : float
        :math:`\\rho`: deviations count ``1 / strictness`` times (above 1: stricter).
    noise : float
        :math:`\\sigma`, the log-normal rater noise of a deviation.
    strap : float
        Mean strap tightness of the therapist's sessions (1 = nominal).
    strap_spread : float
        Standard deviation of the strap tightness between sessions.
    """

    name: str
    strictness: float = 1.0
    noise: float = 0.2
    strap: float = 1.0
    strap_spread: float = 0.03

    def session_strap(self, rng: np.random.Generator) -> float:
        """The strap tightness of one session (a subject strapped in once)."""
        return float(np.clip(self.strap + self.strap_spread * rng.standard_normal(), 0.6, 1.2))

    def rate(self, deviation: np.ndarray, rng: np.random.Generator | None) -> np.ndarray:
        """Ratings (4,) in 1..3 of phase deviations :math:`D_j`; ``rng=None`` rates without noise."""
        d = np.asarray(deviation, dtype=float) * self.strictness
        if rng is not None:
            d = d * np.exp(self.noise * rng.standard_normal(d.shape))
        return np.where(d < 1.0, 3, np.where(d < 4.0, 2, 1))


#: the two therapists of the study (P3 §6: two therapists assessed the trials)
THERAPISTS = {"therapist-1": Therapist("therapist-1", strictness=1.0, noise=0.2, strap=1.0),
              "therapist-2": Therapist("therapist-2", strictness=1.15, noise=0.25, strap=0.92)}


def therapist(name: str) -> Therapist:
    """The therapist ``name`` of :data:`THERAPISTS`."""
    if name not in THERAPISTS:
        raise ConfigError(f"unknown therapist {name!r}; valid: {sorted(THERAPISTS)}")
    return THERAPISTS[name]
