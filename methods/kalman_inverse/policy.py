"""The learned planner as a Gymnasium/SB3-style policy of ``DrivingTrack-v0``.

A fit's Q, R and θ parameterise the particle-filter planner of P4 §11
(:class:`ioc_envs.envs.driving.planner.ParticlePlanner`): ``predict(obs)`` reads the vehicle
state, the target lane and the separation d from the env's observation, places the relevant
obstacle vehicle d metres ahead in the target lane (held where it is over the planning
horizon: the observation carries no OV speeds) and returns the planned input.
"""

from __future__ import annotations

import numpy as np

from ioc_envs import DataError
from ioc_envs.envs.driving.drivers import DriverParams
from ioc_envs.envs.driving.planner import ParticlePlanner
from ioc_envs.envs.driving.requirements import Requirements

__all__ = ["PlannerPolicy"]

#: the env's observation: 5 states, progress, offset, target lane, separation (capped)
_OBS_SIZE = 9
_SEPARATION_CAP = 1000.0


class PlannerPolicy:
    """``predict(obs, deterministic=True) -> (action, None)`` with the planner of a fit.

    Parameters
    ----------
    params : DriverParams
        The learned Q, R and θ.
    requirements : Requirements
        The track's requirement function.
    seed : int
        Seed of the planner's particles (one generator per policy).
    """

    def __init__(self, params: DriverParams, requirements: Requirements, seed: int = 0):
        self.planner = ParticlePlanner(params, requirements)
        self.rng = np.random.default_rng(seed)

    def predict(self, obs, state=None, episode_start=None, deterministic: bool = True):
        obs = np.asarray(obs, dtype=float).reshape(-1)
        if obs.shape != (_OBS_SIZE,) or not np.isfinite(obs).all():
            raise DataError(f"the planner policy needs a DrivingTrack-v0 observation of {_OBS_SIZE} finite numbers, "
                            f"got shape {obs.shape}")
        x, progress, lane, d = obs[:5], obs[5], int(round(obs[7])), obs[8]
        obstacles = np.zeros((0, 2)) if d >= _SEPARATION_CAP else np.array([[progress + d, float(lane)]])
        return self.planner.decide(x, lane, obstacles, self.rng), None
