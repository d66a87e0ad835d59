"""Kinematics of serial chains of revolute joints: product of exponentials and body Jacobians.

Math (Murray, Li & Sastry, *A Mathematical Introduction to Robotic Manipulation*, ch. 3;
the "formula for the body Jacobian" of P1 §4.1, [25]).  Joint i of a chain is a unit twist
:math:`\\xi_i = (v_i, \\omega_i) = (-\\omega_i \\times q_i, \\omega_i)` — a revolute axis of
direction :math:`\\omega_i` through the point :math:`q_i`, both in the base frame at the zero
configuration — and the tool frame at zero is :math:`g_0`.  Forward kinematics is the product
of exponentials

.. math::

    g(\\theta) = e^{\\hat\\xi_1\\theta_1} \\cdots e^{\\hat\\xi_n\\theta_n} g_0, \\qquad
    e^{\\hat\\xi\\theta} = I + \\sin\\theta\\,\\hat\\xi + (1 - \\cos\\theta)\\,\\hat\\xi^2

(Rodrigues' formula for a unit revolute twist, since :math:`\\hat\\xi^3 = -\\hat\\xi`), and the
body Jacobian, which maps joint velocities to the body twist :math:`V^b = (g^{-1}\\dot g)^\\vee`
of the tool frame, has the columns

.. math::

    J_i(\\theta) = \\big(T_i^{-1} \\hat\\xi_i T_i\\big)^\\vee, \\qquad
    T_i = e^{\\hat\\xi_i\\theta_i} \\cdots e^{\\hat\\xi_n\\theta_n} g_0 .

Its derivative follows from :math:`\\partial_{\\theta_j} T_i^{-1} = -T_i^{-1}\\cdots` as the Lie
bracket of two columns,

.. math::

    \\frac{\\partial J_i}{\\partial \\theta_j} = [J_i, J_j] = (\\hat J_i \\hat J_j - \\hat J_j \\hat J_i)^\\vee
    \\;\\; (j > i), \\qquad 0 \\;\\; (j \\le i),

exact and without symbolic differentiation (used for (3)–(4) of the chapter III addendum).

Twists are ordered (v, ω) throughout.  One definition of each map serves numpy and CasADi: the
functions take the array operations of a :class:`Backend` (:data:`NUMPY` or :data:`CASADI`),
so the symbolic dynamics of the problem spec and the numeric ones of the environment cannot
differ.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable

import casadi as ca
import numpy as np

from ioc_envs.errors import SpecError

__all__ = ["Backend", "NUMPY", "CASADI", "Chain", "revolute_twist", "hat", "vee", "exp_twist", "forward",
           "body_jacobian", "body_jacobian_derivative", "pose_error"]


@dataclasses.dataclass(frozen=True)
class Backend:
    """The array operations the kinematic maps use (numpy or CasADi)."""

    sin: Callable
    cos: Callable
    const: Callable          # a numeric matrix as a constant of the backend
    block: Callable          # [[A, B], [C, D]] -> matrix
    column: Callable         # list of scalars -> column vector
    columns: Callable        # list of column vectors -> matrix


NUMPY = Backend(np.sin, np.cos, np.asarray, np.block, lambda items: np.array(items, dtype=float),
                lambda cols: np.column_stack(cols))
CASADI = Backend(ca.sin, ca.cos, ca.DM, ca.blockcat, lambda items: ca.vertcat(*items),
                 lambda cols: ca.horzcat(*cols))


def _skew(w) -> np.ndarray:
    return np.array([[0.0, -w[2], w[1]], [w[2], 0.0, -w[0]], [-w[1], w[0], 0.0]])


def revolute_twist(axis, point) -> np.ndarray:
    """The unit twist :math:`(-\\omega \\times q, \\omega)` of a revolute joint.

    Raises
    ------
    SpecError
        If the axis is not a finite non-zero 3-vector or the point not a finite 3-vector.
    """
    w, q = np.asarray(axis, dtype=float).reshape(-1), np.asarray(point, dtype=float).reshape(-1)
    if w.shape != (3,) or q.shape != (3,) or not (np.isfinite(w).all() and np.isfinite(q).all()):
        raise SpecError(f"a revolute joint needs a finite 3-vector axis and point, got {axis!r}, {point!r}")
    norm = np.linalg.norm(w)
    if norm < 1e-12:
        raise SpecError(f"a revolute joint axis must be non-zero, got {axis!r}")
    w = w / norm
    return np.r_[-np.cross(w, q), w]


def hat(xi) -> np.ndarray:
    """The 4x4 matrix :math:`\\hat\\xi = [[\\hat\\omega, v], [0, 0]]` of a numeric twist (v, ω)."""
    xi = np.asarray(xi, dtype=float).reshape(6)
    out = np.zeros((4, 4))
    out[:3, :3], out[:3, 3] = _skew(xi[3:]), xi[:3]
    return out


def vee(M, ops: Backend = NUMPY):
    """The twist (v, ω) of a 4x4 matrix of the Lie algebra se(3) (inverse of :func:`hat`)."""
    return ops.column([M[0, 3], M[1, 3], M[2, 3], M[2, 1], M[0, 2], M[1, 0]])


def exp_twist(xi, theta, ops: Backend = NUMPY):
    """:math:`e^{\\hat\\xi\\theta} = I + \\sin\\theta\\,\\hat\\xi + (1-\\cos\\theta)\\hat\\xi^2` of a unit revolute twist."""
    H = hat(xi)
    return ops.const(np.eye(4)) + ops.sin(theta) * ops.const(H) + (1 - ops.cos(theta)) * ops.const(H @ H)


def _inverse(g, ops: Backend):
    """Inverse of a homogeneous transform [[R, p], [0, 1]]."""
    Rt = g[:3, :3].T
    return ops.block([[Rt, -(Rt @ g[:3, 3:4])], [ops.const(np.zeros((1, 3))), ops.const(np.ones((1, 1)))]])


@dataclasses.dataclass(frozen=True)
class Chain:
    """A serial chain of revolute joints in its base frame at the zero configuration.

    Attributes
    ----------
    twists : tuple of 6-tuples
        Unit twists (v, ω) of the joints, base to tool (:func:`revolute_twist`).
    home : 4x4 nested tuple
        Tool frame :math:`g_0` at the zero configuration.
    """

    twists: tuple[tuple[float, ...], ...]
    home: tuple[tuple[float, ...], ...]

    def __post_init__(self):
        xi, g0 = np.asarray(self.twists, dtype=float), np.asarray(self.home, dtype=float)
        if xi.ndim != 2 or xi.shape[1] != 6 or not np.isfinite(xi).all():
            raise SpecError(f"twists must be finite 6-vectors, got shape {xi.shape}")
        if not np.allclose(np.linalg.norm(xi[:, 3:], axis=1), 1.0) or \
                not np.allclose((xi[:, :3] * xi[:, 3:]).sum(axis=1), 0.0, atol=1e-12):
            raise SpecError("every twist must be a unit revolute twist (|ω| = 1, v ⟂ ω)")
        if g0.shape != (4, 4) or not np.isfinite(g0).all() or not np.allclose(g0[3], [0, 0, 0, 1]) or \
                not np.allclose(g0[:3, :3] @ g0[:3, :3].T, np.eye(3), atol=1e-10):
            raise SpecError("home must be a homogeneous transform [[R, p], [0, 1]] with R a rotation")
        object.__setattr__(self, "twists", tuple(tuple(map(float, row)) for row in xi))
        object.__setattr__(self, "home", tuple(tuple(map(float, row)) for row in g0))

    @property
    def n_joints(self) -> int:
        return len(self.twists)


def _tails(chain: Chain, theta, ops: Backend) -> list:
    """:math:`T_i = e^{\\hat\\xi_i\\theta_i} \\cdots e^{\\hat\\xi_n\\theta_n} g_0` for i = 1..n, and :math:`T_{n+1} = g_0`."""
    T = [ops.const(np.asarray(chain.home))]
    for i in reversed(range(chain.n_joints)):
        T.insert(0, exp_twist(chain.twists[i], theta[i], ops) @ T[0])
    return T


def forward(chain: Chain, theta, ops: Backend = NUMPY):
    """Tool frame :math:`g(\\theta)` (4x4) by the product of exponentials."""
    return _tails(chain, theta, ops)[0]


def body_jacobian(chain: Chain, theta, ops: Backend = NUMPY):
    """Body Jacobian (6 x n): column i is :math:`(T_{i+1}^{-1}\\hat\\xi_i T_{i+1})^\\vee` (module docstring;
    :math:`e^{\\hat\\xi_i\\theta_i}` commutes with :math:`\\hat\\xi_i`)."""
    T = _tails(chain, theta, ops)
    cols = [vee(_inverse(T[i + 1], ops) @ ops.const(hat(chain.twists[i])) @ T[i + 1], ops)
            for i in range(chain.n_joints)]
    return ops.columns(cols)


def body_jacobian_derivative(chain: Chain, theta) -> np.ndarray:
    """:math:`\\partial J_{:,i} / \\partial\\theta_j` (6, n, n) by the Lie brackets of the module docstring."""
    J = body_jacobian(chain, np.asarray(theta, dtype=float))
    n = chain.n_joints
    hats = [hat(J[:, i]) for i in range(n)]
    dJ = np.zeros((6, n, n))
    for i in range(n):
        for j in range(i + 1, n):
            dJ[:, i, j] = vee(hats[i] @ hats[j] - hats[j] @ hats[i])
    return dJ


def pose_error(g_a: np.ndarray, g_b: np.ndarray) -> tuple[float, float]:
    """Distance (m) and rotation angle (rad) between two numeric frames."""
    dR = g_a[:3, :3].T @ g_b[:3, :3]
    sin = np.linalg.norm([dR[2, 1] - dR[1, 2], dR[0, 2] - dR[2, 0], dR[1, 0] - dR[0, 1]]) / 2.0
    angle = float(np.arctan2(sin, (np.trace(dR) - 1.0) / 2.0))      # accurate near 0, unlike arccos
    return float(np.linalg.norm(g_a[:3, 3] - g_b[:3, 3])), angle
