"""What a therapist sees of a walk: the gait descriptors behind the ratings and the observations of Table P3-6.

The sensors of the Lokomat measure joint angles and torques (:mod:`ioc_envs.envs.gait.features`);
a therapist watches the whole gait.  :func:`describe` reduces a noise-free walk to the
quantities the heuristics of P3 §2.1 and the observations of Table P3-6 speak of, each the
mean over legs and steady-state cycles:

==================  ======================================================================
``heel_strike``     heel height above the belt in terminal swing, gait index 0.25-0.345 [m]:
                    a late heel strike keeps it high, an early one puts it down
``step``            farthest reach of the heel ahead of the hip in a cycle [m] (short/large
                    steps)
``hip_flexion``     peak hip flexion [deg]
``hip_extension``   peak hip extension [deg] (negative flexion)
``knee_swing``      peak knee flexion in swing [deg]
``knee_stance``     knee flexion in mid stance [deg]
``buckling``        largest excess of knee flexion over the orthosis' reference in the HS
                    and MS windows [deg] (the knee giving way under load)
``clearance``       lowest toe height in the mid-swing window [m] (foot clearance, foot drop)
``dragging``        share of the mid-swing window with the toe on the belt
``slipping``        mean speed of the foot relative to the belt while it carries load [m/s]
``bouncing``        peak-to-peak vertical travel of the pelvis [m]
==================  ======================================================================
"""

from __future__ import annotations

import numpy as np

from ioc_envs.envs.gait.features import WINDOWS, windows
from ioc_envs.envs.gait.plant import Walk

__all__ = ["DESCRIPTORS", "describe"]

#: start of terminal swing on the gait index (the heel's approach to heel strike)
TERMINAL_SWING = 0.25
DESCRIPTORS = ("heel_strike", "step", "hip_flexion", "hip_extension", "knee_swing", "knee_stance", "buckling",
               "clearance", "dragging", "slipping", "bouncing")


def _leg(walk: Walk, leg: int, shift: float) -> dict[str, float]:
    phase = (walk.phase + shift) % 1.0
    cycle = walk.cycle + (walk.phase >= 1.0 - shift) if shift else walk.cycle
    hip, knee = np.rad2deg(walk.angle[:, 2 * leg]), np.rad2deg(walk.angle[:, 2 * leg + 1])
    knee_ref = np.rad2deg(walk.reference[:, 2 * leg + 1])
    contact = walk.in_contact()[:, 2 * leg:2 * leg + 2]
    heel_x, heel_z, toe_z = walk.feet[:, 2 * leg, 0], walk.feet[:, 2 * leg, 1], walk.feet[:, 2 * leg + 1, 1]
    terminal = (phase >= TERMINAL_SWING) & (phase < WINDOWS["HS"][0])
    rel_speed = np.abs(walk.feet_velocity[:, 2 * leg:2 * leg + 2, 0] - walk.belt_velocity[:, None])
    sw = np.concatenate(windows(phase, cycle, "SW"))
    ms = np.concatenate(windows(phase, cycle, "MS"))
    loaded = np.concatenate(windows(phase, cycle, "HS") + windows(phase, cycle, "MS"))
    carrying = contact.any(axis=1) & (phase > WINDOWS["HS"][0]) & (phase < WINDOWS["TO"][1])
    speed = np.where(contact, rel_speed, np.nan)[carrying]
    return {
        "heel_strike": float(heel_z[terminal].mean()),
        "step": float(np.mean([heel_x[cycle == c].max() for c in np.unique(cycle)])),
        "hip_flexion": float(hip.max()), "hip_extension": float(-hip.min()),
        "knee_swing": float(knee[sw].max()), "knee_stance": float(knee[ms].mean()),
        "buckling": float((knee - knee_ref)[loaded].max()),
        "clearance": float(toe_z[sw].min()), "dragging": float(contact[sw, 1].mean()),
        "slipping": float(np.nanmean(speed)) if np.isfinite(speed).any() else 0.0,
    }


def describe(walk: Walk) -> dict[str, float]:
    """The gait descriptors of :data:`DESCRIPTORS` of a walk (noise-free; means over both legs)."""
    legs = [_leg(walk, 0, 0.0), _leg(walk, 1, 0.5)]
    out = {k: float(np.mean([leg[k] for leg in legs])) for k in legs[0]}
    out["bouncing"] = float(np.ptp(walk.pelvis))
    return {k: out[k] for k in DESCRIPTORS}
