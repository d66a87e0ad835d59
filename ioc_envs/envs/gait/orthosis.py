"""The orthosis' reference trajectories defined by the settings (P3 §2, Table P3-1).

The Lokomat walks the legs along reference trajectories of the hip and knee angles over the
gait index :math:`\\varphi \\in [0, 1)` (the sawtooth of Figure P3-5).  The gait index is the
biomechanical gait cycle :math:`b` (0 at heel strike) shifted, :math:`\\varphi = (b + 0.36) \\bmod 1`,
so that the windows of Figure P3-5 fall on their events: heel strike at 0.36 (HS window
34.5-47.5 %), mid stance at b = 12-30 % (MS 47.5-65.5 %), pre-swing at b = 49-57 % (TO
84.5-92.5 %) and mid swing at b = 74-86 % (SW 9.5-21.5 %).  With flexion positive,

.. math::

    q_h(\\varphi) = o_h + \\tfrac{R_h}{2} \\cos 2\\pi\\, w(\\varphi - \\varphi_{fl}),
    \\qquad
    q_k(\\varphi) = o_k + R_k \\, \\frac{c(\\varphi) - \\min c}{\\max c - \\min c},
    \\quad c = a_{st} v(\\varphi; \\mu_{st}, \\kappa_{st}) + v(\\varphi; \\mu_{sw}, \\kappa_{sw})

with the hip range of motion :math:`R_h` and offset :math:`o_h`, the knee range of motion
:math:`R_k` and offset :math:`o_k` (degrees in Table P3-1), peak hip flexion at
:data:`PEAK_FLEXION` (late swing, b = 88 %), a phase warp :math:`w` that makes the extension
in stance last :data:`EXTENSION_SHARE` of the cycle and the flexion in swing the rest (peak
extension at b = 53 %), and periodic bumps :math:`v(\\varphi; \\mu, \\kappa) =
e^{\\kappa(\\cos 2\\pi(\\varphi - \\mu) - 1)}` for the knee's stance flexion (loading response,
b = 15 %) and swing flexion (b = 72 %).  These are the shapes of normal sagittal gait
(Winter 2009, Figure 4.x of joint angles), not fitted curves.  The right leg follows the same
trajectory half a cycle later (symmetric settings, P3 §4).  The cadence follows the orthosis
speed: one gait cycle lasts :math:`1 / (F_{os}\\, s_{os})` seconds with :data:`CYCLE_RATE`
:math:`F_{os}` = 1.4 Hz, so the orthosis speeds 0.15-0.8 of Table P3-1 span 0.21-1.12 gait
cycles per second.
"""

from __future__ import annotations

import numpy as np

__all__ = ["CYCLE_RATE", "HEEL_STRIKE", "PEAK_FLEXION", "EXTENSION_SHARE", "STANCE_FLEXION", "SWING_FLEXION",
           "hip_reference", "knee_reference",
           "cycle_period", "references"]

#: gait cycles per second per unit of orthosis speed
CYCLE_RATE = 1.4
#: gait index of heel strike (b = 0) and of the hip's peak flexion (b = 88 %)
HEEL_STRIKE = 0.42
PEAK_FLEXION = (HEEL_STRIKE + 0.88) % 1.0
#: share of the cycle from peak hip flexion to peak extension
EXTENSION_SHARE = 0.65
#: (gait index, concentration, relative height) of the knee's stance and swing flexion bumps
STANCE_FLEXION = ((HEEL_STRIKE + 0.15) % 1.0, 14.0, 0.25)
SWING_FLEXION = ((HEEL_STRIKE + 0.74) % 1.0, 4.0, 1.0)


def _bump(phi, mu, kappa):
    return np.exp(kappa * (np.cos(2 * np.pi * (phi - mu)) - 1.0))


def _knee_shape(phi):
    (m1, k1, a1), (m2, k2, a2) = STANCE_FLEXION, SWING_FLEXION
    return a1 * _bump(phi, m1, k1) + a2 * _bump(phi, m2, k2)


_PHI = np.linspace(0.0, 1.0, 2001)
_KNEE_MIN, _KNEE_MAX = _knee_shape(_PHI).min(), _knee_shape(_PHI).max()


def hip_reference(phi, hip_rom, hip_offset):
    """Hip flexion [rad] and its derivative by the gait index [rad per cycle] at ``phi``."""
    u = (np.asarray(phi) - PEAK_FLEXION) % 1.0
    slope = np.where(u < EXTENSION_SHARE, 0.5 / EXTENSION_SHARE, 0.5 / (1.0 - EXTENSION_SHARE))
    warped = np.where(u < EXTENSION_SHARE, u * slope,
                      0.5 + (u - EXTENSION_SHARE) * slope)
    a, w = np.deg2rad(hip_rom) / 2.0, 2 * np.pi * warped
    return np.deg2rad(hip_offset) + a * np.cos(w), -2 * np.pi * a * slope * np.sin(w)


def knee_reference(phi, knee_rom, knee_offset):
    """Knee flexion [rad] (from ``knee_offset``, range ``knee_rom``) and its derivative by the gait index."""
    phi = np.asarray(phi)
    scale = np.deg2rad(knee_rom) / (_KNEE_MAX - _KNEE_MIN)
    (m1, k1, a1), (m2, k2, a2) = STANCE_FLEXION, SWING_FLEXION
    d = sum(-a * k * 2 * np.pi * np.sin(2 * np.pi * (phi - m)) * _bump(phi, m, k)
            for m, k, a in ((m1, k1, a1), (m2, k2, a2)))
    return np.deg2rad(knee_offset) + scale * (_knee_shape(phi) - _KNEE_MIN), scale * d


def cycle_period(orthosis_speed) -> float:
    """Duration [s] of one gait cycle at ``orthosis_speed``."""
    return 1.0 / (CYCLE_RATE * float(orthosis_speed))


def references(phi_left, settings):
    """Reference angles and rates of (hip L, knee L, hip R, knee R) at the left leg's gait index.

    Parameters
    ----------
    phi_left : ndarray, shape (T,)
        Gait index of the left leg (the right leg is half a cycle later).
    settings : ndarray, shape (7,)
        Checked settings (:func:`ioc_envs.envs.gait.settings.check_settings`).

    Returns
    -------
    q, dq : ndarray, shape (T, 4)
        Angles [rad] and their time derivatives [rad/s].
    """
    rate = CYCLE_RATE * settings[5]
    out_q, out_dq = [], []
    for phi in (phi_left, (phi_left + 0.5) % 1.0):
        for q, dq in (hip_reference(phi, settings[0], settings[1]), knee_reference(phi, settings[2], settings[3])):
            out_q.append(q)
            out_dq.append(dq * rate)
    return np.stack(out_q, axis=1), np.stack(out_dq, axis=1)
