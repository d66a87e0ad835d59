"""The prior :math:`p(Q, R | Q^c, R^c)` of (P4-12): a common and a structural belief.

.. math::

    \\log p(Q, R|Q^c, R^c) = -\\frac{\\|t_c(Q,R)\\|^2}{2\\sigma_c^2} - \\frac{\\|t_s(Q,R)\\|^2}{2\\sigma_s^2} + \\text{const},
    \\qquad t_c = \\begin{bmatrix}\\text{vec}(Q - Q^c)\\\\ \\text{vec}(R - R^c)\\end{bmatrix},\\quad
    t_s = \\text{vec}(\\bar J Q \\bar J^T - R),

with :math:`\\bar J = HG + D` at the nominal state :math:`x^*` where every requirement holds
(:math:`v_x = 50` km/h, :math:`\\delta = 0`, on the centerline; P4 §10.1), and the variances of
P4 §10.1: :math:`\\sigma_c^2 = \\sigma_\\theta^2 = (T/T_{1/2})^2`, :math:`T_{1/2}` = five minutes
of samples, :math:`\\sigma_s^2 = 1/T`.  The structural belief asks for a signal-to-noise ratio
:math:`\\|\\bar JQ\\bar J^T\\|/\\|R\\|` near one, which suits particle-filter planners [57].
"""

from __future__ import annotations

import dataclasses

import numpy as np

__all__ = ["Prior", "sigma_theta2", "T_HALF_SECONDS"]

#: :math:`T_{1/2}` of P4 §10.1: five minutes of driving
T_HALF_SECONDS = 300.0


def sigma_theta2(samples: int, dt: float, t_half_seconds: float = T_HALF_SECONDS) -> float:
    """:math:`\\sigma_\\theta^2 = (T/T_{1/2})^2` with T samples of ``dt`` seconds."""
    return (samples / (t_half_seconds / dt)) ** 2


@dataclasses.dataclass(frozen=True, eq=False)
class Prior:
    """(P4-12) for given common matrices, nominal :math:`\\bar J` and variances (None: belief off)."""

    Q_common: np.ndarray
    R_common: np.ndarray
    J_bar: np.ndarray
    sigma_c2: float | None
    sigma_s2: float | None

    @classmethod
    def of_thesis(cls, Q_common, R_common, J_bar, samples: int, dt: float) -> Prior:
        """The variances of P4 §10.1 for ``samples`` steps of ``dt`` seconds."""
        return cls(np.asarray(Q_common, float), np.asarray(R_common, float), np.asarray(J_bar, float),
                   sigma_theta2(samples, dt), 1.0 / samples)

    def value(self, Q, R) -> float:
        total = 0.0
        if self.sigma_c2 is not None:
            total -= (np.sum((Q - self.Q_common) ** 2) + np.sum((R - self.R_common) ** 2)) / (2 * self.sigma_c2)
        if self.sigma_s2 is not None:
            total -= np.sum((self.J_bar @ Q @ self.J_bar.T - R) ** 2) / (2 * self.sigma_s2)
        return float(total)

    def gradient(self, Q, R) -> tuple[np.ndarray, np.ndarray]:
        dQ, dR = np.zeros_like(Q), np.zeros_like(R)
        if self.sigma_c2 is not None:
            dQ -= (Q - self.Q_common) / self.sigma_c2
            dR -= (R - self.R_common) / self.sigma_c2
        if self.sigma_s2 is not None:
            M = self.J_bar @ Q @ self.J_bar.T - R
            dQ -= self.J_bar.T @ M @ self.J_bar / self.sigma_s2
            dR += M / self.sigma_s2
        return dQ, dR
