"""The human arm holding a passive kinematic object (P1 §4.1): geometry, dynamics (P1-16) and their derivatives.

**Model.**  The arm (base: the torso) has the shoulder as three revolute joints with
orthogonal axes through its centre (intrinsic Euler angles: flexion, abduction, rotation)
and one elbow joint; the wrist is braced, so forearm, hand and the gripped handle are one
rigid body whose grip frame is the arm's tool frame.  The object (base: the robot flange) has
four revolute joints: joints 1 and 2 with vertical axes, joint 3 with a horizontal axis across
the last link, joint 4 the handle, vertical again.  With the state
:math:`x = (x_h, x_o)` (arm angles, object angles) and the input :math:`u = \\dot x_h`,
the grip twist :math:`V_g = J_h(x_h)u` (P1-15) moves the object joints by the least-squares
solution :math:`\\dot x_o = J_o^\\dagger(x_o) V_g` (P1-14), both Jacobians body Jacobians in the
grip frame (:mod:`.kinematics`), and the Euler-forward step of (P1-16) is

.. math::

    x(k+1) = x(k) + T_s \\begin{bmatrix} I \\\\ J_o^\\dagger(x_o(k)) J_h(x_h(k)) \\end{bmatrix} u(k),
    \\qquad T_s = 0.0185 \\text{ s}.

Body Jacobians do not depend on where their base is, so the dynamics do not depend on the
flange pose: the robot moves the flange to disturb the system and holds it still while the
subject corrects (the flange of a correction is :meth:`ChainModel.flange` of its initial
state).  The model is the thesis' approximation: a real closed chain has 4 + 4 - 6 = 2
degrees of freedom, (P1-16) lets the arm move freely and the object follow in the
least-squares sense, so hand and handle drift apart where :math:`V_g` leaves the range of
:math:`J_o` (:meth:`ChainModel.closure_error` measures it).

**Derivatives** (chapter III addendum).  :math:`\\partial f/\\partial u = T_s[I; J_o^\\dagger J_h]`
and :math:`\\partial f/\\partial x = I + T_s[[0, 0], [f_h, f_o]]` with (3)
:math:`f_h = J_o^\\dagger\\, \\partial(J_h u)/\\partial x_h` and (4)
:math:`f_o = \\frac{\\partial J_o^\\dagger V_g}{\\partial J_o} : \\frac{\\partial J_o}{\\partial x_o}`, where the
derivative of the Moore–Penrose pseudo-inverse :math:`P = (A^TA)^{-1}A^T` of a tall matrix
:math:`A` of full column rank follows from its differential (7)

.. math::

    dP = PP^T dA^T (I - AP) + (I - PA) dA^T P^TP - P\\,dA\\,P ,

i.e. (8) in index form :math:`\\partial P_{ij}/\\partial A_{kl} = (PP^T)_{il}(I - AP)_{kj}
+ (I - PA)_{il}(P^TP)_{kj} - P_{ik}P_{lj}` (the tensors ε, τ of (5) are these index
permutations).  The Jacobian derivatives are the Lie brackets of :mod:`.kinematics`, so no
symbolic differentiation is involved; the CasADi dynamics of the problem spec are the
independent check (automatic differentiation).

**Rank.**  (7)–(8) and (P1-14) hold while :math:`J_o` has full column rank; the object loses
it when the axes of joints 1, 2 and the handle are parallel and coplanar (object joint 3
at 0 and joint 2 at 0 or π: the links stretched or folded in one vertical plane).  :meth:`ChainModel.rank_margin` is :math:`\\sigma_{\\min}/\\sigma_{\\max}`
of :math:`J_o`; the numeric maps raise :class:`~ioc_envs.errors.DataError` below
:data:`RANK_TOL`.

**Geometry.**  Link lengths and the shoulder position are subject parameters
(:class:`ArmGeometry`, adult values: upper arm 0.30 m, elbow to grip 0.33 m); the object is
one shared simplification (:class:`ObjectGeometry`): three straight links of 0.25, 0.25 and
0.20 m in the horizontal plane at the zero configuration, the handle at the end of the last.
The handle frame coincides with the grip frame at the subject's nominal posture with the
flange level (:meth:`ChainModel.build`), which fixes how the subject holds it.
"""

from __future__ import annotations

import dataclasses

import casadi as ca
import numpy as np

from ioc_envs.envs.manipulation.kinematics import (
    CASADI,
    NUMPY,
    Chain,
    body_jacobian,
    body_jacobian_derivative,
    exp_twist,
    forward,
    pose_error,
    revolute_twist,
)
from ioc_envs.errors import ConfigError, DataError

__all__ = ["TS", "RANK_TOL", "ArmGeometry", "ObjectGeometry", "ChainModel", "pinv_derivative"]

