"""The container of demonstrations: a light trajectory type that needs neither torch nor ``imitation``.

:class:`Trajectory` and :class:`TrajectoryWithRew` have the fields and the validation of
``imitation.data.types.Trajectory`` / ``TrajectoryWithRew`` (``imitation`` 1.0): ``obs`` has
one row more than ``acts`` (states :math:`x_0 \\dots x_T`, inputs :math:`u_0 \\dots u_{T-1}`),
``infos`` is None or one dict per action, a trajectory has at least one action, and ``rews``
is a float vector with one entry per action.  Code written against ``imitation``'s types reads
them unchanged; :func:`as_trajectory` turns an ``imitation`` trajectory into this type (so
estimators accept both), and ``baselines.imitation_adapters.to_imitation`` goes the other way
at the boundary of the deep baselines.  Only the ``imitation`` module already imported by the
caller is consulted (``sys.modules``): this module never imports ``imitation`` or torch.
"""

from __future__ import annotations

import dataclasses
import sys

import numpy as np

from ioc_envs.errors import DataError

__all__ = ["Trajectory", "TrajectoryWithRew", "as_trajectory", "is_trajectory"]

_IMITATION_TYPES = "imitation.data.types"


@dataclasses.dataclass(frozen=True, eq=False)
class Trajectory:
    """One recorded episode (or piece of one): observations, actions, infos.

    Parameters
    ----------
    obs : ndarray, shape (T+1, obs_dim)
        Observations, one more than actions.
    acts : ndarray, shape (T, act_dim)
        Actions; at least one.
    infos : ndarray of dict, shape (T,), or None
        The ``info`` dicts of the steps (None: no infos).
    terminal : bool
        Whether the trajectory ends in the last state of its episode.

    Raises
    ------
    DataError
        (a ``ValueError``) if the lengths of ``obs``, ``acts`` and ``infos`` do not fit or there
        is no action.
    """

    obs: np.ndarray
    acts: np.ndarray
    infos: np.ndarray | None
    terminal: bool

    def __post_init__(self):
        if len(self.obs) != len(self.acts) + 1:
            raise DataError(f"expected one more observation than actions: {len(self.obs)} != {len(self.acts)} + 1")
        if self.infos is not None and len(self.infos) != len(self.acts):
            raise DataError(f"infos, when given, are one per action: {len(self.infos)} != {len(self.acts)}")
        if len(self.acts) == 0:
            raise DataError("a trajectory needs at least one action")

    def __len__(self) -> int:
        """Number of transitions (= actions)."""
        return len(self.acts)

    def __eq__(self, other) -> bool:
        """Same type, and equal arrays field by field (``infos=None`` equals empty dicts)."""
        if type(other) is not type(self):
            return False
        if len(self) != len(other):
            return False
        for field in dataclasses.fields(self):
            name = field.name
            value, other_value = getattr(self, name), getattr(other, name)
            if name == "infos":
                value = [{}] * len(self) if value is None else value
                other_value = [{}] * len(other) if other_value is None else other_value
            if not np.array_equal(value, other_value):
                return False
        return True


@dataclasses.dataclass(frozen=True, eq=False)
class TrajectoryWithRew(Trajectory):
    """A :class:`Trajectory` with the rewards of its steps.

    Parameters
    ----------
    rews : ndarray of float, shape (T,)
        The reward of each step.

    Raises
    ------
    DataError
        As :class:`Trajectory`, or if ``rews`` is not a float vector of one entry per action.
    """

    rews: np.ndarray

    def __post_init__(self):
        super().__post_init__()
        rews = self.rews
        if not isinstance(rews, np.ndarray) or rews.shape != (len(self.acts),):
            raise DataError(f"rewards are a 1-D array with one entry per action: "
                            f"shape {np.shape(rews)} != ({len(self.acts)},)")
        if not np.issubdtype(rews.dtype, np.floating):
            raise DataError(f"rewards must be floats, got dtype {rews.dtype}")


def _imitation_classes() -> tuple[type, type] | None:
    """``imitation``'s (Trajectory, TrajectoryWithRew) if the caller has imported them, else None."""
    types = sys.modules.get(_IMITATION_TYPES)
    if types is None:
        return None
    return types.Trajectory, types.TrajectoryWithRew


def is_trajectory(obj) -> bool:
    """Whether ``obj`` is a trajectory of this module or of ``imitation.data.types``."""
    if isinstance(obj, Trajectory):
        return True
    theirs = _imitation_classes()
    return theirs is not None and isinstance(obj, theirs[0])


def as_trajectory(obj) -> Trajectory:
    """``obj`` as a :class:`Trajectory` (a :class:`TrajectoryWithRew` if it has rewards).

    Parameters
    ----------
    obj : Trajectory or imitation.data.types.Trajectory
        A trajectory of either type; one of this module is returned as it is.

    Raises
    ------
    DataError
        If ``obj`` is no trajectory (or an ``imitation`` one that fails this module's validation).
    """
    if isinstance(obj, Trajectory):
        return obj
    theirs = _imitation_classes()
    if theirs is None or not isinstance(obj, theirs[0]):
        raise DataError(f"expected a Trajectory (ioc_envs or imitation), got {type(obj).__name__}")
    fields = dict(obs=obj.obs, acts=obj.acts, infos=obj.infos, terminal=obj.terminal)
    if isinstance(obj, theirs[1]):
        return TrajectoryWithRew(**fields, rews=obj.rews)
    return Trajectory(**fields)
