"""N copies of a built-in env stepped in one numpy call: a ``gymnasium.vector.VectorEnv``.

``StateVectorEnv("ioc_envs/ConstrainedLQ-v0", 256, system="nonlinear")`` holds 256 copies of
the env as arrays: states (N, n_x), previous inputs (N, n_u) and one step counter (the copies
start together and share the horizon).  A step applies the env's action rule to every row
(DataError if any action is malformed or not finite, clipping otherwise), then evaluates
the env's step function, the spec's dynamics (P2-1) and the true stage cost
(:meth:`ioc_envs.envs.env_rules.StateEnv.step_function`), through its vector kernel
(:func:`ioc_envs.core.kernels.python_kernel`): each operation is one numpy ufunc over the N
copies.

Conventions (Gymnasium 0.29's vector API, also valid under 1.x):

* ``reset(seed=s)`` seeds copy i with ``s + i`` and draws its initial state as the single env
  does, so copy i behaves as ``gym.make(env_id).reset(seed=s + i)`` followed by the same
  actions (to the last bit of numpy's transcendental functions).
* All copies truncate at the horizon on the same step and reset there (same-step autoreset):
  that step returns the new initial observations, ``infos["final_observation"]`` (an object
  array; ``"final_obs"`` under Gymnasium >= 1.1, as its same-step mode names it) holds the
  last ones, ``infos["final_info"]`` the last infos.
* ``infos["action"]`` (N, n_u) are the applied inputs and ``infos["action_clipped"]`` (N,)
  whether each was clipped, each with its ``"_"`` mask, as Gymnasium's vector envs report.
"""

from __future__ import annotations

import gymnasium as gym
import numpy as np
from gymnasium.utils import seeding
from gymnasium.vector.utils import batch_space

from ioc_envs.envs.env_rules import StateEnv, compiled_step
from ioc_envs.errors import ConfigError, DataError

__all__ = ["StateVectorEnv"]

#: Gymnasium >= 1.1 names the last observations of a same-step autoreset "final_obs", 0.29 "final_observation"
_FINAL_OBS = "final_obs" if hasattr(gym.vector, "AutoresetMode") else "final_observation"


