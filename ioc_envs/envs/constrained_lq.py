"""``ioc_envs/ConstrainedLQ-v0``: the constrained double integrator of P2 §6.1.

The problem (P2-2) of paper P2 with the linear system (P2-18a) or the nonlinear system
(P2-18b), the input bound |u| <= 1 and a quadratic cost on states, inputs and input
increments over N + 1 = 11 inputs.  The expert solves (P2-2) exactly: a QP for the linear
system, an NLP (CasADi/IPOPT, Newton-polished) for the nonlinear one.

**Misspecified demonstrator** (``demonstrator="misspecified"``, DESIGN.md §4): a receding-horizon
(MPC) human with a short look-ahead.  At every step k it solves (P2-2) with the true cost,
dynamics and bound over only ``min(MPC_STEPS, N + 1 - k)`` inputs from :math:`(x_k, u_{k-1})`
(the increment cost couples the plan to the previous input; the end state of the window is
not penalised, as z_{N+1} in (P2-2)), applies the first input and re-plans.  P2 models a
demonstration as *one* optimal plan of the whole horizon plus noise (P2-2, P2-3); a closed
loop of short plans is in general optimal for no θ of the family, so the estimators meet
data outside their model class.  ``MPC_STEPS = 4`` (the human looks 3 states ahead): its
inputs deviate from the exact expert's by a median P2-19 distance of about 5 % (linear) /
3 % (nonlinear) on z(0) ~ N(0, I), and every input obeys |u| <= u_max.  Shorter look-aheads
diverge quickly (2 steps: 70 %), longer ones (6 steps: 0.1 %) hardly differ from the expert.

**Stage form.**  The increment term couples consecutive inputs, so the cost is not a sum of
stage costs of (z, v); it is one on the lifted state :math:`\\tilde z = (z_1, z_2, p, s)` with
the previous input :math:`p` and the indicator :math:`s` that an increment is penalised,

.. math::

    \\tilde z_0 = (z(0), 0, 0), \\qquad \\tilde z_{k+1} = (f(z_k, v_k), v_k, 1), \\qquad
    \\phi_s(\\tilde z, v) = \\big(z_1^2,\\; z_2^2,\\; s\\,(v - p)^2,\\; v^2\\big),

whose stage costs over k = 0..N sum exactly to :math:`\\theta^T\\phi` of P2 §6.1 (s = 0 drops
the increment at k = 0; z_{N+1} is not penalised, as there).  The spec declares it as its
``stage_form`` (:class:`~ioc_envs.core.problem.StageForm`), so stage-cost estimators
(shortest-path IOC and the finite-horizon methods of P1) fit this problem too.
"""

from __future__ import annotations

import dataclasses
import math
from typing import ClassVar

import casadi as ca
import numpy as np
from gymnasium import spaces

from ioc_envs.core.plan import Plan
from ioc_envs.core.problem import Normalization, ProblemSpec, StageForm
from ioc_envs.core.tail import tail_problem
from ioc_envs.envs.base import Demonstrator, EnvParams
from ioc_envs.envs.env_rules import StateEnv
from ioc_envs.errors import ConfigError
from ioc_envs.registration import NAMESPACE

__all__ = ["ConstrainedLQParams", "ConstrainedLQEnv", "RecedingHorizonDemonstrator", "MPC_STEPS"]

PARAM_NAMES = ("theta1", "theta2", "theta3", "theta4")
#: look-ahead (inputs per plan) of the misspecified receding-horizon demonstrator
MPC_STEPS = 4


def linear_dynamics(x, u):
    """(P2-18a): x(k+1) = [[1, 1], [0, 1]] x(k) + [0, 1]^T u(k)."""
    return ca.vertcat(x[0] + x[1], x[1] + u[0])


def nonlinear_dynamics(x, u):
    """(P2-18b): x(k+1) = [[1, 1 - u(k)^2], [0, 1]] x(k) + [0, 1]^T u(k)."""
    return ca.vertcat(x[0] + (1 - u[0] ** 2) * x[1], x[1] + u[0])


def features(X, U):
    """phi(V, Z) of P2 §6.1 for X = (z_0..z_{N+1}) and U = (v_0..v_N).

    phi = [sum_{k=0}^{N} z_{1,k}^2, sum_{k=0}^{N} z_{2,k}^2,
           sum_{k=0}^{N-1} (v_{k+1} - v_k)^2, sum_{k=0}^{N} v_k^2];  z_{N+1} is not penalised.
    """
    Z = X[:-1, :]
    return ca.vertcat(ca.sumsqr(Z[:, 0]), ca.sumsqr(Z[:, 1]), ca.sumsqr(ca.diff(U[:, 0])), ca.sumsqr(U[:, 0]))


def lifted_dynamics(dynamics):
    """Dynamics of the lifted state (z1, z2, p, s): (f(z, v), v, 1) (module docstring)."""
    def step(x, u):
        return ca.vertcat(dynamics(x[:2], u), u[0], 1.0)
    return step


