"""``ioc_envs/DrivingTrack-v0``: the personalised motion-planning study of P4 (§9–11).

A kinematic single-track car (P4 §10.1, :math:`T_s = 0.5` s, :mod:`.driving.vehicle`) on the
two-lane oval of P4 §9 (or a circular track of Table P4-5, :mod:`.driving.track`), with the
obstacle vehicles of Table P4-2 (``traffic="table-p4-2"``, Task 2), none (Task 1) or the two
blocking vehicles of Figure P4-8 (:mod:`.driving.traffic`).  A synthetic driver drives it:
``driver="driver1"`` … ``"driver5"`` are the stochastic driver model (P4-6)–(P4-8) with the
parameters of Table P4-3 as ground truth, ``"common"`` the common parameters (P4-21)
(:mod:`.driving.drivers`).  The data kind is ``driving-log``
(:meth:`DrivingTrackParams.driving_logs`): one :class:`ioc_envs.DrivingLog` per drive of
``minutes`` (15 min per task in P4).

**Misspecified demonstrator** (``demonstrator="misspecified"``): a pure-pursuit preview
driver with a lateral-acceleration speed budget, a reaction lag and action noise
(:class:`~ioc_envs.envs.driving.drivers.PreviewDriver`), whose inputs no (Q, R, θ) of (P4-8)
produces.

**Problem spec.**  P4's parameters are covariances and requirement parameters that enter the
driver model nonlinearly, not the weights of a feature map; the estimators of P4 (``methods``,
data kind ``driving-log``) use only the spec's dimensions and dynamics (P4-3).  The spec's
objective family is the one-step planning objective behind (P4-5) — the negative
log-density of the input and of the slack, :math:`\\tfrac12u^TQ^{-1}u + \\tfrac12e^TR^{-1}e` —
for the traffic-free requirements (centerline at the preview point of the right lane,
velocity, comfort) at the common requirement parameters θ^c (P4-21c), linear in the entries
of the information matrices :math:`Q^{-1}` (diagonal) and :math:`R^{-1}` (centerline
independent), so feature-weight estimators can be run on it too.
"""

from __future__ import annotations

import dataclasses
import math
from typing import ClassVar

import casadi as ca
import gymnasium as gym
import numpy as np
from gymnasium import spaces

from ioc_envs.core.problem import ProblemSpec
from ioc_envs.data.driving_log import DrivingLog
from ioc_envs.envs.base import EnvParams, check_count
from ioc_envs.envs.driving.drivers import COMMON, KalmanDriver, PreviewDriver, driver_by_name
from ioc_envs.envs.driving.requirements import Requirements, comfort
from ioc_envs.envs.driving.simulate import drive, start_state
from ioc_envs.envs.driving.track import track_by_name
from ioc_envs.envs.driving.traffic import TRAFFIC, separation
from ioc_envs.envs.driving.vehicle import INPUT_LIMITS
from ioc_envs.envs.env_rules import checked_action
from ioc_envs.errors import ConfigError, DataError
from ioc_envs.registration import NAMESPACE

__all__ = ["DrivingTrackParams", "DrivingTrackEnv", "PARAM_NAMES", "SEPARATION_CAP"]

#: information-matrix entries of the spec's objective family (module docstring)
PARAM_NAMES = ("Qinv_11", "Qinv_22", "Rinv_11", "Rinv_22", "Rinv_23", "Rinv_33")
#: the separation in the observation where no OV is relevant (m)
SEPARATION_CAP = 1000.0


def _spec_features(requirements: Requirements):
    """:math:`\\phi(x_{k-1}, u_k)` with :math:`\\theta^T\\phi = \\frac12u^TQ^{-1}u + \\frac12e^TR^{-1}e`."""
    track, vehicle, theta = requirements.track, requirements.vehicle, COMMON.theta

    def features(x, u):
        xn = vehicle.casadi_step(x, u)
        n = track.casadi_offset(xn[0] + requirements.preview * ca.cos(xn[2]),
                                xn[1] + requirements.preview * ca.sin(xn[2]))
        a_y = xn[3] ** 2 * ca.tan(xn[4]) / vehicle.wheel_base
        e_l, e_v = -n ** 2, requirements.v_nom - xn[3]
        e_c = -comfort(u[0], a_y, theta.s, theta.n_c)[0]
        return ca.vertcat(0.5 * u[0] ** 2, 0.5 * u[1] ** 2, 0.5 * e_l ** 2, 0.5 * e_v ** 2, e_v * e_c, 0.5 * e_c ** 2)

    return features


