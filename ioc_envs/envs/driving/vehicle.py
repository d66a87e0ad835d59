"""The kinematic single-track vehicle of P4 §10.1 in the control-affine form (P4-3).

Continuous time (P4 §10.1, [56]), state :math:`x = (p_X, p_Y, \\psi, v_x, \\delta)`, inputs
:math:`u = (u_1, u_2)` = (longitudinal acceleration, steering rate):

.. math::

    \\dot x = F_0(x) + B u, \\quad
    F_0(x) = \\begin{bmatrix} v_x\\cos(\\psi+\\beta)/\\cos\\beta \\\\ v_x\\sin(\\psi+\\beta)/\\cos\\beta \\\\
             v_x\\tan\\delta / L \\\\ 0 \\\\ 0\\end{bmatrix},\\quad
    B = \\begin{bmatrix} 0_{3\\times 2} \\\\ I_2 \\end{bmatrix},\\quad
    \\beta = \\arctan(l_r\\tan\\delta / L),

with the accelerations :math:`a_x = \\dot v_x = u_1` and :math:`a_y = v_x\\dot\\psi = v_x^2\\tan\\delta/L`.

**Discretisation (deliberate, issue 16 item 2).**  P4 samples at :math:`T_s = 0.5` s in the form
:math:`x_k = f(x_{k-1}) + g(x_{k-1})u_k` (P4-3), :math:`u_k` held from step k-1 to k.  Plain
Euler, :math:`x_k = x_{k-1} + T_s(F_0 + Bu_k)`, would let :math:`u_k` reach only
:math:`v_x` and :math:`\\delta` within the step: :math:`G_k = g(x_{k-1})` would have zero
position and heading rows, so the centerline row of :math:`J_k = H_kG_k + D_k` (P4-6d) is zero
and the one-step driver model (P4-8) could never steer towards the centerline.  We use the
**second-order Taylor (Lie-series) step** of the zero-order-hold solution,

.. math::

    x_k = x + T_s(F_0 + Bu) + \\tfrac{T_s^2}{2}\\,\\partial_x F_0(x)\\,(F_0 + Bu)
        \\Big|_{x = x_{k-1},\\, u = u_k},

which is exactly affine in :math:`u` because :math:`B` is constant:

.. math::

    f(x) = x + T_s F_0 + \\tfrac{T_s^2}{2} \\partial_\\psi F_0\\, \\dot\\psi, \\qquad
    g(x) = T_s B + \\tfrac{T_s^2}{2}\\,[\\partial_{v_x} F_0 \\;\\; \\partial_\\delta F_0].

It is second-order accurate (local error :math:`O(T_s^3)`), exact for :math:`v_x` and
:math:`\\delta`, and the inputs reach heading and position through :math:`T_s^2/2` terms, so
every requirement row of :math:`J_k` is non-zero off the centerline.

The wheel base of the CarSim vehicle is not stated in P4; ``L_FRONT`` = 1.2 m and
``L_REAR`` = 1.6 m (L = 2.8 m, a mid-size car) are this suite's choice.
"""

from __future__ import annotations

import dataclasses
import math
import types

import numpy as np

from ioc_envs.errors import ConfigError

__all__ = ["Vehicle", "L_FRONT", "L_REAR", "TS", "STATE_NAMES", "INPUT_NAMES", "INPUT_LIMITS"]

L_FRONT, L_REAR = 1.2, 1.6
#: sampling time of P4 §10.1 (s)
TS = 0.5
STATE_NAMES = ("p_X", "p_Y", "psi", "v_x", "delta")
INPUT_NAMES = ("a_x", "steering_rate")
#: the inputs the vehicle applies: |a_x| <= 6 m/s^2 (about 0.6 g), |steering rate| <= 0.5 rad/s
#: (not in P4; the env's action rule clips to them)
INPUT_LIMITS = (6.0, 0.5)

_NUMPY = types.SimpleNamespace(cos=np.cos, sin=np.sin, tan=np.tan, arctan=np.arctan, stack=np.stack)


