r"""The three synthetic subjects of ``ManipulationChain-v0`` (P1 §4.2, Figure P1-4, Table P1-1).

The thesis' human data are not available; these subjects play their role.  Each has its own
arm (segment lengths, nominal posture), stage-cost weights and joint limits, chosen to show
the features the thesis reports for its three subjects:

* **Q of very different scale** — about 1e-2, 1e-3 and 1e-6 (Figure P1-4).  With
  trace(R) = 1 a correction of about two seconds then needs cheap input directions: each R
  has two small eigenvalues (about 1/50 of its Q) along the arm velocities that keep the
  closed chain closed at the subject's nominal posture (the null space of
  :math:`(I - J_oJ_o^\dagger)J_h`, two-dimensional: 4 + 4 - 6 joints), and large ones across
  them.  So the subjects move the way the real chain lets them, and hand and handle drift
  apart little under (P1-16).
* **R44 (elbow) about 0.2 for all** and similar off-diagonal entries; the shoulder diagonal
  R11, R22, R33 differs between subjects (Figure P1-4).
* **Shoulder constraints active, elbow constraints not** (Table P1-1): shoulder angle limits
  reached during the correction, shoulder velocity and acceleration limits saturated at its
  start; the elbow limits are loose.

The numbers below were chosen so (checked by ``tests/ioc_envs/envs/manipulation``); they are
synthetic, not estimates of the thesis' subjects.
"""

from __future__ import annotations

import dataclasses
import functools

import numpy as np

from ioc_envs.envs.manipulation.dynamics import TS, ArmGeometry, ChainModel, ObjectGeometry
from ioc_envs.envs.manipulation.kinematics import body_jacobian
from ioc_envs.errors import ConfigError

__all__ = ["Subject", "subject", "closure_directions", "weights_with_cheap_directions"]


def closure_directions(arm: ArmGeometry, posture, object_angles) -> np.ndarray:
    """Orthonormal arm velocities (2, 4) whose grip twist the object can follow exactly at
    ``posture`` and ``object_angles``: the null space of :math:`(I - J_oJ_o^\\dagger)J_h`."""
    model = ChainModel.build(arm, ObjectGeometry(), posture, object_angles, TS)
    J_h = body_jacobian(model.arm, np.asarray(posture, dtype=float))
    J_o = body_jacobian(model.obj, np.asarray(object_angles, dtype=float))
    residual = (np.eye(6) - J_o @ np.linalg.pinv(J_o)) @ J_h
    return np.linalg.svd(residual)[2][-2:]


def weights_with_cheap_directions(shoulder, cheap, small: float, elbow: float = 0.2) -> np.ndarray:
    """R (4x4, trace 1): :math:`(I - P)D(I - P) + \\text{small}\\,P`, P the projector on the
    rows of ``cheap`` (2, 4), D = diag(shoulder, d_4) with d_4 chosen so that R44 = ``elbow``
    after scaling to trace 1.

    Raises
    ------
    ConfigError
        If no positive d_4 gives R44 = ``elbow``.
    """
    V = np.linalg.qr(np.asarray(cheap, dtype=float).T)[0]
    P = V @ V.T
    Pc = np.eye(4) - P
    R0 = Pc @ np.diag(np.r_[np.asarray(shoulder, dtype=float), 0.0]) @ Pc + small * P
    w = Pc[:, 3]                                       # R(d4) = R0 + d4 w w'
    d4 = (elbow * np.trace(R0) - R0[3, 3]) / (w[3] ** 2 - elbow * (w @ w))
    if not (np.isfinite(d4) and d4 > 0):
        raise ConfigError(f"no positive elbow weight gives R44 = {elbow} for these directions")
    R = R0 + d4 * np.outer(w, w)
    return (R + R.T) / (2 * np.trace(R))


