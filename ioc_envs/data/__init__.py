"""Data estimators learn from: the registry of data kinds and their typed containers."""

from ioc_envs.data.driving_log import DrivingLog, TrafficContext
from ioc_envs.data.kinds import DEMONSTRATIONS, DRIVING_LOG, RATINGS, DataKind
from ioc_envs.data.ratings import GAIT_PHASES, Ratings
from ioc_envs.data.trajectory import Trajectory, TrajectoryWithRew

__all__ = ["DEMONSTRATIONS", "DRIVING_LOG", "RATINGS", "DataKind", "DrivingLog", "GAIT_PHASES", "Ratings",
           "TrafficContext", "Trajectory", "TrajectoryWithRew"]
