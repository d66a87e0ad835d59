"""Segment parameters of a sagittal leg model from height and weight (Winter's table).

The gait-trainer plant of P3 (:mod:`ioc_envs.envs.gait.plant`) scales its segments from the
anthropometric table of D. A. Winter, *Biomechanics and Motor Control of Human Movement*
(4th ed., Wiley 2009), Table 4.1: segment lengths as fractions of the body height H, masses
as fractions of the body mass M, the centre of mass as a fraction of the segment length from
the proximal joint and the radius of gyration about the centre of mass as a fraction of the
segment length.

=========  ============================  ===========  ==============  ================
segment    length / H                    mass / M     COM / length    gyration / length
=========  ============================  ===========  ==============  ================
thigh      0.530 - 0.285 = 0.245         0.100        0.433           0.323
shank      0.285 - 0.039 = 0.246         0.0465       0.433           0.302
foot       0.152 (length), 0.039 (ankle  0.0145       0.50            0.475
           height)
HAT        head, arms and trunk          0.678        (lumped at the pelvis)
=========  ============================  ===========  ==============  ================

The hip joint (greater trochanter) is 0.530 H above the ground in upright standing.
"""

from __future__ import annotations

import dataclasses

from ioc_envs.errors import ConfigError

__all__ = ["Segment", "Body", "WINTER"]

#: Winter (2009) Table 4.1: (length / H, mass / M, COM from proximal / length, gyration about COM / length)
WINTER = {
    "thigh": (0.530 - 0.285, 0.100, 0.433, 0.323),
    "shank": (0.285 - 0.039, 0.0465, 0.433, 0.302),
    "foot": (0.152, 0.0145, 0.50, 0.475),
}
#: HAT (head, arms, trunk) mass fraction, Winter (2009) Table 4.1
HAT_MASS = 0.678
#: hip height (greater trochanter) and ankle height as fractions of H, Winter (2009) Figure 4.1
HIP_HEIGHT, ANKLE_HEIGHT = 0.530, 0.039


@dataclasses.dataclass(frozen=True)
class Segment:
    """One rigid segment: length [m], mass [kg], COM from the proximal joint [m], inertia about the COM [kg m^2]."""

    length: float
    mass: float
    com: float
    inertia: float


@dataclasses.dataclass(frozen=True)
class Body:
    """A subject's body: height [cm] and weight [kg], scaled to segments by :data:`WINTER`.

    Raises
    ------
    ConfigError
        A height outside 120..220 cm or a weight outside 30..200 kg.
    """

    height_cm: float
    weight_kg: float

    def __post_init__(self):
        if not 120.0 <= float(self.height_cm) <= 220.0:
            raise ConfigError(f"body height must lie in 120..220 cm, got {self.height_cm!r}")
        if not 30.0 <= float(self.weight_kg) <= 200.0:
            raise ConfigError(f"body weight must lie in 30..200 kg, got {self.weight_kg!r}")

    @property
    def height(self) -> float:
        """Height in metres."""
        return float(self.height_cm) / 100.0

    def segment(self, name: str) -> Segment:
        """The segment ``name`` (``"thigh"``, ``"shank"`` or ``"foot"``) of this body."""
        length_f, mass_f, com_f, gyr_f = WINTER[name]
        length, mass = length_f * self.height, mass_f * self.weight_kg
        return Segment(length, mass, com_f * length, mass * (gyr_f * length) ** 2)

    @property
    def hat_mass(self) -> float:
        """Mass [kg] of head, arms and trunk, carried by the pelvis."""
        return HAT_MASS * self.weight_kg

    @property
    def hip_height(self) -> float:
        """Hip height [m] in upright standing."""
        return HIP_HEIGHT * self.height

    @property
    def ankle_height(self) -> float:
        """Ankle height [m] above the sole."""
        return ANKLE_HEIGHT * self.height

    @property
    def leg_length(self) -> float:
        """Hip-to-ankle length [m] (thigh plus shank)."""
        return self.segment("thigh").length + self.segment("shank").length
