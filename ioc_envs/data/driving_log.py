"""Logs of human driving: the data of P4 (Kalman-filter inverse learning of a motion planner).

P4 learns the requirement parameters :math:`\\theta` and the covariances Q, R of a motion
planner from human-driven data :math:`\\mathcal D = \\{(x_0, y_0), \\dots, (x_T, y_T)\\}`
(Problem 1): the vehicle's states :math:`x_k` of the motion model
:math:`x_k = f(x_{k-1}) + g(x_{k-1})u_k` (P4-3), whose input :math:`u_k` acts from step k-1 to
k, and the requirements (P4-4) — centerline distance, velocity against :math:`v_{\\text{nom}}`,
passenger comfort and obstacle avoidance (P4 §9.2).  The estimator evaluates
:math:`h_\\theta(x_k, u_k)` itself; the log carries what was measured: states, inputs, the
measured requirement quantities (squared centerline distance, velocity, accelerations,
separation to the relevant obstacle vehicle) and the track and traffic context they were
measured in.  :class:`DrivingLog` validates all of it on construction.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from ioc_envs.data.checks import column, frozen, names
from ioc_envs.errors import DataError

__all__ = ["DrivingLog", "TrafficContext"]


def _array(value, what: str, shape: tuple, *, integer: bool = False) -> np.ndarray:
    """``value`` as a read-only float (or int) array of ``shape`` (None entries: any size), finite."""
    try:
        array = np.array(value, dtype=float)
    except (TypeError, ValueError) as exc:
        raise DataError(f"driving log: {what} must be numeric: {exc}") from None
    if array.ndim != len(shape) or any(s is not None and a != s for a, s in zip(array.shape, shape)):
        want = "(" + ", ".join("n" if s is None else str(s) for s in shape) + ")"
        raise DataError(f"driving log: {what} must have shape {want}, got {array.shape}")
    if not np.isfinite(array).all():
        raise DataError(f"driving log: {what} must be finite (found NaN or inf)")
    if integer:
        if not np.array_equal(array, np.round(array)):
            raise DataError(f"driving log: {what} must be integers")
        array = array.astype(int)
    return frozen(array)


@dataclasses.dataclass(frozen=True, eq=False)
class TrafficContext:
    """Where a log was driven: the track, the ego lane and progress, the obstacle vehicles.

    Parameters
    ----------
    track : str
        Track identifier, e.g. ``"oval-200m-r53.6m"`` or ``"circle-r50m"`` (P4 §9–10).
    lane : array_like of int, shape (T+1,)
        The ego vehicle's target lane at every step (0: right lane): the lane whose centerline
        the requirement measures and whose obstacle vehicles are relevant (it changes when the
        driver decides a lane change, before the car has crossed).
    progress : array_like, shape (T+1,)
        Arc length along the track's reference line (m), non-decreasing modulo a lap.
    obstacles : array_like, shape (T+1, n_obs, 2), optional
        Each obstacle vehicle's (progress along the track in m, lane) per step; ``n_obs``
        may be 0 (Task 1: no traffic).
    separation : array_like, shape (T+1,), optional
        Distance d_k to the relevant obstacle vehicle (P4-17), ``inf`` where none is relevant.
    """

    track: str
    lane: np.ndarray
    progress: np.ndarray
    obstacles: np.ndarray | None = None
    separation: np.ndarray | None = None

    def validated(self, steps: int) -> TrafficContext:
        """A copy checked against a log of ``steps`` + 1 time points.

        Raises
        ------
        DataError
            Wrong shapes or non-finite entries.
        """
        if not isinstance(self.track, str) or not self.track:
            raise DataError(f"driving log: the track must be a non-empty name, got {self.track!r}")
        obstacles = None
        if self.obstacles is not None:
            obstacles = np.array(self.obstacles, dtype=float)
            if obstacles.size == 0:
                obstacles = obstacles.reshape(steps + 1, 0, 2)
            obstacles = _array(obstacles, "obstacles", (steps + 1, None, 2))
        separation = None
        if self.separation is not None:
            separation = np.array(self.separation, dtype=float)
            if separation.shape != (steps + 1,) or np.isnan(separation).any() or (separation < 0).any():
                raise DataError(f"driving log: separation must be {steps + 1} non-negative distances "
                                "(inf where no obstacle is relevant)")
            separation = frozen(separation)
        return TrafficContext(self.track, _array(self.lane, "lane", (steps + 1,), integer=True),
                              _array(self.progress, "progress", (steps + 1,)), obstacles, separation)


@dataclasses.dataclass(frozen=True, eq=False)
class DrivingLog:
    """One drive of one driver: states, inputs, measured requirements and context (P4 Problem 1).

    Parameters
    ----------
    time : array_like, shape (T+1,)
        Sampling instants in seconds, equally spaced by ``dt``.
    states : array_like, shape (T+1, n_x)
        :math:`x_0, \\dots, x_T` of the motion model (P4-3).
    inputs : array_like, shape (T, n_u)
        :math:`u_1, \\dots, u_T`; row k-1 holds :math:`u_k`, the input from step k-1 to k (P4-3).
    requirements : array_like, shape (T+1, n_y)
        The measured requirement quantities at every step (one column per name).
    requirement_names : sequence of str, length n_y
        E.g. ``("centerline", "velocity", "comfort", "obstacle")`` (P4 §9.2).
    targets : array_like, shape (n_y,)
        The requirement values :math:`y_k` the planner asks for, e.g. (0, v_nom, 0, 0).
    context : TrafficContext
    driver : str
        Who drove (the synthetic driver's id).
    dt : float
        Sampling time :math:`T_s` (P4 §10.1 uses 0.5 s).

    Raises
    ------
    DataError
        Wrong shapes, non-finite values, unevenly spaced time, malformed names or context.
    """

    time: np.ndarray
    states: np.ndarray
    inputs: np.ndarray
    requirements: np.ndarray
    requirement_names: tuple[str, ...]
    targets: np.ndarray
    context: TrafficContext
    driver: str
    dt: float

    def __post_init__(self):
        states = _array(self.states, "states", (None, None))
        if len(states) < 2 or states.shape[1] == 0:
            raise DataError(f"driving log: states must have shape (T+1, n_x) with T >= 1, got {states.shape}")
        steps = len(states) - 1
        if not (isinstance(self.dt, (int, float, np.floating)) and not isinstance(self.dt, bool)
                and np.isfinite(self.dt) and self.dt > 0):
            raise DataError(f"driving log: dt must be a positive number of seconds, got {self.dt!r}")
        time = _array(self.time, "time", (steps + 1,))
        if not np.allclose(np.diff(time), self.dt, rtol=1e-9, atol=1e-9 * max(1.0, abs(time[-1]))):
            raise DataError(f"driving log: time must advance by dt = {self.dt:g} s at every step")
        inputs = np.asarray(self.inputs, dtype=float) if np.ndim(self.inputs) != 1 else np.reshape(self.inputs, (-1, 1))
        requirements = _array(self.requirements, "requirements", (steps + 1, None))
        labels = names(self.requirement_names, requirements.shape[1], "driving log: requirement_names", distinct=True)
        if not isinstance(self.context, TrafficContext):
            raise DataError(f"driving log: context must be a TrafficContext, got {type(self.context).__name__}")
        if not isinstance(self.driver, str) or not self.driver:
            raise DataError(f"driving log: driver must be a non-empty id, got {self.driver!r}")
        for name, value in (("time", time), ("states", states), ("inputs", _array(inputs, "inputs", (steps, None))),
                            ("requirements", requirements), ("requirement_names", labels),
                            ("targets", _array(self.targets, "targets", (len(labels),))),
                            ("context", self.context.validated(steps)), ("dt", float(self.dt))):
            object.__setattr__(self, name, value)

    @property
    def steps(self) -> int:
        """T, the number of inputs."""
        return len(self.inputs)

    @property
    def seconds(self) -> float:
        return self.steps * self.dt

    def requirement(self, name: str) -> np.ndarray:
        """The measured values (T+1,) of one requirement.

        Raises
        ------
        DataError
            For a name the log does not carry.
        """
        return column(self.requirements, self.requirement_names, name, "driving log")

    def window(self, start: int, stop: int) -> DrivingLog:
        """Steps ``start..stop`` (states and requirements at start..stop, the inputs between).

        Raises
        ------
        DataError
            Unless ``0 <= start < stop <= T``.
        """
        if not (isinstance(start, (int, np.integer)) and isinstance(stop, (int, np.integer))
                and 0 <= start < stop <= self.steps):
            raise DataError(f"driving log: a window needs 0 <= start < stop <= {self.steps}, got {start}, {stop}")
        c, rows = self.context, slice(start, stop + 1)
        context = TrafficContext(c.track, c.lane[rows], c.progress[rows],
                                 None if c.obstacles is None else c.obstacles[rows],
                                 None if c.separation is None else c.separation[rows])
        return DrivingLog(self.time[rows], self.states[rows], self.inputs[start:stop], self.requirements[rows],
                          self.requirement_names, self.targets, context, self.driver, self.dt)