@dataclasses.dataclass(frozen=True)
class DrivingTrackParams(EnvParams):
    """Parameters of ``DrivingTrack-v0``.

    Parameters
    ----------
    driver : str
        The synthetic driver (ground truth): ``"driver1"`` … ``"driver5"`` (Table P4-3) or
        ``"common"`` (P4-21).
    track : str
        ``"oval"`` (P4 §9) or ``"circle-r<radius>"`` (Table P4-5: 500, 100, 50, 25 m).
    traffic : str
        ``"none"`` (Task 1), ``"table-p4-2"`` (Task 2) or ``"blocking"`` (Figure P4-8).
    minutes : float
        Length of an episode and of a recorded drive (P4: 15 min per task).
    """

    env_id: ClassVar[str] = f"{NAMESPACE}/DrivingTrack-v0"
    truth_fields: ClassVar[tuple[str, ...]] = ("driver",)
    data_kinds: ClassVar[tuple[str, ...]] = ("driving-log",)
    driver: str = "driver1"
    track: str = "oval"
    traffic: str = "none"
    minutes: float = 15.0

    def __post_init__(self):
        driver_by_name(self.driver)
        track_by_name(self.track)
        if self.traffic not in TRAFFIC:
            raise ConfigError(f"unknown traffic {self.traffic!r}; valid: {sorted(TRAFFIC)}")
        if not (isinstance(self.minutes, (int, float)) and not isinstance(self.minutes, bool)
                and math.isfinite(self.minutes) and self.minutes * 60 >= 0.5):
            raise ConfigError(f"minutes must be a positive number (at least one 0.5 s step), got {self.minutes!r}")

    # ------------------------------------------------------------------ the problem
    @property
    def requirements(self) -> Requirements:
        return Requirements(track_by_name(self.track))

    @property
    def steps(self) -> int:
        """Steps of an episode / a drive: minutes * 60 / T_s."""
        return int(round(self.minutes * 60 / self.requirements.vehicle.dt))

    def build_spec(self) -> ProblemSpec:
        requirements = self.requirements
        lim = np.asarray(INPUT_LIMITS)
        return ProblemSpec.from_stage_cost(
            name=f"{self.env_id}[{self.track}]", n_x=5, n_u=2, horizon=1, dt=requirements.vehicle.dt,
            dynamics=requirements.vehicle.casadi_step, stage_features=_spec_features(requirements),
            param_names=PARAM_NAMES, param_lower=(0.0, 0.0, 0.0, -math.inf, -math.inf, -math.inf),
            psd_blocks=(("Rinv_vc", (("Rinv_22", "Rinv_23"), ("Rinv_23", "Rinv_33"))),),
            input_bounds=(-lim, lim), description="P4 single-track car on a two-lane track, driving logs",
            env_id=self.env_id, env_kwargs=self.family_kwargs())

    def truth(self) -> dict[str, np.ndarray]:
        """The driver's Q, R and requirement parameters s, n_c, d_min, t_s by name."""
        p = driver_by_name(self.driver)
        names = ("s", "n_c", "d_min", "t_s")
        return {"Q": p.Q.copy(), "R": p.R.copy(), **{n: np.array(v) for n, v in zip(names, p.theta.array())}}

    def expert(self) -> KalmanDriver:
        """The true driver model (P4-8) of ``driver`` (stochastic; see :meth:`driving_logs`)."""
        return KalmanDriver(driver_by_name(self.driver), self.requirements)

    def misspecified_demonstrator(self) -> PreviewDriver:
        return PreviewDriver(self.requirements)

    def demonstrator(self, name: str = "exact"):
        return self.expert() if name == "exact" else super().demonstrator(name)

    def sample_initial_state(self, rng: np.random.Generator) -> np.ndarray:
        """The start of every drive: the beginning of a straight, right lane, v_nom (Table P4-2)."""
        return start_state(self.requirements)

    def stage_costs(self, states: np.ndarray, inputs: np.ndarray) -> np.ndarray:
        """Minus the step terms of (P4-11) under the driver's (Q, R, θ), for a drive from t = 0
        (the target lane replayed with the driver's rule)."""
        states, inputs = np.atleast_2d(states), np.atleast_2d(inputs)
        driver, requirements = self.expert(), self.requirements
        obstacles = TRAFFIC[self.traffic].at(requirements.vehicle.dt * np.arange(len(states)), requirements.track)
        costs, lane = np.zeros(len(inputs)), 0
        for k in range(len(inputs)):
            lane = driver.lane(requirements.vehicle.f(states[k]), lane, obstacles[k + 1])
            costs[k] = -driver.log_likelihood(states[k], inputs[k], lane, obstacles[k + 1])
        return costs

    # ------------------------------------------------------------------ data
    def driving_logs(self, n: int, *, seed: int | None, demonstrator: str = "exact") -> list[DrivingLog]:
        """``n`` drives of ``minutes`` each by the driver (or the misspecified one), seeded.

        Raises
        ------
        ConfigError
            Invalid count or unknown demonstrator.
        """
        n, rng = check_count(n), np.random.default_rng(seed)
        requirements, traffic = self.requirements, TRAFFIC[self.traffic]
        name = self.driver if demonstrator == "exact" else demonstrator
        return [drive(self.demonstrator(demonstrator), requirements, traffic, self.steps, rng, name=name)
                for _ in range(n)]

    def demonstrations(self, n: int, **kwargs):
        raise ConfigError(f"{self.env_id} generates driving-log data, not demonstrations: use "
                          "ioc_envs.driving_logs(...) or params.driving_logs(...)")