@dataclasses.dataclass(frozen=True)
class Vehicle:
    """Kinematic single-track model, discretised as in the module docstring.

    Parameters
    ----------
    l_front, l_rear : float
        Distances of the front and rear axle from the centre of gravity (m).
    dt : float
        Sampling time :math:`T_s` (s).
    """

    l_front: float = L_FRONT
    l_rear: float = L_REAR
    dt: float = TS

    def __post_init__(self):
        for name in ("l_front", "l_rear", "dt"):
            value = getattr(self, name)
            if not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0):
                raise ConfigError(f"vehicle {name} must be a positive number, got {value!r}")

    @property
    def wheel_base(self) -> float:
        return self.l_front + self.l_rear

    # -- continuous time ---------------------------------------------------------------
    def _terms(self, psi, v, delta, ops=_NUMPY):
        """F_0, d F_0/d psi * psi_dot, d F_0/d v, d F_0/d delta (position and heading rows)."""
        L = self.wheel_base
        tan_d = ops.tan(delta)
        beta = ops.arctan(self.l_rear * tan_d / L)
        cos_b = ops.cos(beta)
        c, s = ops.cos(psi + beta) / cos_b, ops.sin(psi + beta) / cos_b
        yaw_rate = v * tan_d / L
        dbeta = (self.l_rear / L) * (1 + tan_d ** 2) / (1 + (self.l_rear * tan_d / L) ** 2)
        drift = (v * c, v * s, yaw_rate)
        d_psi = (-v * s * yaw_rate, v * c * yaw_rate, 0 * v)
        d_v = (c, s, tan_d / L)
        d_delta = (-v * ops.sin(psi) * dbeta / cos_b ** 2, v * ops.cos(psi) * dbeta / cos_b ** 2,
                   v * (1 + tan_d ** 2) / L)
        return drift, d_psi, d_v, d_delta

    def derivative(self, x: np.ndarray, u: np.ndarray) -> np.ndarray:
        """:math:`\\dot x = F_0(x) + Bu` (vectorised over leading axes)."""
        x, u = np.asarray(x, dtype=float), np.asarray(u, dtype=float)
        drift = self._terms(x[..., 2], x[..., 3], x[..., 4])[0]
        return np.stack([drift[0], drift[1], drift[2], u[..., 0], u[..., 1]], axis=-1)

    def lateral_acceleration(self, x: np.ndarray) -> np.ndarray:
        """:math:`a_y = v_x\\dot\\psi = v_x^2\\tan\\delta/L` at states (..., 5)."""
        x = np.asarray(x, dtype=float)
        return x[..., 3] ** 2 * np.tan(x[..., 4]) / self.wheel_base

    # -- discrete time (P4-3) ----------------------------------------------------------
    def f(self, x: np.ndarray) -> np.ndarray:
        """Drift :math:`f(x_{k-1})` of (P4-3), shape (..., 5)."""
        x = np.asarray(x, dtype=float)
        return self._f(x, self._terms(x[..., 2], x[..., 3], x[..., 4]))

    def g(self, x: np.ndarray) -> np.ndarray:
        """Input matrix :math:`g(x_{k-1})` of (P4-3), shape (..., 5, 2)."""
        x = np.asarray(x, dtype=float)
        return self._g(x, self._terms(x[..., 2], x[..., 3], x[..., 4]))

    def f_and_g(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """:meth:`f` and :meth:`g` at the same states, the model's terms evaluated once."""
        x = np.asarray(x, dtype=float)
        terms = self._terms(x[..., 2], x[..., 3], x[..., 4])
        return self._f(x, terms), self._g(x, terms)

    def _f(self, x, terms):
        drift, d_psi, _, _ = terms
        h, h2 = self.dt, 0.5 * self.dt ** 2
        rows = [x[..., i] + h * drift[i] + h2 * d_psi[i] for i in range(3)]
        return np.stack(rows + [x[..., 3], x[..., 4]], axis=-1)

    def _g(self, x, terms):
        _, _, d_v, d_delta = terms
        h, h2 = self.dt, 0.5 * self.dt ** 2
        G = np.zeros(x.shape[:-1] + (5, 2))
        for i in range(3):
            G[..., i, 0], G[..., i, 1] = h2 * d_v[i], h2 * d_delta[i]
        G[..., 3, 0] = G[..., 4, 1] = h
        return G

    def step(self, x: np.ndarray, u: np.ndarray) -> np.ndarray:
        """:math:`x_k = f(x_{k-1}) + g(x_{k-1})u_k` (P4-3), vectorised over leading axes."""
        drift, G = self.f_and_g(x)
        return drift + np.einsum("...ij,...j->...i", G, np.asarray(u, dtype=float))

    def casadi_step(self, x, u):
        """The same step on CasADi symbols (for the problem spec's dynamics)."""
        import casadi as ca

        ops = types.SimpleNamespace(cos=ca.cos, sin=ca.sin, tan=ca.tan, arctan=ca.atan)
        drift, d_psi, d_v, d_delta = self._terms(x[2], x[3], x[4], ops)
        h, h2 = self.dt, 0.5 * self.dt ** 2
        rows = [x[i] + h * drift[i] + h2 * d_psi[i] + h2 * (d_v[i] * u[0] + d_delta[i] * u[1]) for i in range(3)]
        return ca.vertcat(*rows, x[3] + h * u[0], x[4] + h * u[1])
