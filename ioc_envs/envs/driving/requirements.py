"""The requirement function :math:`h_\\theta` of P4 §7 and its Jacobians.

Requirements (P4-4) with target :math:`y_k = (0, v_{\\text{nom}}, 0, 0)`:

.. math::

    h_\\theta(x_k, u_k) = \\big(h^l(p_X, p_Y),\\; v_x,\\; h^c_\\theta(a_x, a_y),\\; h^o_\\theta(d, v_x)\\big),

* :math:`h^l` — squared distance from the target lane's centerline (:mod:`.track`), measured
  at the **preview point** :math:`p + \\ell_p(\\cos\\psi, \\sin\\psi)` ahead of the centre of
  gravity (see below);
* :math:`v_x` against :math:`v_{\\text{nom}} = 50` km/h (P4 §9);
* passenger comfort (P4-16), :math:`\\bar a = 5`, :math:`\\epsilon = 0.01` (P4 §10.1),

  .. math::

      h^c_\\theta = \\bar a\\,\\frac{c_\\theta(a_x, a_y) - c^0}{c^1 - c^0}, \\quad
      c_\\theta = \\Big(\\sqrt{a_x^2+\\epsilon}^{\\,n_c} + \\sqrt{(s a_y)^2+\\epsilon}^{\\,n_c}\\Big)^{1/n_c};

  the printed constants :math:`c^1 = \\sqrt{\\bar a^2+\\epsilon}^{n_c} + \\sqrt\\epsilon^{n_c}`,
  :math:`c^0 = (2\\sqrt\\epsilon^{n_c})^{n_c}` give the stated :math:`h^c(0,0) = 0` and
  :math:`h^c(\\bar a, 0) = \\bar a` only for :math:`n_c = 1`; we use what those properties
  require, :math:`c^1 = c_\\theta(\\bar a, 0)` and :math:`c^0 = c_\\theta(0, 0)` (issue 16 item 3),
  which also gives :math:`h^c(0, \\bar a/s) = \\bar a`;
* obstacle avoidance (P4-17): :math:`h^o = (d_{\\min} + t_s v_x - d)/t_s` if
  :math:`d_{\\min} + t_s v_x \\ge d`, else 0, with the separation d of :mod:`.traffic`;

with :math:`\\theta = (s, n_c, d_{\\min}, t_s)`, :math:`a_x = u_1` and
:math:`a_y = v_x^2\\tan\\delta/L` (P4 §10.1).  The Jacobians :math:`H = \\partial h/\\partial x`
and :math:`D = \\partial h/\\partial u` of (P4-6) are analytic: :math:`\\partial h^l/\\partial p =
2 n_\\ell\\, \\nu` (ν the left normal; at the preview point, and
:math:`\\partial h^l/\\partial\\psi = 2n_\\ell\\,\\ell_p\\,\\nu^T(-\\sin\\psi, \\cos\\psi)`),
:math:`\\partial d/\\partial p = -\\partial s/\\partial p` (the separation is measured between
centres of gravity).

**Where the centerline distance is measured (a choice of this suite).**  P4 §7 measures
:math:`h^l` at "the vehicle position" without naming the reference point.  At the centre of
gravity, the one-step driver model (P4-8) is unstable on this vehicle for every driver of
Table P4-3: an input reaches the lateral position only through the :math:`T_s^2/2` terms of
(P4-3) while the steering angle and heading it leaves behind carry the car further, so the
greedy correction overshoots, the lateral error grows and the driver brakes to reduce it (the
acceleration moves the car across the lane when the heading is off) until it stops within
30 s.  Measured ahead of the car the requirement sees the heading at once, like a human
looking ahead; with :data:`PREVIEW` = 10 m every Table P4-3 driver laps the oval (about 10–16
laps in 15 min).  ``preview=0`` gives the centre of gravity.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from ioc_envs.envs.driving.track import Track
from ioc_envs.envs.driving.traffic import separation
from ioc_envs.envs.driving.vehicle import Vehicle
from ioc_envs.errors import ConfigError

__all__ = ["Theta", "Requirements", "Measured", "comfort", "comfort_level", "obstacle", "A_BAR", "EPSILON",
           "V_NOM", "PREVIEW", "THETA_NAMES", "REQUIREMENT_NAMES"]

A_BAR, EPSILON = 5.0, 0.01
V_NOM = 50.0 / 3.6
#: distance (m) of the preview point at which the centerline distance is measured
PREVIEW = 10.0
THETA_NAMES = ("s", "n_c", "d_min", "t_s")
REQUIREMENT_NAMES = ("centerline", "velocity", "comfort", "obstacle")


@dataclasses.dataclass(frozen=True)
class Theta:
    """Requirement parameters :math:`\\theta = (s, n_c, d_{\\min}, t_s)` of P4 §7.2."""

    s: float
    n_c: float
    d_min: float
    t_s: float

    def __post_init__(self):
        for name in THETA_NAMES:
            value = getattr(self, name)
            low = 0.0 if name == "d_min" else None
            if not (isinstance(value, (int, float, np.floating)) and math.isfinite(value)
                    and (value >= 0 if low == 0.0 else value > 0)):
                raise ConfigError(f"requirement parameter {name} must be a {'non-negative' if low == 0.0 else 'positive'} "
                                  f"number, got {value!r}")

    def array(self) -> np.ndarray:
        return np.array([self.s, self.n_c, self.d_min, self.t_s], dtype=float)

    @classmethod
    def from_array(cls, values) -> Theta:
        return cls(*(float(v) for v in np.asarray(values, dtype=float).reshape(4)))


def comfort_level(ax, ay, s: float, n_c: float, eps: float = EPSILON):
    """:math:`c_\\theta(a_x, a_y)` of (P4-16) and its partial derivatives (numbers, arrays or CasADi symbols)."""
    px, py = (ax ** 2 + eps) ** (n_c / 2), ((s * ay) ** 2 + eps) ** (n_c / 2)
    c = (px + py) ** (1 / n_c)
    scale = c ** (1 - n_c)
    return c, scale * (ax ** 2 + eps) ** (n_c / 2 - 1) * ax, scale * ((s * ay) ** 2 + eps) ** (n_c / 2 - 1) * s ** 2 * ay


def comfort(ax, ay, s: float, n_c: float, a_bar: float = A_BAR, eps: float = EPSILON):
    """Passenger comfort :math:`h^c_\\theta` (P4-16) with the corrected constants, and its gradient.

    Returns
    -------
    h, dh_dax, dh_day : ndarray
    """
    c0 = comfort_level(0.0, 0.0, s, n_c, eps)[0]
    c1 = comfort_level(a_bar, 0.0, s, n_c, eps)[0]
    c, dcx, dcy = comfort_level(ax, ay, s, n_c, eps)
    scale = a_bar / (c1 - c0)
    return scale * (c - c0), scale * dcx, scale * dcy


def obstacle(d, v, d_min: float, t_s: float):
    """Obstacle avoidance :math:`h^o_\\theta` (P4-17) and its partial derivatives (d = inf: 0)."""
    d, v = np.asarray(d, dtype=float), np.asarray(v, dtype=float)
    active = d_min + t_s * v >= d
    h = np.where(active, (d_min + t_s * v - np.where(active, d, 0.0)) / t_s, 0.0)
    return h, np.where(active, -1.0 / t_s, 0.0), np.where(active, 1.0, 0.0)


@dataclasses.dataclass(frozen=True)
class Measured:
    """Requirement quantities measured at states (arrays of length m)."""

    centerline: np.ndarray      # signed distance n - lane * w from the target lane's centerline
    velocity: np.ndarray
    a_x: np.ndarray
    a_y: np.ndarray
    separation: np.ndarray      # d, inf where no OV is relevant


@dataclasses.dataclass(frozen=True)
class Requirements:
    """:math:`h_\\theta` of one track and vehicle, vectorised over time steps.

    Parameters
    ----------
    track : Track
    vehicle : Vehicle
    v_nom : float
        Nominal velocity (m/s).
    preview : float
        Distance ahead of the centre of gravity where the centerline distance is measured (m).
    """

    track: Track
    vehicle: Vehicle = Vehicle()
    v_nom: float = V_NOM
    preview: float = PREVIEW

    @property
    def targets(self) -> np.ndarray:
        """:math:`y_k = (0, v_{\\text{nom}}, 0, 0)` (P4 §7)."""
        return np.array([0.0, self.v_nom, 0.0, 0.0])

    def measure(self, x, u, lane, obstacles) -> tuple[Measured, object]:
        """Measured quantities at states ``x`` (m, 5) with inputs ``u`` (m, 2), and the Frenet frames.

        ``lane`` (m,) is the target lane, ``obstacles`` (m, n_obs, 2) the OVs at the same instants.
        """
        x, u = np.atleast_2d(np.asarray(x, dtype=float)), np.atleast_2d(np.asarray(u, dtype=float))
        frame = self.track.project(x[:, :2])
        ahead = self.track.project(self.preview_point(x))
        lane = np.broadcast_to(np.asarray(lane), (len(x),))
        offset = ahead.offset - self.track.lane_offset(lane)
        d = separation(self.track, frame.progress, lane, obstacles)
        return Measured(offset, x[:, 3], u[:, 0], self.vehicle.lateral_acceleration(x), d), (frame, ahead)

    def preview_point(self, x) -> np.ndarray:
        """:math:`p + \\ell_p(\\cos\\psi, \\sin\\psi)` for states (m, 5)."""
        x = np.atleast_2d(np.asarray(x, dtype=float))
        return x[:, :2] + self.preview * np.stack([np.cos(x[:, 2]), np.sin(x[:, 2])], axis=1)

    def evaluate(self, theta: Theta, x, u, lane, obstacles, *, jacobians: bool = True):
        """:math:`h_\\theta(x, u)` (m, 4) and, with ``jacobians``, H (m, 4, 5) and D (m, 4, 2)."""
        return self.evaluate_measured(theta, x, *self.measure(x, u, lane, obstacles), jacobians=jacobians)

    def evaluate_measured(self, theta: Theta, x, m: Measured, frames, *, jacobians: bool = True):
        """:meth:`evaluate` from the θ-independent :meth:`measure` of states ``x`` (m, 5): measured
        once, evaluated for several θ (the lines of Algorithm P4-4)."""
        frame, ahead = frames
        hc, dcx, dcy = comfort(m.a_x, m.a_y, theta.s, theta.n_c)
        ho, dod, dov = obstacle(m.separation, m.velocity, theta.d_min, theta.t_s)
        h = np.stack([m.centerline ** 2, m.velocity, hc, ho], axis=1)
        if not jacobians:
            return h
        x = np.atleast_2d(np.asarray(x, dtype=float))
        n, L = len(h), self.vehicle.wheel_base
        H, D = np.zeros((n, 4, 5)), np.zeros((n, 4, 2))
        normal = ahead.normal
        H[:, 0, :2] = 2 * m.centerline[:, None] * normal
        H[:, 0, 2] = 2 * m.centerline * self.preview * (-normal[:, 0] * np.sin(x[:, 2]) + normal[:, 1] * np.cos(x[:, 2]))
        H[:, 1, 3] = 1.0
        v, tan_d = x[:, 3], np.tan(x[:, 4])
        H[:, 2, 3] = dcy * 2 * v * tan_d / L
        H[:, 2, 4] = dcy * v ** 2 * (1 + tan_d ** 2) / L
        D[:, 2, 0] = dcx
        H[:, 3, :2] = -dod[:, None] * frame.progress_gradient()
        H[:, 3, 3] = dov
        return h, H, D