#: sampling time T_s (s) of P1 §4.1
TS = 0.0185
#: smallest admissible sigma_min / sigma_max of J_o
RANK_TOL = 1e-6


def _positive(owner: str, **values) -> None:
    for key, value in values.items():
        if not (isinstance(value, (int, float, np.floating)) and np.isfinite(value) and value > 0):
            raise ConfigError(f"{owner}: {key} must be a finite positive number, got {value!r}")


@dataclasses.dataclass(frozen=True)
class ArmGeometry:
    """A subject's arm: shoulder centre in the torso frame (x forward, y left, z up; right arm)
    and segment lengths (m).  At the zero configuration the arm hangs straight down."""

    shoulder: tuple[float, float, float] = (0.0, -0.20, 0.0)
    upper_arm: float = 0.30
    forearm: float = 0.33

    def __post_init__(self):
        s = np.asarray(self.shoulder, dtype=float).reshape(-1)
        if s.shape != (3,) or not np.isfinite(s).all():
            raise ConfigError(f"ArmGeometry: shoulder must be 3 finite numbers, got {self.shoulder!r}")
        object.__setattr__(self, "shoulder", tuple(map(float, s)))
        _positive("ArmGeometry", upper_arm=self.upper_arm, forearm=self.forearm)

    def chain(self) -> Chain:
        """Shoulder flexion (forward), abduction (outward), rotation, elbow flexion."""
        s = np.array(self.shoulder)
        elbow, grip = s - [0, 0, self.upper_arm], s - [0, 0, self.upper_arm + self.forearm]
        twists = [revolute_twist((0, -1, 0), s), revolute_twist((-1, 0, 0), s), revolute_twist((0, 0, 1), s),
                  revolute_twist((0, -1, 0), elbow)]
        home = np.eye(4)
        home[:3, 3] = grip
        return Chain(tuple(map(tuple, twists)), tuple(map(tuple, home)))


@dataclasses.dataclass(frozen=True)
class ObjectGeometry:
    """The passive object's link lengths (m), flange joint to handle (a shared simplification)."""

    links: tuple[float, float, float] = (0.25, 0.25, 0.20)

    def __post_init__(self):
        links = tuple(self.links)
        if len(links) != 3:
            raise ConfigError(f"ObjectGeometry: links must be 3 lengths, got {self.links!r}")
        _positive("ObjectGeometry", **{f"link {i + 1}": v for i, v in enumerate(links)})
        object.__setattr__(self, "links", tuple(map(float, links)))

    def twists(self) -> list[np.ndarray]:
        """Joints 1, 2 vertical, joint 3 horizontal across the last link, joint 4 (handle) vertical."""
        a, b, c = np.cumsum(self.links)
        return [revolute_twist((0, 0, 1), (0, 0, 0)), revolute_twist((0, 0, 1), (self.links[0], 0, 0)),
                revolute_twist((0, 1, 0), (b, 0, 0)), revolute_twist((0, 0, 1), (c, 0, 0))]


def _level_flange(yaw: float, position) -> np.ndarray:
    g = np.eye(4)
    g[:3, :3] = [[np.cos(yaw), -np.sin(yaw), 0.0], [np.sin(yaw), np.cos(yaw), 0.0], [0.0, 0.0, 1.0]]
    g[:3, 3] = position
    return g


def pinv_derivative(A: np.ndarray) -> np.ndarray:
    """:math:`\\partial P_{ij}/\\partial A_{kl}` (n, m, m, n) of :math:`P = A^\\dagger` by (8), A (m, n) of full column rank."""
    P = np.linalg.pinv(A)
    m, n = A.shape
    return (np.einsum("il,kj->ijkl", P @ P.T, np.eye(m) - A @ P)
            + np.einsum("il,kj->ijkl", np.eye(n) - P @ A, P.T @ P)
            - np.einsum("ik,lj->ijkl", P, P))