def lifted_stage_features(x, u):
    """Stage features on the lifted state: (z1^2, z2^2, s (v - p)^2, v^2)."""
    return ca.vertcat(x[0] ** 2, x[1] ** 2, x[3] * (u[0] - x[2]) ** 2, u[0] ** 2)


def lift(states, inputs):
    """Lifted states (z, p, s) of a trajectory from step 0: p_k = v_{k-1} (p_0 = 0), s_k = [k >= 1]."""
    u = np.asarray(inputs, dtype=float).reshape(-1)
    steps = np.arange(len(states))
    return np.column_stack([states, np.r_[0.0, u], (steps >= 1).astype(float)])


def lift_initial(x0):
    """The lifted initial state (z(0), p = 0, s = 0)."""
    return np.r_[np.asarray(x0, dtype=float).reshape(2), 0.0, 0.0]


def stage_cost(theta, x, u, u_prev, first):
    """True stage cost of step k (vectorised over leading axes); sums to theta^T phi.

    ``theta1 x1^2 + theta2 x2^2 + theta3 (u - u_prev)^2 [k >= 1] + theta4 u^2``.
    """
    x, u, u_prev = np.asarray(x), np.asarray(u), np.asarray(u_prev)
    du = np.where(first, 0.0, u - u_prev)
    return theta[0] * x[..., 0] ** 2 + theta[1] * x[..., 1] ** 2 + theta[2] * du ** 2 + theta[3] * u ** 2


@dataclasses.dataclass(frozen=True)
class ConstrainedLQParams(EnvParams):
    """Parameters of ``ConstrainedLQ-v0`` (defaults: P2 §6.1).

    Parameters
    ----------
    system : {"linear", "nonlinear"}
        (P2-18a) or (P2-18b).
    theta : tuple of 4 floats
        True cost weights (ground truth), :math:`\\theta_t = (1, 1, 1, 1)`.
    horizon : int
        N; the plan has N + 1 inputs and N + 2 states.
    u_max : float
        Input bound |u| <= u_max.
    """

    env_id: ClassVar[str] = f"{NAMESPACE}/ConstrainedLQ-v0"
    truth_fields: ClassVar[tuple[str, ...]] = ("theta",)
    system: str = "linear"
    theta: tuple[float, ...] = (1.0, 1.0, 1.0, 1.0)
    horizon: int = 10
    u_max: float = 1.0

    def __post_init__(self):
        if self.system not in ("linear", "nonlinear"):
            raise ConfigError(f"system must be 'linear' or 'nonlinear', got {self.system!r}")
        try:
            theta = tuple(float(t) for t in self.theta)
        except (TypeError, ValueError):
            raise ConfigError(f"theta must be 4 numbers, got {self.theta!r}") from None
        if len(theta) != 4 or not all(math.isfinite(t) and t >= 0 for t in theta) or theta[3] <= 0:
            raise ConfigError(f"theta must be 4 finite non-negative numbers with theta4 > 0, got {theta}")
        object.__setattr__(self, "theta", theta)
        if not isinstance(self.horizon, (int, np.integer)) or isinstance(self.horizon, bool) or self.horizon < 1:
            raise ConfigError(f"horizon must be a positive integer, got {self.horizon!r}")
        if not (isinstance(self.u_max, (int, float)) and math.isfinite(self.u_max) and self.u_max > 0):
            raise ConfigError(f"u_max must be a positive number, got {self.u_max!r}")

    def build_spec(self) -> ProblemSpec:
        dynamics = linear_dynamics if self.system == "linear" else nonlinear_dynamics
        return ProblemSpec(
            name=f"{self.env_id}[system={self.system}, N={self.horizon}, u_max={self.u_max:g}]",
            n_x=2, n_u=1, horizon=self.horizon + 1, dt=1.0,
            dynamics=dynamics, features=features, param_names=PARAM_NAMES,
            normalization=Normalization.fix("theta4"), param_lower=(0.0, 0.0, 0.0, 0.0),
            input_bounds=([-self.u_max], [self.u_max]),
            stage_form=StageForm(n_x=4, dynamics=lifted_dynamics(dynamics), stage_features=lifted_stage_features,
                                 lift=lift, lift_initial=lift_initial),
            observe_previous_input=True, observe_time=True,
            description=f"P2 §6.1 double integrator ({self.system}), |u| <= {self.u_max:g}, "
                        f"N = {self.horizon}",
            env_id=self.env_id, env_kwargs=self.family_kwargs())

    def truth(self) -> dict[str, np.ndarray]:
        return {"theta": np.array(self.theta)}

    def sample_initial_state(self, rng: np.random.Generator) -> np.ndarray:
        """z(0) ~ N(0, I) (P2 §6.1)."""
        return rng.standard_normal(2)

    def stage_costs(self, states: np.ndarray, inputs: np.ndarray) -> np.ndarray:
        u = inputs[:, 0]
        first = np.arange(len(u)) == 0
        return stage_cost(self.theta, states[:-1], u, np.roll(u, 1), first)

    def misspecified_demonstrator(self) -> RecedingHorizonDemonstrator:
        """The short-look-ahead MPC human of the module docstring."""
        return RecedingHorizonDemonstrator(self, MPC_STEPS)