class DrivingTrackEnv(gym.Env):
    """The ego vehicle of P4 on a two-lane track with obstacle vehicles.

    ## Description

    A kinematic single-track car (wheel base 2.8 m) sampled at :math:`T_s = 0.5` s in the form
    :math:`x_k = f(x_{k-1}) + g(x_{k-1})u_k` (P4-3; a second-order Taylor step, so that the
    inputs reach position and heading within a step).  The task is the one of P4's drivers:
    follow the target lane's centerline at :math:`v_{\\text{nom}} = 50` km/h, comfortably,
    keeping a safe distance from the obstacle vehicles (OVs).  The target lane is the right
    one unless the driver's rule moves to the left lane past an OV (``info["lane"]``).
    Source: paper P4, §9–10 (Tables P4-2, P4-3).

    ## Action Space

    ``Box([-6, -0.5], [6, 0.5], (2,), float64)``: longitudinal acceleration (m/s²) and
    steering rate (rad/s).  Out-of-range actions are clipped (``info["action_clipped"]``,
    ``info["action"]``); NaN or inf raise ``DataError``.

    ## Observation Space

    ``Box(-inf, inf, (9,), float64)``:

    | Num | Observation                                              | Unit  |
    |-----|----------------------------------------------------------|-------|
    | 0-1 | position p_X, p_Y                                        | m     |
    | 2   | heading psi (not wrapped)                                | rad   |
    | 3   | longitudinal velocity v_x                                | m/s   |
    | 4   | steering angle delta                                     | rad   |
    | 5   | progress along the track                                 | m     |
    | 6   | lateral offset from the right lane's centerline (left +) | m     |
    | 7   | target lane (0 right, 1 left)                            | -     |
    | 8   | separation d to the relevant OV (1000 if none)           | m     |

    ## Rewards

    The step's term of the log-likelihood (P4-11) of the driver model with the driver's
    (Q, R, θ): :math:`\\log p(u_k|\\hat u_k, \\Sigma_k) + \\log p(v_k|0, R)` — how likely the driver
    would have been to act so, and how well the requirements are met.

    ## Starting State

    The beginning of a straight, on the right lane's centerline, aligned, at 50 km/h, wheels
    straight; ``options={"initial_state": x0}`` sets another (5 numbers).  OVs start at their
    Table P4-2 positions.

    ## Episode End

    Truncated after ``minutes`` (default 15 min = 1800 steps); never terminated (off the road
    the reward stays finite, however far: the likelihood is evaluated in information form).
    A step after truncation raises ``RuntimeError``.

    ## Arguments

    ``gym.make("ioc_envs/DrivingTrack-v0", driver="driver1", track="oval", traffic="none",
    minutes=15.0)`` — see :class:`DrivingTrackParams`.

    ## Version History

    * v0: initial version.
    """

    metadata: ClassVar[dict] = {"render_modes": []}

    def __init__(self, render_mode: str | None = None, **kwargs):
        if render_mode is not None:
            raise ConfigError(f"DrivingTrackEnv has no render modes, got render_mode={render_mode!r}")
        self.render_mode = None
        self.params = DrivingTrackParams.from_kwargs(**kwargs)
        self._requirements, self._driver = self.params.requirements, self.params.expert()
        self._traffic = TRAFFIC[self.params.traffic]
        lim = np.asarray(INPUT_LIMITS, dtype=np.float64)
        self.action_space = spaces.Box(-lim, lim, dtype=np.float64)
        self._low, self._high = tuple(self.action_space.low.tolist()), tuple(self.action_space.high.tolist())
        self.observation_space = spaces.Box(-np.inf, np.inf, shape=(9,), dtype=np.float64)
        self._x, self._k, self._lane = start_state(self._requirements), 0, 0

    def _obstacles(self, k: int) -> np.ndarray:
        return self._traffic.at(k * self._requirements.vehicle.dt, self._requirements.track)[0]

    def _obs(self) -> np.ndarray:
        track = self._requirements.track
        frame = track.project(self._x[:2])
        d = separation(track, frame.progress, [self._lane], self._obstacles(self._k)[None])[0]
        return np.r_[self._x, frame.progress[0], frame.offset[0], float(self._lane), min(d, SEPARATION_CAP)]

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        x0 = (options or {}).get("initial_state")
        if x0 is None:
            self._x = start_state(self._requirements)
        else:
            x = np.asarray(x0, dtype=np.float64).reshape(-1)
            if x.shape != (5,) or not np.isfinite(x).all():
                raise DataError(f"initial_state must be 5 finite numbers, got {x0!r}")
            self._x = x
        self._k, self._lane = 0, 0
        return self._obs(), {}

    def step(self, action):
        u, clipped = checked_action(action, self._low, self._high, self._k, self.params.steps)
        u = np.asarray(u)
        obstacles = self._obstacles(self._k + 1)
        vehicle = self._requirements.vehicle
        self._lane = self._driver.lane(vehicle.f(self._x), self._lane, obstacles)
        reward = self._driver.log_likelihood(self._x, u, self._lane, obstacles)
        self._x, self._k = vehicle.step(self._x, u), self._k + 1
        info = {"action_clipped": clipped, "action": u, "lane": self._lane}
        return self._obs(), reward, False, self._k >= self.params.steps, info
