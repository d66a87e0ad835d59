"""The action rule of the ``ioc_envs`` Gymnasium environments (DESIGN.md §4), and their base.

They raise ``DataError`` on malformed or non-finite actions, clip out-of-range ones to the
action space (reported in ``info["action_clipped"]``, with the applied input in
``info["action"]``), and refuse to step after truncation.
(Resets use :meth:`ioc_envs.envs.catalog.EnvParams.reset_state`.)

**Step path.**  A step is the spec's dynamics (P2-1) and the env's true stage cost, one
CasADi SX function ``(x_k, u_{k-1}, s_k, u_k) -> (x_{k+1}, cost)`` built when the env is made
(:meth:`StateEnv.step_function`), evaluated through its plain-Python kernel
(:func:`ioc_envs.core.kernels.python_kernel`: the same floating-point operations as CasADi,
without the 30 µs of a CasADi call), with the state held as Python floats between steps.
``s_k = [k >= 1]`` says whether a previous input exists (costs on input increments start at
k = 1).
"""

from __future__ import annotations

import math
from collections import OrderedDict
from collections.abc import Callable
from typing import Any, ClassVar

import casadi as ca
import gymnasium as gym
import numpy as np
from gymnasium import spaces

from ioc_envs.core.kernels import UnsupportedOperation, python_kernel
from ioc_envs.errors import ConfigError, DataError

__all__ = ["checked_action", "compiled_step", "StateEnv"]

#: (env class, params, flavour) -> (step function, kernel): the most recently used few
_COMPILED: OrderedDict = OrderedDict()
_COMPILED_SIZE = 64


def checked_action(action, low: tuple[float, ...], high: tuple[float, ...], k: int,
                   horizon: int) -> tuple[list[float], bool]:
    """The action clipped to the bounds ``low``, ``high`` (as floats) and whether it was clipped.

    Raises
    ------
    RuntimeError
        If the episode is already truncated (``k >= horizon``).
    DataError
        If the action has the wrong size or is not finite.
    """
    if k >= horizon:
        raise RuntimeError("episode is over (truncated); call reset()")
    try:
        values = np.asarray(action, dtype=np.float64).ravel().tolist()
    except (TypeError, ValueError):
        values = None
    if values is None or len(values) != len(low) or not all(map(math.isfinite, values)):
        raise DataError(f"action must be {len(low)} finite number(s), got {action!r}")
    u = [lo if v < lo else hi if v > hi else v for v, lo, hi in zip(values, low, high)]
    return u, u != values


def compiled_step(env: StateEnv, flavour: str) -> tuple[ca.Function, Callable | None]:
    """The env's :meth:`~StateEnv.step_function` and its Python kernel of ``flavour``
    (:func:`~ioc_envs.core.kernels.python_kernel`; None where an operation has no
    translation), built once per env class and parameters (a few milliseconds) and shared."""
    key = (type(env), env.params, flavour)
    if key in _COMPILED:
        _COMPILED.move_to_end(key)
        return _COMPILED[key]
    fn = env.step_function()
    try:
        kernel = python_kernel(fn, flavour)
    except UnsupportedOperation:
        kernel = None
    _COMPILED[key] = fn, kernel
    if len(_COMPILED) > _COMPILED_SIZE:
        _COMPILED.popitem(last=False)
    return fn, kernel


class StateEnv(gym.Env):
    """Base of the ``ioc_envs`` envs: the state, the previous input and the step of the spec's
    observation layout (:meth:`ioc_envs.ProblemSpec.observation`; just :math:`x_k` for a
    time-invariant problem).

    Subclasses set ``params_class`` (an :class:`ioc_envs.envs.catalog.EnvParams`), define
    :meth:`_cost_expression` (the true stage cost on CasADi symbols, equal to
    :meth:`~ioc_envs.envs.catalog.EnvParams.stage_costs`) and may override
    :meth:`_action_space` (unbounded by default, which SB3 refuses; a box that is no constraint
    of the problem sets :attr:`action_bounds_constrain` to False).  The reward of a step is minus
    its stage cost, the episode is truncated at the spec's horizon and never terminated, and
    ``reset`` draws :math:`x_0` with :meth:`~ioc_envs.envs.catalog.EnvParams.reset_state` (with
    :math:`u_{-1} = 0`).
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
        self._low, self._high = tuple(self.action_space.low.tolist()), tuple(self.action_space.high.tolist())
        self._step_function, kernel = compiled_step(self, "scalar")
        self._kernel = kernel or self._casadi_kernel   # a spec with operations the kernel lacks: CasADi itself
        self._x, self._u_prev, self._k = [0.0] * self.problem.n_x, [0.0] * self.problem.n_u, 0

    def _action_space(self) -> spaces.Box:
        return spaces.Box(-np.inf, np.inf, shape=(self.problem.n_u,), dtype=np.float64)

    def _cost_expression(self, x: ca.SX, u: ca.SX, u_prev: ca.SX, s: ca.SX) -> ca.SX:
        """True stage cost of applying ``u`` at state ``x`` after the input ``u_prev``, on CasADi
        symbols; ``s`` is 1 from step 1 on and 0 at step 0 (where ``u_prev`` is no input).  It may
        read only ``self.params`` (the compiled step is shared by envs of equal params)."""
        raise NotImplementedError(f"{type(self).__name__} must define its true stage cost (_cost_expression)")

    def step_function(self) -> ca.Function:
        """One step as a CasADi SX function ``(x, u_prev, s, u) -> (x_next, cost)``.

        ``x_next`` is the spec's dynamics (P2-1), ``cost`` the true stage cost
        (:meth:`_cost_expression`), ``s = [k >= 1]``; the env steps with its Python kernel.
        """
        p = self.problem
        x, u, u_prev, s = ca.SX.sym("x", p.n_x), ca.SX.sym("u", p.n_u), ca.SX.sym("u_prev", p.n_u), ca.SX.sym("s")
        return ca.Function("env_step", [x, u_prev, s, u], [p.condensed.step(x, u), self._cost_expression(x, u, u_prev, s)],
                           ["x", "u_prev", "s", "u"], ["x_next", "cost"])

    def _casadi_kernel(self, *entries: float) -> tuple[float, ...]:
        """:meth:`step_function` evaluated by CasADi, in the kernel's calling convention."""
        n_x, n_u = self.problem.n_x, self.problem.n_u
        x_next, cost = self._step_function(entries[:n_x], entries[n_x: n_x + n_u], entries[n_x + n_u],
                                           entries[n_x + n_u + 1:])
        return (*np.asarray(x_next, dtype=float).ravel().tolist(), float(cost))

    def _obs(self) -> np.ndarray:
        parts = self._x + self._u_prev if self.problem.observe_previous_input else self._x
        return np.array(parts + [self._k / self.problem.horizon] if self.problem.observe_time else parts)

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        self._x = self.params.reset_state(options, self.np_random).tolist()
        self._u_prev, self._k = [0.0] * self.problem.n_u, 0
        return self._obs(), {}

    def step(self, action):
        u, clipped = checked_action(action, self._low, self._high, self._k, self.problem.horizon)
        entries = (*self._x, *self._u_prev, 1.0 if self._k else 0.0, *u)
        try:
            out = self._kernel(*entries)
        except (ArithmeticError, ValueError):   # where Python raises, IEEE arithmetic (CasADi) gives inf/NaN
            out = self._casadi_kernel(*entries)
        self._x, self._u_prev, self._k = list(out[:-1]), u, self._k + 1
        return self._obs(), -out[-1], False, self._k >= self.problem.horizon, {"action_clipped": clipped,
                                                                               "action": np.array(u)}