class StateVectorEnv(gym.vector.VectorEnv):
    """``num_envs`` copies of the built-in env ``env_id`` (made with ``**kwargs``), stepped at once.

    Parameters
    ----------
    env_id : str
        A built-in ``ioc_envs/...`` id whose env is a state env (ConstrainedLQ-v0, LQR-v0,
        Pendulum-v0).
    num_envs : int
        N >= 1.
    **kwargs
        The env's keyword arguments (one set for every copy).

    Raises
    ------
    ConfigError
        For another env, a non-positive ``num_envs`` or bad keyword arguments.
    """

    metadata = {"render_modes": []}
    if hasattr(gym.vector, "AutoresetMode"):          # Gymnasium >= 1.1 states the convention
        metadata["autoreset_mode"] = gym.vector.AutoresetMode.SAME_STEP

    def __init__(self, env_id: str, num_envs: int, **kwargs):
        if not isinstance(num_envs, (int, np.integer)) or isinstance(num_envs, bool) or num_envs < 1:
            raise ConfigError(f"num_envs must be a positive integer, got {num_envs!r}")
        env = gym.make(env_id, **kwargs).unwrapped
        if not isinstance(env, StateEnv):
            raise ConfigError(f"{env_id} has no vector form (only the state envs of ioc_envs do)")
        self.env, self.problem, self.params = env, env.problem, env.params
        n = self.num_envs = int(num_envs)
        self.single_observation_space, self.single_action_space = env.observation_space, env.action_space
        self.observation_space = batch_space(env.observation_space, n)
        self.action_space = batch_space(env.action_space, n)
        self.render_mode, self.closed, self.viewer, self.is_vector_env = None, False, None, True   # 0.29's close
        self._step_function, self._kernel = compiled_step(env, "vector")
        self._rngs = [seeding.np_random(None)[0] for _ in range(n)]
        self._x = np.zeros((n, self.problem.n_x))
        self._u_prev, self._k = np.zeros((n, self.problem.n_u)), 0

    # ------------------------------------------------------------------ reset
    def _reset_copies(self, options: dict | None) -> np.ndarray:
        self._x = np.array([self.params.reset_state(options, rng) for rng in self._rngs])
        self._u_prev, self._k = np.zeros((self.num_envs, self.problem.n_u)), 0
        return self._obs()

    def reset(self, *, seed: int | list[int] | None = None, options: dict | None = None):
        """Reset every copy (copy i seeded with ``seed + i``, or ``seed[i]`` for a list)."""
        if seed is not None:
            seeds = list(seed) if isinstance(seed, (list, tuple)) else [int(seed) + i for i in range(self.num_envs)]
            if len(seeds) != self.num_envs:
                raise ConfigError(f"seed must be one integer or {self.num_envs} of them, got {seed!r}")
            self._rngs = [seeding.np_random(s)[0] for s in seeds]
        return self._reset_copies(options), {}

    # ------------------------------------------------------------------ step
    def _obs(self) -> np.ndarray:
        parts = [self._x]
        if self.problem.observe_previous_input:
            parts.append(self._u_prev)
        if self.problem.observe_time:
            parts.append(np.full((self.num_envs, 1), self._k / self.problem.horizon))
        return np.hstack(parts)

    def _advance(self, u: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """States after ``u`` and the stage costs, (N, n_x) and (N,)."""
        s = np.full(self.num_envs, 1.0 if self._k else 0.0)
        if self._kernel is None:      # CasADi maps the step function over the copies
            x_next, cost = self._step_function(self._x.T, self._u_prev.T, s[None, :], u.T)
            return np.asarray(x_next).T, np.asarray(cost).ravel()
        with np.errstate(all="ignore"):   # IEEE inf/NaN, as CasADi
            out = self._kernel(*self._x.T, *self._u_prev.T, s, *u.T)
        values = np.empty((self.num_envs, len(out)))
        for j, v in enumerate(out):
            values[:, j] = v
        return values[:, :-1], values[:, -1]

    def step(self, actions):
        """One step of every copy: actions (N, n_u) -> obs, rewards, terminated, truncated, infos."""
        if self._k >= self.problem.horizon:
            raise RuntimeError("episode is over (truncated); call reset()")
        n, n_u = self.num_envs, self.problem.n_u
        try:
            a = np.asarray(actions, dtype=np.float64).reshape(n, n_u)
        except (TypeError, ValueError):
            raise DataError(f"actions must be {n} x {n_u} finite numbers, got {actions!r}") from None
        if not np.isfinite(a).all():
            raise DataError(f"actions must be finite, got non-finite rows {np.flatnonzero(~np.isfinite(a).all(1))}")
        u = np.clip(a, self.single_action_space.low, self.single_action_space.high)
        x_next, cost = self._advance(u)
        self._x, self._u_prev, self._k = x_next, u, self._k + 1
        obs, truncated = self._obs(), self._k >= self.problem.horizon
        everyone, clipped = np.ones(n, dtype=bool), (u != a).any(axis=1)
        infos = {"action": u, "_action": everyone, "action_clipped": clipped, "_action_clipped": everyone}
        if truncated:
            final_obs, final_info = np.empty(n, dtype=object), np.empty(n, dtype=object)
            final_obs[:] = list(obs)
            final_info[:] = [{"action": u[i], "action_clipped": bool(clipped[i])} for i in range(n)]
            infos.update({_FINAL_OBS: final_obs, f"_{_FINAL_OBS}": everyone, "final_info": final_info,
                          "_final_info": everyone})
            obs = self._reset_copies(None)
        return obs, -cost, np.zeros(n, dtype=bool), np.full(n, truncated), infos
