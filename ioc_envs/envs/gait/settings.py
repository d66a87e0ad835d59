"""The seven input settings of the gait trainer (Table P3-1) and their normalisation.

The Lokomat has 13 input settings (Table P3-1); P3 §4 adapts seven of them symmetrically for
both legs and keeps the guidance force at 100 % and the pelvic setting at 0 cm.  A setting
vector is ``s = (hip ROM [deg], hip offset [deg], knee ROM [deg], knee offset [deg], treadmill
speed [km/h], orthosis speed [-], bodyweight support [kg])`` in the order of Table P3-1.
The bodyweight support is continuous on the device; its adaptation step here is 5 kg.
Normalised settings are :math:`(s - \\underline s) / (\\bar s - \\underline s) \\in [0, 1]`, the
normalisation of the setting selection (P3 §4.4) and of the steady-state errors (P3-10).
"""

from __future__ import annotations

import numpy as np

from ioc_envs.errors import DataError

__all__ = ["SETTING_NAMES", "SETTING_UNITS", "STEPS", "LOWER", "UPPER", "N_SETTINGS",
           "check_settings", "normalise", "denormalise", "snap"]

SETTING_NAMES = ("hip_rom", "hip_offset", "knee_rom", "knee_offset", "speed", "orthosis_speed", "bws")
SETTING_UNITS = ("deg", "deg", "deg", "deg", "km/h", "-", "kg")
#: adaptation steps of Table P3-1; the continuous bodyweight support is adapted by 5 kg
STEPS = np.array([3.0, 1.0, 3.0, 1.0, 0.1, 0.01, 5.0])
LOWER = np.array([23.0, -5.0, 32.0, 0.0, 0.5, 0.15, 0.0])
UPPER = np.array([59.0, 10.0, 77.0, 8.0, 3.0, 0.80, 85.0])
N_SETTINGS = len(SETTING_NAMES)


def check_settings(settings) -> np.ndarray:
    """The settings as a float array (7,), checked to be finite and inside Table P3-1's ranges.

    Raises
    ------
    DataError
        Wrong length, non-finite entries or a setting outside its range.
    """
    try:
        s = np.asarray(settings, dtype=float).reshape(-1)
    except (TypeError, ValueError) as exc:
        raise DataError(f"gait settings must be {N_SETTINGS} numbers: {exc}") from None
    if s.shape != (N_SETTINGS,) or not np.isfinite(s).all():
        raise DataError(f"gait settings must be {N_SETTINGS} finite numbers {SETTING_NAMES}, got {settings!r}")
    tol = 1e-9 * (UPPER - LOWER)
    bad = np.flatnonzero((s < LOWER - tol) | (s > UPPER + tol))
    outside = [f"{SETTING_NAMES[i]}={s[i]:g} not in [{LOWER[i]:g}, {UPPER[i]:g}]" for i in bad]
    if outside:
        raise DataError(f"gait settings outside Table P3-1's ranges: {', '.join(outside)}")
    return np.clip(s, LOWER, UPPER)


def normalise(settings) -> np.ndarray:
    """Settings mapped to [0, 1] by the ranges of Table P3-1 (any leading shape)."""
    return (np.asarray(settings, dtype=float) - LOWER) / (UPPER - LOWER)


def denormalise(normalised) -> np.ndarray:
    """Inverse of :func:`normalise`."""
    return LOWER + np.asarray(normalised, dtype=float) * (UPPER - LOWER)


def snap(settings) -> np.ndarray:
    """Settings rounded to the grid of Table P3-1's steps (from the lower bound) and clipped to the ranges."""
    s = np.asarray(settings, dtype=float)
    return np.clip(LOWER + np.round((s - LOWER) / STEPS) * STEPS, LOWER, UPPER)
