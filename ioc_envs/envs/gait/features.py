"""The 48 gait features of P3 (Table P3-3 per gait phase, windows of Figure P3-5).

The gait index (the sawtooth of Figure P3-5) cuts every cycle into the four rated phases:
heel strike HS = 34.5-47.5 %, mid stance MS = 47.5-65.5 %, toe off TO = 84.5-92.5 % and mid
swing SW = 9.5-21.5 % of the gait index.  In each window the twelve features of Table P3-3
are computed from the measured signals,

====  =====  ===========  =====  ========
#     joint  signal       unit   feature
====  =====  ===========  =====  ========
x1    hip    joint power  W      mean
x2    hip    angle        rad    min
x3    hip    angle        rad    max
x4    hip    angle        rad    range
x5    hip    torque       Nm     mean
x6    hip    torque       Nm     variance
x7-12 knee   (the same)
====  =====  ===========  =====  ========

and averaged over the steady-state cycles (and over both legs: the settings are symmetric,
P3 §4), giving :math:`x = [x_{HS}; x_{MS}; x_{TO}; x_{SW}] \\in \\mathbb{R}^{48}` (P3 §4.3).
The Lokomat's sensors are noisy: white noise of :class:`SensorNoise` is added to the
recorded angles and torques before the features are computed (power from the noisy torque).
"""

from __future__ import annotations

import dataclasses

import numpy as np

from ioc_envs.data.ratings import GAIT_PHASES
from ioc_envs.envs.gait.plant import Walk

__all__ = ["WINDOWS", "PHASE_FEATURES", "FEATURE_NAMES", "N_FEATURES", "SensorNoise", "gait_features", "windows"]

#: gait-index windows of the rated phases (Figure P3-5)
WINDOWS = {"HS": (0.345, 0.475), "MS": (0.475, 0.655), "TO": (0.845, 0.925), "SW": (0.095, 0.215)}
#: Table P3-3, per joint
_SIGNAL_FEATURES = ("power_mean", "angle_min", "angle_max", "angle_range", "torque_mean", "torque_var")
PHASE_FEATURES = tuple(f"{j}_{f}" for j in ("hip", "knee") for f in _SIGNAL_FEATURES)
FEATURE_NAMES = tuple(f"{p}_{f}" for p in GAIT_PHASES for f in PHASE_FEATURES)
N_FEATURES = len(FEATURE_NAMES)


@dataclasses.dataclass(frozen=True)
class SensorNoise:
    """Standard deviations of the white measurement noise per sample.

    Parameters
    ----------
    angle : float
        Joint angle noise [rad] (0.3 degrees).
    torque : float
        Interaction torque noise [Nm].
    """

    angle: float = np.deg2rad(0.3)
    torque: float = 2.0


def windows(phase: np.ndarray, cycle: np.ndarray, name: str) -> list[np.ndarray]:
    """Sample indices of each complete occurrence of window ``name`` (one per cycle)."""
    lo, hi = WINDOWS[name]
    inside = (phase >= lo) & (phase < hi)
    groups = [np.flatnonzero(inside & (cycle == c)) for c in np.unique(cycle)]
    sizes = np.array([len(g) for g in groups])
    full = sizes.max(initial=0)
    return [g for g in groups if len(g) >= 0.8 * full and len(g) > 1]


def _leg_features(angle, torque, rate, phase, cycle) -> np.ndarray:
    """(4 phases, 12) features of one leg, averaged over its complete windows."""
    power = torque * rate
    out = np.empty((len(GAIT_PHASES), len(PHASE_FEATURES)))
    for p, name in enumerate(GAIT_PHASES):
        per_cycle = []
        for idx in windows(phase, cycle, name):
            row = []
            for j in (0, 1):
                a, tq = angle[idx, j], torque[idx, j]
                row += [power[idx, j].mean(), a.min(), a.max(), a.max() - a.min(), tq.mean(), tq.var()]
            per_cycle.append(row)
        out[p] = np.mean(per_cycle, axis=0)
    return out


def gait_features(walk: Walk, rng: np.random.Generator | None = None, noise: SensorNoise = SensorNoise()) -> np.ndarray:
    """The 48 features (P3 §4.3) of a recorded walk, with sensor noise drawn from ``rng``.

    Parameters
    ----------
    walk : Walk
        Steady-state cycles (:meth:`ioc_envs.envs.gait.plant.GaitPlant.walk`).
    rng : numpy.random.Generator, optional
        Source of the sensor noise; ``None`` gives the noise-free features.
    noise : SensorNoise

    Returns
    -------
    ndarray, shape (48,)
        In the order of :data:`FEATURE_NAMES` (phases HS, MS, TO, SW; Table P3-3 within each).
    """
    angle, torque = walk.angle, walk.torque
    if rng is not None:
        angle = angle + noise.angle * rng.standard_normal(angle.shape)
        torque = torque + noise.torque * rng.standard_normal(torque.shape)
    legs = []
    for leg, shift in ((slice(0, 2), 0.0), (slice(2, 4), 0.5)):
        phase = (walk.phase + shift) % 1.0
        cycle = walk.cycle + (walk.phase >= 1.0 - shift) if shift else walk.cycle
        legs.append(_leg_features(angle[:, leg], torque[:, leg], walk.rate[:, leg], phase, cycle))
    return np.mean(legs, axis=0).reshape(-1)
