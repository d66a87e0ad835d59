"""Cutting demonstrations into segments :math:`[t_i, t_i + \\text{duration}]` (P1 §2.1, Remark 1).

The shortest-path formulation (P1-3) learns from any piece of an optimal trajectory, so the
P1 experiments fit segments that start at :math:`t_i` and last a fixed time.  A segment is
again a :class:`~ioc_envs.data.trajectory.Trajectory` (a ``TrajectoryWithRew`` if the
demonstration had rewards) of the same problem, with ``steps`` inputs and ``steps + 1`` states.
"""

from __future__ import annotations

import numpy as np

from ioc_envs.core.problem import ProblemSpec
from ioc_envs.data.trajectory import Trajectory, TrajectoryWithRew, as_trajectory
from ioc_envs.errors import DataError

__all__ = ["segment", "segments", "steps_of"]


def steps_of(spec: ProblemSpec, seconds: float) -> int:
    """Number of sampling steps in ``seconds`` (rounded to the nearest step)."""
    steps = float(seconds) / spec.dt
    if not (np.isfinite(steps) and steps >= 0):
        raise DataError(f"a duration must be finite and non-negative, got {seconds!r}")
    return int(round(steps))


def segment(spec: ProblemSpec, demo: Trajectory, start: int, steps: int) -> Trajectory:
    """The piece of ``demo`` from step ``start`` with ``steps`` inputs.

    Parameters
    ----------
    spec : ProblemSpec
        The problem of the demonstration.
    demo : Trajectory
        A demonstration of ``spec``.
    start, steps : int
        First step and number of inputs (use :func:`steps_of` for times in seconds).

    Raises
    ------
    DataError
        If the segment does not lie inside the demonstration or is empty.
    """
    demo = as_trajectory(demo)
    states, inputs = spec.states(demo), spec.inputs(demo)
    if not (isinstance(start, (int, np.integer)) and isinstance(steps, (int, np.integer))):
        raise DataError(f"start and steps must be integers, got {start!r}, {steps!r}")
    if start < 0 or steps < 1 or start + steps > len(inputs):
        raise DataError(f"segment [{start}, {start + steps}] is not inside the demonstration of "
                        f"{len(inputs)} steps (or is empty)")
    piece = spec.trajectory(states[start: start + steps + 1], inputs[start: start + steps])
    if isinstance(demo, TrajectoryWithRew):
        return TrajectoryWithRew(obs=piece.obs, acts=piece.acts, infos=piece.infos, terminal=True,
                                 rews=np.asarray(demo.rews[start: start + steps]))
    return piece


def segments(spec: ProblemSpec, demo: Trajectory, *, duration: float, starts) -> list[Trajectory]:
    """Segments :math:`[t_i, t_i + \\text{duration}]` (seconds) of ``demo`` for each ``t_i`` in ``starts``."""
    steps = steps_of(spec, duration)
    return [segment(spec, demo, steps_of(spec, t), steps) for t in np.atleast_1d(starts)]
