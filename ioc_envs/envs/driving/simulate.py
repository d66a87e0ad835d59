"""Drives of a synthetic driver on a track, recorded as :class:`ioc_envs.DrivingLog`.

One step k = 1..T: the OVs move to their positions at :math:`t_k = kT_s`; the driver picks its
target lane from the prediction :math:`f(x_{k-1})`, decides :math:`u_k`, the vehicle applies it
clipped to :data:`~ioc_envs.envs.driving.vehicle.INPUT_LIMITS` (the env's action rule) and
moves to :math:`x_k = f(x_{k-1}) + g(x_{k-1})u_k` (P4-3).  The log records the applied inputs,
the target lane, the OVs and the measured requirement quantities at every step:
``centerline`` (squared distance :math:`h^l` at the preview point), ``velocity``, ``a_x``,
``a_y`` (:math:`a_x = u_k`, 0 at k = 0), with targets (0, v_nom, 0, 0) — the values
:math:`y_k` asks of :math:`h^l`, :math:`v_x` and, through :math:`h^c(0,0) = 0`, of the accelerations.
"""

from __future__ import annotations

import numpy as np

from ioc_envs.data.driving_log import DrivingLog, TrafficContext
from ioc_envs.envs.driving.requirements import Requirements
from ioc_envs.envs.driving.traffic import Traffic
from ioc_envs.envs.driving.vehicle import INPUT_LIMITS

__all__ = ["drive", "start_state", "REQUIREMENT_COLUMNS"]

REQUIREMENT_COLUMNS = ("centerline", "velocity", "a_x", "a_y")


def start_state(requirements: Requirements, progress: float = 0.0, lane: int = 0) -> np.ndarray:
    """On the lane's centerline at ``progress``, aligned with the track, at v_nom, wheels straight."""
    track = requirements.track
    point, heading = track.point(progress, track.lane_offset(lane))
    return np.array([point[0, 0], point[0, 1], heading[0], requirements.v_nom, 0.0])


def drive(driver, requirements: Requirements, traffic: Traffic, steps: int, rng: np.random.Generator, *,
          name: str, x0: np.ndarray | None = None) -> DrivingLog:
    """A drive of ``steps`` steps of ``driver`` (an object with ``lane`` and ``decide``)."""
    track, vehicle = requirements.track, requirements.vehicle
    dt = vehicle.dt
    time = dt * np.arange(steps + 1)
    obstacles = traffic.at(time, track)
    limits = np.asarray(INPUT_LIMITS)
    states, inputs, lanes = np.zeros((steps + 1, 5)), np.zeros((steps, 2)), np.zeros(steps + 1, dtype=int)
    states[0] = start_state(requirements) if x0 is None else x0
    for k in range(1, steps + 1):
        x_prev = states[k - 1]
        lanes[k] = driver.lane(vehicle.f(x_prev), int(lanes[k - 1]), obstacles[k])
        u = np.clip(driver.decide(x_prev, int(lanes[k]), obstacles[k], rng), -limits, limits)
        inputs[k - 1] = u
        states[k] = vehicle.step(x_prev, u)
    applied = np.vstack([np.zeros((1, 2)), inputs])
    measured, (frame, _) = requirements.measure(states, applied, lanes, obstacles)
    columns = np.column_stack([measured.centerline ** 2, measured.velocity, measured.a_x, measured.a_y])
    context = TrafficContext(track.name, lanes, frame.progress, obstacles, measured.separation)
    return DrivingLog(time, states, inputs, columns, REQUIREMENT_COLUMNS,
                      np.array([0.0, requirements.v_nom, 0.0, 0.0]), context, name, dt)
