"""From driving logs to the per-step quantities of the likelihood (P4-10).

For every step k = 1..T of a log, with the track of its context and the requirement
function :math:`h_\\theta` of :mod:`ioc_envs.envs.driving.requirements`:

.. math::

    \\bar x_k = f(x_{k-1}),\\ G_k = g(x_{k-1}),\\ J_k = H_kG_k + D_k \\text{ at } (\\bar x_k, 0),\\
    e_k = y_k - h_\\theta(\\bar x_k, 0),\\ v_k = y_k - h_\\theta(x_k, u_k),\\ w_k = e_k - J_ku_k,

linearised at the input-free prediction as the driver model does
(:mod:`ioc_envs.envs.driving.drivers`).  ``reduced=True`` keeps the traffic-free requirements
:math:`h^r_\\theta` (P4-19) — the first three rows.
"""

from __future__ import annotations

import dataclasses
import functools

import numpy as np

from ioc_envs import DataError, DrivingLog
from ioc_envs.envs.driving.requirements import Requirements, Theta
from ioc_envs.envs.driving.track import track_by_name
from ioc_envs.envs.driving.vehicle import Vehicle

__all__ = ["StepData", "StepGeometry", "step_data", "nominal_jacobian", "requirements_of"]


@dataclasses.dataclass(frozen=True)
class StepData:
    """Stacked per-step arrays of one or more logs."""

    u: np.ndarray        # (T, n_u)
    v: np.ndarray        # (T, n_y)
    w: np.ndarray        # (T, n_y)
    e: np.ndarray        # (T, n_y)
    J: np.ndarray        # (T, n_y, n_u)

    @property
    def count(self) -> int:
        return len(self.u)


def requirements_of(log: DrivingLog) -> Requirements:
    """The requirement function of a log's track, vehicle sampling and nominal velocity."""
    if not np.isclose(log.dt, Vehicle().dt):
        raise DataError(f"driving log of {log.driver}: dt = {log.dt} s, the vehicle model samples at {Vehicle().dt} s")
    return Requirements(track_by_name(log.context.track), v_nom=float(log.targets[1]))


def _obstacles(log: DrivingLog) -> np.ndarray:
    obstacles = log.context.obstacles
    return np.zeros((log.steps + 1, 0, 2)) if obstacles is None else obstacles


class StepGeometry:
    """The θ-independent part of :func:`step_data` for ``logs``: the predictions
    :math:`\\bar x_k = f(x_{k-1})`, :math:`G_k`, and the measured quantities (Frenet frames, preview
    offsets, separations, accelerations) at :math:`(\\bar x_k, 0)` and at :math:`(x_k, u_k)`.

    Computed once per fit; :meth:`step_data` then evaluates :math:`h_\\theta` for each θ the lines
    of Algorithm P4-4 need (lines 2 and 4 of Variant II share one geometry).
    """

    def __init__(self, logs: list[DrivingLog]):
        self.parts = []
        for log in logs:
            req = requirements_of(log)
            X, U, lane, obstacles = log.states, log.inputs, log.context.lane[1:], _obstacles(log)[1:]
            (x_pred, G), x_next = req.vehicle.f_and_g(X[:-1]), X[1:]
            self.parts.append((req, U, G,
                               (x_pred, *req.measure(x_pred, np.zeros_like(U), lane, obstacles)),
                               (x_next, *req.measure(x_next, U, lane, obstacles))))

    def step_data(self, theta: Theta, *, reduced: bool = False) -> StepData:
        """The arrays of the module docstring at ``theta`` (``reduced``: the first three rows)."""
        rows = slice(0, 3 if reduced else 4)
        parts = []
        for req, U, G, predicted, reached in self.parts:
            h_pred, H, D = req.evaluate_measured(theta, *predicted)
            J = (H @ G + D)[:, rows]
            e = (req.targets - h_pred)[:, rows]
            v = (req.targets - req.evaluate_measured(theta, *reached, jacobians=False))[:, rows]
            parts.append((U, v, e - np.einsum("kab,kb->ka", J, U), e, J))
        return StepData(*(np.concatenate(arrays) for arrays in zip(*parts)))


def step_data(logs: list[DrivingLog], theta: Theta, *, reduced: bool = False) -> StepData:
    """The arrays of the module docstring for all steps of ``logs`` (:class:`StepGeometry` of ``logs`` at ``theta``)."""
    return StepGeometry(logs).step_data(theta, reduced=reduced)


def nominal_jacobian(log: DrivingLog, theta: Theta, *, reduced: bool = False) -> np.ndarray:
    """:math:`\\bar J = HG + D` at the nominal state :math:`x^*` of P4 §10.1: on the right lane's
    centerline at the start, aligned, :math:`v_x = v_{\\text{nom}}`, :math:`\\delta = 0`, no traffic.
    A constant of the model (track, :math:`v_{\\text{nom}}`, θ), computed once per combination."""
    requirements_of(log)                                   # the log's sampling checked
    return _nominal_jacobian(log.context.track, float(log.targets[1]), theta, reduced).copy()


@functools.lru_cache(maxsize=64)
def _nominal_jacobian(track: str, v_nom: float, theta: Theta, reduced: bool) -> np.ndarray:
    req = Requirements(track_by_name(track), v_nom=v_nom)
    point, heading = req.track.point(0.0)
    x_star = np.array([point[0, 0], point[0, 1], heading[0], req.v_nom, 0.0])
    _, H, D = req.evaluate(theta, x_star[None], np.zeros((1, 2)), np.array([0]), np.zeros((1, 0, 2)))
    J = H[0] @ req.vehicle.g(x_star) + D[0]
    return J[:3] if reduced else J
