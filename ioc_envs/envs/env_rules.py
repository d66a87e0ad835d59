"""The action rule of the ``ioc_envs`` Gymnasium environments (DESIGN.md §4), and their base.

They raise ``DataError`` on malformed or non-finite actions, clip out-of-range ones to the
action space (reported in ``info["action_clipped"]``, with the applied input in
``info["action"]``), and refuse to step after truncation.
(Resets use :meth:`ioc_envs.envs.catalog.EnvParams.reset_state`.)
"""

from __future__ import annotations

from typing import Any, ClassVar

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from ioc_envs.errors import ConfigError, DataError

__all__ = ["checked_action", "StateEnv"]


def checked_action(action, space: spaces.Box, k: int, horizon: int) -> tuple[np.ndarray, bool]:
    """The action clipped to ``space`` and whether it was clipped.

    Raises
    ------
    RuntimeError
        If the episode is already truncated (``k >= horizon``).
    DataError
        If the action has the wrong size or is not finite.
    """
    if k >= horizon:
        raise RuntimeError("episode is over (truncated); call reset()")
    a = np.asarray(action, dtype=np.float64).reshape(-1)
    if a.shape != space.shape or not np.isfinite(a).all():
        raise DataError(f"action must be {space.shape[0]} finite number(s), got {action!r}")
    u = np.clip(a, space.low, space.high)
    return u, bool((u != a).any())


class StateEnv(gym.Env):
    """Base of the ``ioc_envs`` envs: the state, the previous input and the step of the spec's
    observation layout (:meth:`ioc_envs.ProblemSpec.observation`; just :math:`x_k` for a
    time-invariant problem).

    Subclasses set ``params_class`` (an :class:`ioc_envs.envs.catalog.EnvParams`) and may override
    :meth:`_action_space` (unbounded by default, which SB3 refuses; a box that is no constraint of
    the problem sets :attr:`action_bounds_constrain` to False) and :meth:`_stage_cost` (default: the true
    stage cost :meth:`~ioc_envs.envs.catalog.EnvParams.stage_costs` of :math:`(x_k, u_k)`).  The
    reward of a step is minus its stage cost, the episode is truncated at the spec's horizon
    and never terminated, and ``reset`` draws :math:`x_0` with
    :meth:`~ioc_envs.envs.catalog.EnvParams.reset_state` (with :math:`u_{-1} = 0`).
    """

    metadata: ClassVar[dict[str, Any]] = {"render_modes": []}
    params_class: ClassVar[type]
    #: whether the action box is an input constraint of the problem (an evaluated behaviour that
    #: requests inputs beyond it violates a constraint); False for a box that only makes the
    #: space finite for RL libraries (``LQR-v0``)
    action_bounds_constrain: ClassVar[bool] = True

    def __init__(self, render_mode: str | None = None, **kwargs):
        if render_mode is not None:
            raise ConfigError(f"{type(self).__name__} has no render modes, got render_mode={render_mode!r}")
        self.render_mode = None
        self.params = self.params_class.from_kwargs(**kwargs)
        self.problem = self.params.spec()
        self.action_space = self._action_space()
        low, high = np.full(self.problem.obs_dim, -np.inf), np.full(self.problem.obs_dim, np.inf)
        if self.problem.observe_time:         # the elapsed fraction k / T
            low[-1], high[-1] = 0.0, 1.0
        self.observation_space = spaces.Box(low, high, dtype=np.float64)
        self._x, self._u_prev, self._k = np.zeros(self.problem.n_x), np.zeros(self.problem.n_u), 0

    def _action_space(self) -> spaces.Box:
        return spaces.Box(-np.inf, np.inf, shape=(self.problem.n_u,), dtype=np.float64)

    def _stage_cost(self, u: np.ndarray) -> float:
        """True cost of applying ``u`` at the current step (state ``self._x``, previous input
        ``self._u_prev``, step ``self._k``)."""
        return float(self.params.stage_costs(self._x[None, :], u[None, :])[0])

    def _obs(self) -> np.ndarray:
        return self.problem.observation(self._x, self._u_prev, self._k)

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        self._x = self.params.reset_state(options, self.np_random)
        self._u_prev, self._k = np.zeros(self.problem.n_u), 0
        return self._obs(), {}

    def step(self, action):
        u, clipped = checked_action(action, self.action_space, self._k, self.problem.horizon)
        cost = self._stage_cost(u)
        self._x = self.problem.step(self._x, u)
        self._u_prev, self._k = u, self._k + 1
        return self._obs(), -cost, False, self._k >= self.problem.horizon, {"action_clipped": clipped, "action": u}