@dataclasses.dataclass(frozen=True)
class ChainModel:
    """Arm and object chains of one subject and the dynamics (P1-16).

    Attributes
    ----------
    arm, obj : Chain
        Arm (torso frame) and object (flange frame) chains, tool frame = grip = handle.
    dt : float
        Sampling time :math:`T_s`.
    """

    arm: Chain
    obj: Chain
    dt: float = TS

    @classmethod
    def build(cls, arm: ArmGeometry, obj: ObjectGeometry, posture, object_angles, dt: float = TS,
              flange_yaw: float = np.pi) -> ChainModel:
        """The chains with the handle frame at the grip frame of ``posture`` (x_h) when the object
        has ``object_angles`` (x_o) on a level flange of yaw ``flange_yaw`` (module docstring)."""
        _positive("ChainModel", dt=dt)
        arm_chain, twists = arm.chain(), obj.twists()
        grip = forward(arm_chain, np.asarray(posture, dtype=float))
        moved = np.eye(4)
        for xi, angle in zip(twists, np.asarray(object_angles, dtype=float)):
            moved = moved @ exp_twist(xi, angle)
        handle = moved @ np.r_[np.cumsum(obj.links)[-1], 0.0, 0.0, 1.0]          # handle point on the flange
        flange = _level_flange(flange_yaw, np.zeros(3))
        flange[:3, 3] = grip[:3, 3] - flange[:3, :3] @ handle[:3]
        home = np.linalg.inv(moved) @ np.linalg.inv(flange) @ grip
        return cls(arm_chain, Chain(tuple(map(tuple, twists)), tuple(map(tuple, home))), float(dt))

    # ------------------------------------------------------------------ numeric maps
    def _split(self, x) -> tuple[np.ndarray, np.ndarray]:
        x = np.asarray(x, dtype=float).reshape(-1)
        if x.shape != (8,) or not np.isfinite(x).all():
            raise DataError(f"a state of the manipulation chain is 8 finite numbers, got {x!r}")
        return x[:4], x[4:]

    def rank_margin(self, x_o) -> float:
        """:math:`\\sigma_{\\min}/\\sigma_{\\max}` of :math:`J_o(x_o)` (0: rank lost)."""
        s = np.linalg.svd(body_jacobian(self.obj, np.asarray(x_o, dtype=float)), compute_uv=False)
        return float(s[-1] / s[0])

    def _object_jacobian(self, x_o) -> np.ndarray:
        J = body_jacobian(self.obj, x_o)
        margin = self.rank_margin(x_o)
        if margin < RANK_TOL:
            raise DataError(f"J_o loses column rank at x_o = {np.round(x_o, 4).tolist()} (sigma_min/sigma_max = "
                            f"{margin:.2e} < {RANK_TOL:g}): the object is stretched or folded, (P1-14) and the "
                            "pseudo-inverse derivative (7)-(8) do not apply")
        return J

    def velocity_map(self, x) -> np.ndarray:
        """:math:`J_o^\\dagger(x_o) J_h(x_h)` (4x4): object joint velocities per arm joint velocity."""
        x_h, x_o = self._split(x)
        return np.linalg.pinv(self._object_jacobian(x_o)) @ body_jacobian(self.arm, x_h)

    def step(self, x, u) -> np.ndarray:
        """One Euler step of (P1-16)."""
        u = np.asarray(u, dtype=float).reshape(4)
        return np.asarray(x, dtype=float).reshape(8) + self.dt * np.r_[u, self.velocity_map(x) @ u]

    def jacobians(self, x, u) -> tuple[np.ndarray, np.ndarray]:
        """:math:`(\\partial f/\\partial x, \\partial f/\\partial u)` (8x8, 8x4) by (3), (4), (7), (8)."""
        x_h, x_o = self._split(x)
        u = np.asarray(u, dtype=float).reshape(4)
        J_o, J_h = self._object_jacobian(x_o), body_jacobian(self.arm, x_h)
        P = np.linalg.pinv(J_o)
        V_g = J_h @ u
        f_h = P @ np.einsum("klm,l->km", body_jacobian_derivative(self.arm, x_h), u)              # (3)
        f_o = np.einsum("ijkl,j,klm->im", pinv_derivative(J_o), V_g,
                        body_jacobian_derivative(self.obj, x_o))                                   # (4)
        A = np.eye(8)
        A[4:, :4], A[4:, 4:] = A[4:, :4] + self.dt * f_h, A[4:, 4:] + self.dt * f_o
        return A, self.dt * np.vstack([np.eye(4), P @ J_h])

    # ------------------------------------------------------------------ symbolic map
    def casadi_dynamics(self, x, u):
        """(P1-16) on CasADi symbols: the pseudo-inverse as the least-squares solve of the normal equations."""
        J_h, J_o = body_jacobian(self.arm, x[:4], CASADI), body_jacobian(self.obj, x[4:], CASADI)
        x_o_dot = ca.solve(J_o.T @ J_o, J_o.T @ (J_h @ u[:4]))
        return x + self.dt * ca.vertcat(u[:4], x_o_dot)

    # ------------------------------------------------------------------ closed chain
    def flange(self, x) -> np.ndarray:
        """The flange pose :math:`g_F = g_h(x_h) g_o(x_o)^{-1}` that closes the chain at state ``x``."""
        x_h, x_o = self._split(x)
        return forward(self.arm, x_h) @ np.linalg.inv(forward(self.obj, x_o))

    def closure_error(self, x, flange: np.ndarray) -> tuple[float, float]:
        """Distance (m) and angle (rad) between the grip frame and the handle frame on ``flange``."""
        x_h, x_o = self._split(x)
        return pose_error(forward(self.arm, x_h, NUMPY), flange @ forward(self.obj, x_o, NUMPY))
