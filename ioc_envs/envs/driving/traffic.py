"""Obstacle vehicles of P4 §9 (Table P4-2) and the separation d to the relevant one (P4-17).

Obstacle vehicles (OVs) follow their lane's centerline at constant speed; their initial
positions are progress along the track from the start of a straight, where the ego vehicle
(EV) starts.  Table P4-2 (Task 2): right lane 100/300/500/600 m at 19.8 km/h, left lane
350/550/600 m at 16.2 km/h.  Figure P4-8 blocks both lanes with two slow OVs (30 km/h
right, 25 km/h left); their initial distance ahead of the EV is not stated in P4 — here
both start 150 m ahead (:data:`BLOCKING`).

**Relevant OV.**  The separation :math:`d_k` of (P4-17) is measured to the nearest OV ahead
in the EV's target lane: the forward gap between the two progress values along the lap
(centres, m), ``inf`` when the target lane holds no OV.  Its gradient with respect to the
EV's position is :math:`-\\partial s/\\partial p` (:meth:`ioc_envs.envs.driving.track.Frenet.progress_gradient`).
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from ioc_envs.envs.driving.track import Track
from ioc_envs.errors import ConfigError

__all__ = ["ObstacleVehicle", "Traffic", "TABLE_P4_2", "BLOCKING", "TRAFFIC", "separation"]

KMH = 1.0 / 3.6


@dataclasses.dataclass(frozen=True)
class ObstacleVehicle:
    """An OV: initial progress (m), lane (0 right, 1 left) and constant speed (m/s)."""

    progress: float
    lane: int
    speed: float

    def __post_init__(self):
        if self.lane not in (0, 1):
            raise ConfigError(f"an obstacle vehicle drives in lane 0 (right) or 1 (left), got {self.lane!r}")
        for name in ("progress", "speed"):
            value = getattr(self, name)
            if not (isinstance(value, (int, float)) and math.isfinite(value) and value >= 0):
                raise ConfigError(f"obstacle vehicle {name} must be a non-negative number, got {value!r}")


@dataclasses.dataclass(frozen=True)
class Traffic:
    """A set of OVs (possibly empty, Task 1)."""

    vehicles: tuple[ObstacleVehicle, ...] = ()

    def __len__(self) -> int:
        return len(self.vehicles)

    def at(self, time, track: Track) -> np.ndarray:
        """(progress, lane) of every OV at the times ``time`` (shape (m,)): array (m, n_obs, 2)."""
        t = np.atleast_1d(np.asarray(time, dtype=float))
        if not self.vehicles:
            return np.zeros((len(t), 0, 2))
        s0 = np.array([v.progress for v in self.vehicles])
        speed = np.array([v.speed for v in self.vehicles])
        lanes = np.array([float(v.lane) for v in self.vehicles])
        progress = np.mod(s0[None, :] + speed[None, :] * t[:, None], track.length)
        return np.stack([progress, np.broadcast_to(lanes, progress.shape)], axis=-1)


TABLE_P4_2 = Traffic(tuple(ObstacleVehicle(s, 0, 19.8 * KMH) for s in (100.0, 300.0, 500.0, 600.0))
                     + tuple(ObstacleVehicle(s, 1, 16.2 * KMH) for s in (350.0, 550.0, 600.0)))
BLOCKING = Traffic((ObstacleVehicle(150.0, 0, 30.0 * KMH), ObstacleVehicle(150.0, 1, 25.0 * KMH)))
#: the traffic presets of the env's ``traffic`` option
TRAFFIC = {"none": Traffic(), "table-p4-2": TABLE_P4_2, "blocking": BLOCKING}


def separation(track: Track, progress, lane, obstacles) -> np.ndarray:
    """Forward gap d (m,) from the EV to the nearest OV ahead in its target lane (``inf`` if none).

    Parameters
    ----------
    track : Track
    progress : array_like, shape (m,)
        The EV's progress.
    lane : array_like of int, shape (m,)
        The EV's target lane.
    obstacles : array_like, shape (m, n_obs, 2)
        (progress, lane) of the OVs at the same instants.
    """
    progress = np.atleast_1d(np.asarray(progress, dtype=float))
    obstacles = np.asarray(obstacles, dtype=float).reshape(len(progress), -1, 2)
    if obstacles.shape[1] == 0:
        return np.full(len(progress), np.inf)
    gaps = track.gap(obstacles[..., 0], progress[:, None])
    same_lane = np.round(obstacles[..., 1]) == np.asarray(lane).reshape(-1, 1)
    # the minimum across the few OVs as elementwise minima of contiguous rows (numpy's reduction along a
    # short last axis is several times slower)
    return np.ascontiguousarray(np.where(same_lane, gaps, np.inf).T).min(axis=0)