class RecedingHorizonDemonstrator(Demonstrator):
    """Receding-horizon demonstrator: plans ``steps`` inputs of (P2-2), applies the first, re-plans.

    Parameters
    ----------
    params : ConstrainedLQParams
        The env (true cost, dynamics, bound).
    steps : int
        Look-ahead, at least 2 (one input sees no penalised state); the windows shrink to the
        task's end.
    """

    def __init__(self, params: ConstrainedLQParams, steps: int):
        if not isinstance(steps, (int, np.integer)) or isinstance(steps, bool) or steps < 2:
            raise ConfigError(f"the look-ahead must be an integer >= 2, got {steps!r}")
        self.params, self.steps = params, int(steps)

    def _window(self, k: int) -> ProblemSpec:
        """(P2-2) over the next ``min(steps, T - k)`` inputs; from k >= 1 on the state (x_k, u_{k-1})."""
        p, T = self.params, self.params.spec().horizon
        h = min(self.steps, T - k)
        if k == 0:   # N = h - 1 gives h inputs
            return dataclasses.replace(p, horizon=h - 1).spec()
        return tail_problem(dataclasses.replace(p, horizon=h).spec(), 1)   # h + 1 inputs, the first fixed

    def record(self, x0) -> Plan:
        """The closed loop from ``x0`` (multipliers are not recorded)."""
        problem, theta = self.params.spec(), np.array(self.params.theta)
        x, u_prev = np.asarray(x0, dtype=float).reshape(problem.n_x), np.zeros(problem.n_u)
        states, inputs, status = [x], [], "optimal"
        for k in range(problem.horizon):
            plan = self._window(k).ocp.solve(theta, x if k == 0 else np.r_[x, u_prev])
            status = plan.status if plan.status != "optimal" else status
            u_prev = plan.inputs[0]
            x = problem.step(x, u_prev)
            inputs.append(u_prev)
            states.append(x)
        states, inputs = np.array(states), np.array(inputs)
        cost = float(self.params.stage_costs(states, inputs).sum())
        return Plan(inputs, states, np.zeros(0), cost, status, "mpc")


class ConstrainedLQEnv(StateEnv):
    """Constrained double integrator of P2 §6.1 as a finite-horizon Gymnasium task.

    ## Description

    The linear system (P2-18a) ``x+ = [[1, 1], [0, 1]] x + [0, 1]' u`` or the nonlinear system
    (P2-18b) ``x+ = [[1, 1 - u^2], [0, 1]] x + [0, 1]' u`` is driven to the origin over
    N + 1 = 11 steps under the bound ``|u| <= 1``.  The cost weights are the ground truth of
    the inverse problem: ``cost = sum_k theta1 x1^2 + theta2 x2^2 + theta3 (u_k - u_{k-1})^2 +
    theta4 u_k^2`` (the increment term from k = 1).  Source: paper P2, §6.1.
    Demonstrations come from the exact expert or, with ``demonstrator="misspecified"``, from a
    4-step receding-horizon human outside the estimators' model class (module docstring).

    ## Action Space

    ``Box(-u_max, u_max, (1,), float64)``: the input u(k).  Out-of-range actions are clipped
    to the bounds (``info["action_clipped"]`` says so, ``info["action"]`` is the applied input);
    NaN or inf actions raise ``DataError``.

    ## Observation Space

    ``Box(-inf, inf, (4,), float64)``, which makes the task Markov:

    | Num | Observation                     | Min  | Max |
    |-----|---------------------------------|------|-----|
    | 0   | position x1(k)                  | -Inf | Inf |
    | 1   | velocity x2(k)                  | -Inf | Inf |
    | 2   | previous input u(k-1) (0 at k=0)| -Inf | Inf |
    | 3   | elapsed fraction k / (N + 1)    | 0    | 1   |

    ``ioc_envs.spec(...).states(traj)`` / ``.inputs(traj)`` map trajectories back.

    ## Rewards

    Minus the true stage cost of the step (see Description), so the return is minus the
    objective of (P2-2).  The final state z_{N+1} is not penalised.

    ## Starting State

    ``x(0) ~ N(0, I)``; pass ``options={"initial_state": x0}`` to ``reset`` to fix it.

    ## Episode End

    Truncated after N + 1 steps; never terminated.

    ## Arguments

    ``gym.make("ioc_envs/ConstrainedLQ-v0", system="linear", theta=(1, 1, 1, 1), horizon=10,
    u_max=1.0)`` — see :class:`ConstrainedLQParams`.

    ## Version History

    * v0: initial version.
    """

    params_class = ConstrainedLQParams

    def _action_space(self) -> spaces.Box:
        u_max = self.params.u_max
        return spaces.Box(-u_max, u_max, shape=(1,), dtype=np.float64)

    def _cost_expression(self, x, u, u_prev, s):
        """The stage cost of the Description: theta^T phi_s on the lifted state (x, u_prev, s) of
        the module docstring (the increment term from k = 1)."""
        return ca.dot(ca.DM(self.params.theta), lifted_stage_features(ca.vertcat(x, u_prev, s), u))