@dataclasses.dataclass(frozen=True)
class Subject:
    """One synthetic subject.

    Attributes
    ----------
    arm : ArmGeometry
    posture : 4 floats
        Nominal arm angles (rad) at which the subject holds the handle on the default target.
    Q : 2x2 nested tuple
    R : 4x4 nested tuple
        True weights, R with trace 1 (:func:`weights_with_cheap_directions` along
        :func:`closure_directions` at the nominal posture and the default target).
    angle_limits : 4 pairs
        (lower, upper) of the shoulder angles and the elbow (rad).
    velocity_limits, acceleration_limits : 4 floats
        :math:`|u_j| \\le \\bar v_j` (rad/s) and :math:`|a_j| \\le \\bar a_j` (rad/s^2), shoulder
        joints then elbow.
    """

    arm: ArmGeometry
    posture: tuple[float, float, float, float]
    Q: tuple[tuple[float, float], tuple[float, float]]
    R: tuple[tuple[float, ...], ...]
    angle_limits: tuple[tuple[float, float], ...]
    velocity_limits: tuple[float, float, float, float]
    acceleration_limits: tuple[float, float, float, float]


#: the default target y_s of object joints 1 and 2 (rad); the subjects' R are set up there
DEFAULT_TARGET = (0.5, -1.2)

#: per subject: arm, posture, Q, shoulder diagonal of D, cheap weight, limits
_DATA = {
    1: dict(arm=ArmGeometry(shoulder=(0.0, -0.20, 0.0), upper_arm=0.31, forearm=0.34), posture=(0.40, 0.20, 0.30, 1.50),
            Q=((2.0e-2, 4.0e-3), (4.0e-3, 1.2e-2)), shoulder=(0.30, 0.25, 0.25), small=4.0e-4,
            angle_limits=((-0.5, 0.48), (-0.2, 0.45), (-0.3, 1.2), (0.2, 2.6)),
            velocity_limits=(0.9, 0.9, 0.9, 4.0), acceleration_limits=(8.0, 8.0, 8.0, 60.0)),
    2: dict(arm=ArmGeometry(shoulder=(0.0, -0.19, 0.0), upper_arm=0.29, forearm=0.32), posture=(0.45, 0.15, 0.25, 1.55),
            Q=((2.0e-3, -5.0e-4), (-5.0e-4, 1.5e-3)), shoulder=(0.20, 0.35, 0.25), small=4.0e-5,
            angle_limits=((-0.5, 0.55), (-0.2, 0.45), (-0.35, 1.2), (0.2, 2.6)),
            velocity_limits=(0.85, 0.85, 0.85, 4.0), acceleration_limits=(6.0, 6.0, 6.0, 60.0)),
    3: dict(arm=ArmGeometry(shoulder=(0.0, -0.21, 0.0), upper_arm=0.33, forearm=0.36), posture=(0.35, 0.25, 0.35, 1.45),
            Q=((2.0e-6, 3.0e-7), (3.0e-7, 1.0e-6)), shoulder=(0.35, 0.20, 0.25), small=4.0e-8,
            angle_limits=((-0.5, 0.45), (-0.2, 0.5), (-0.3, 1.2), (0.2, 2.6)),
            velocity_limits=(1.0, 1.0, 1.0, 4.0), acceleration_limits=(5.0, 5.0, 5.0, 60.0)),
}


@functools.lru_cache(maxsize=None)
def subject(number: int) -> Subject:
    """Subject 1, 2 or 3.

    Raises
    ------
    ConfigError
        For another number.
    """
    if not isinstance(number, (int, np.integer)) or isinstance(number, bool) or int(number) not in _DATA:
        raise ConfigError(f"subject must be one of {sorted(_DATA)}, got {number!r}")
    d = _DATA[int(number)]
    cheap = closure_directions(d["arm"], d["posture"], np.r_[DEFAULT_TARGET, 0.0, 0.0])
    R = weights_with_cheap_directions(d["shoulder"], cheap, d["small"])
    return Subject(d["arm"], d["posture"], d["Q"], tuple(tuple(map(float, row)) for row in R), d["angle_limits"],
                   d["velocity_limits"], d["acceleration_limits"])
