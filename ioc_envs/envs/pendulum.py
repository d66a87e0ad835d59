"""``ioc_envs/Pendulum-v0``: the torque-limited pendulum of P1 §3.

The discrete-time pendulum of P1 §3 (Euler forward, :math:`T_s = 0.01` s)

.. math::

    x_1(k+1) = x_1(k) + T_s x_2(k), \\qquad
    x_2(k+1) = x_2(k) - T_s \\frac{g}{l}\\sin x_1(k) + \\frac{T_s}{m l^2} u(k)

with the angle :math:`x_1 = \\theta`, the angular velocity :math:`x_2` and the torque
:math:`|u| \\le \\bar u = 5` Nm, driven by the infinite-horizon optimal controller (P1-2) with
stage cost

.. math::

    l(x, u; Q, r) = x^T Q x + r|u| + u^2
        = \\theta^T \\big(x_1^2,\\; 2x_1x_2,\\; x_2^2,\\; |u|,\\; u^2\\big) ,
    \\qquad \\theta = (Q_{11}, Q_{12}, Q_{22}, r, R),

normalised by the weight R = 1 of :math:`u^2`, with :math:`Q \\succeq 0` and :math:`r \\ge 0`.
The thesis' examples are :math:`Q = I, r = 0` (Figure P1-1) and :math:`Q = 10 I, r = 1`
(Figure P1-2, the default).  The initial state (1.65, 0) makes the second example saturate
the upper bound from 0.16 s to 0.96 s, as in P1 §3.2, and never the lower one.

The torque bound is the constraint the IOC methods of P1 learn, so by default the spec handed
to estimators does *not* contain it (``known_constraints=False``); the expert always obeys it.
The expert solves (P1-2) by an :class:`~ioc_envs.core.infinite_horizon.InfiniteHorizonSpec`: windows of
``horizon + tail`` steps with a 60 s tail (see :mod:`ioc_envs.core.shooting`), exact to round-off.
Demonstrations record ``demo_seconds`` of the expert's trajectory (default: one episode of
``horizon`` steps; the P1 figures record 5 s and 100 s) and can be cut into
segments with :func:`ioc_envs.segments.segments`.

**Misspecified demonstrator** (``demonstrator="misspecified"``, DESIGN.md §4): a
minimum-torque-change human (Uno, Kawato & Suzuki 1989, a classic model of human arm
movements).  Its true cost adds :math:`w(u_k - u_{k-1})^2` to the env's stage cost, with
:math:`u_{-1} = 0` (it starts from rest), and it solves that infinite-horizon problem (P1-2)
exactly — same dynamics, same torque bound — on the state :math:`(x_k, u_{k-1})`.  The term
couples consecutive inputs, which no stage cost :math:`l(x_k, u_k)` of the family can express,
so the segments are shortest paths (P1-3) of no member of it and the estimators of P1 meet
data outside their model class (P1 Remark 1: the inverse problem follows the hypothesis).
``TORQUE_CHANGE_WEIGHT`` :math:`w = 10` per step smooths the onset and the release of the
torque: its inputs deviate from the exact expert's by a median P2-19 distance of about 3 %
(2.5 % from the default start, where it saturates the upper bound from 0.18 s to 0.93 s
instead of 0.16 s to 0.96 s), so the constraint remains identifiable.  (A plant
mismatch — planning on the Euler model, acting on an RK4 plant — is not used: the recorded
states would not follow the spec's dynamics, which every estimator checks.)
"""

from __future__ import annotations

import dataclasses
import functools
import math
from typing import ClassVar

import casadi as ca
import numpy as np
import scipy.linalg
from gymnasium import spaces

from ioc_envs.core.constraints import LinearConstraint, input_bounds
from ioc_envs.core.infinite_horizon import InfiniteHorizonSpec
from ioc_envs.core.plan import Plan
from ioc_envs.core.problem import Normalization
from ioc_envs.core.shooting import rows_per_stage, total_features
from ioc_envs.core.stages import stage_functions
from ioc_envs.envs.base import Demonstrator, EnvParams, Expert
from ioc_envs.envs.env_rules import StateEnv
from ioc_envs.errors import ConfigError, DataError
from ioc_envs.registration import NAMESPACE

__all__ = ["PendulumParams", "PendulumEnv", "PendulumExpert", "TorqueChangeDemonstrator", "PARAM_NAMES", "SMALL_STATE",
           "TORQUE_CHANGE_WEIGHT", "local_lqr_gain", "stage_features"]

PARAM_NAMES = ("Q11", "Q12", "Q22", "r", "R")
PSD_BLOCKS = (("Q", (("Q11", "Q12"), ("Q12", "Q22"))),)
#: weight w of the misspecified demonstrator's torque-change cost w (u_k - u_{k-1})^2
TORQUE_CHANGE_WEIGHT = 10.0


def stage_features(x, u):
    """:math:`(x_1^2, 2x_1x_2, x_2^2, |u|, u^2)`, so that :math:`\\theta^T\\phi = x^TQx + r|u| + Ru^2`."""
    return ca.vertcat(x[0] ** 2, 2 * x[0] * x[1], x[1] ** 2, ca.fabs(u[0]), u[0] ** 2)


def stage_cost(Q: np.ndarray, r: float, states: np.ndarray, inputs: np.ndarray) -> np.ndarray:
    """True stage costs :math:`x^TQx + r|u| + u^2` (vectorised over the leading axis)."""
    x, u = np.atleast_2d(states), np.asarray(inputs, dtype=float).reshape(len(np.atleast_2d(states)), -1)[:, 0]
    return np.einsum("ka,ab,kb->k", x, Q, x) + r * np.abs(u) + u ** 2


def _dynamics(kw: dict):
    """The Euler step of the module docstring (on the first two entries of the state)."""
    dt, g, length, mass = kw["dt"], kw["g"], kw["length"], kw["mass"]

    def dynamics(x, u):
        return ca.vertcat(x[0] + dt * x[1], x[1] - dt * g / length * ca.sin(x[0]) + dt / (mass * length ** 2) * u[0])

    return dynamics


def _tail(kw: dict) -> int:
    return max(1, int(round(kw["tail_seconds"] / kw["dt"])))


@functools.lru_cache(maxsize=16)
def _torque_change_spec(family: tuple, u_max: float, name: str) -> InfiniteHorizonSpec:
    """(P1-2) of the misspecified demonstrator on the state (x, u_prev): the stage cost plus
    w (u - u_prev)^2, parameters ``PARAM_NAMES + ("W",)``."""
    kw = dict(family)
    euler = _dynamics(kw)

    def dynamics(z, u):
        return ca.vertcat(euler(z, u), u[0])

    def features(z, u):
        return ca.vertcat(stage_features(z[:2], u), (u[0] - z[2]) ** 2)

    return InfiniteHorizonSpec(
        name=f"{name}[torque change]", n_x=3, n_u=1, horizon=kw["horizon"], tail=_tail(kw), dt=kw["dt"],
        dynamics=dynamics, stage_features=features, param_names=PARAM_NAMES + ("W",),
        normalization=Normalization.fix("R"), input_bounds=([-u_max], [u_max]),
        description="P1 §3 pendulum, minimum-torque-change demonstrator")


def local_lqr_gain(problem: InfiniteHorizonSpec, theta: np.ndarray) -> np.ndarray | None:
    """Gain K of the infinite-horizon optimum :math:`u = Kx` near the rest state x = 0, or None.

    Without weight on :math:`|u|` the stage cost is smooth at the origin, and (P1-2) near it
    is the LQ problem of the linearisation: :math:`A = \\partial f/\\partial x`,
    :math:`B = \\partial f/\\partial u` and the stage cost's Hessian
    :math:`\\begin{bmatrix}2Q & 2S\\\\ 2S^T & 2R\\end{bmatrix}` at (0, 0) (exact derivatives by CasADi;
    S couples the torque-change state of the misspecified demonstrator), solved by the discrete
    algebraic Riccati equation.  With :math:`r > 0` the optimum has a dead zone at the origin
    and no linear law: None.
    """
    if np.any(stage_functions(problem).split.D.T @ theta != 0):
        return None
    n, m = problem.n_x, problem.n_u
    x, u = ca.SX.sym("x", n), ca.SX.sym("u", m)
    z = ca.vertcat(x, u)
    f = problem.dynamics(x, u)
    cost = ca.dot(ca.DM(theta), problem.stage_features(x, u))
    derivatives = ca.Function("lq", [z], [ca.jacobian(f, x), ca.jacobian(f, u), ca.hessian(cost, z)[0]])
    A, B, H = (np.array(v, dtype=float) for v in derivatives(np.zeros(n + m)))
    Q, R, S = H[:n, :n] / 2, H[n:, n:] / 2, H[:n, n:] / 2
    P = scipy.linalg.solve_discrete_are(A, B, Q, R, s=S)
    return -np.linalg.solve(R + B.T @ P @ B, B.T @ P @ A + S.T)


#: the expert switches to the local LQ law once every state component is below this size
#: (``local_lqr_gain``): there sin x = x to a relative 1.7e-11, and the window solves, whose
#: errors are absolute (round-off of the O(1) start), are still accurate to about 1e-10
SMALL_STATE = 1e-5


class PendulumExpert(Expert):
    """Infinite-horizon expert: plans ``horizon`` steps, records ``record_steps`` steps.

    The infinite-horizon optimal controller is time-invariant, so :meth:`act` at any state is
    the first input of the infinite-horizon plan from that state.

    Long records are stitched from 100 s windows (each solved with the 60 s tail).  Without
    weight on :math:`|u|` (e.g. Figure P1-1, Q = I, r = 0) the optimal state decays
    exponentially for ever, while the windows' solver works to absolute tolerances: from a
    state of 1e-12 (reached after 50 s) its inputs are noise (1e-20, then 1e-136), and the
    Euler pendulum, which the forward step makes unstable without control, drifts off to
    :math:`|x| \\approx 3\\cdot10^3` at 1000 s.  So once the state is below :data:`SMALL_STATE`
    the expert follows the exact local law :math:`u = Kx` of :func:`local_lqr_gain` through the
    Euler dynamics, optimal to round-off relative to the state, for any ``demo_seconds``.
    """

    def __init__(self, problem: InfiniteHorizonSpec, theta: np.ndarray, record_steps: int):
        super().__init__(problem, theta)
        self.record_steps = record_steps
        self._gain = local_lqr_gain(problem, self._theta)

    def record(self, x0) -> Plan:
        """The first ``record_steps`` steps of the infinite-horizon trajectory from ``x0``."""
        if self.record_steps == self.problem.horizon:
            return self.plan(x0)
        chunk = min(self.record_steps, 10_000)   # long records are stitched from 100 s windows
        if self._gain is None:
            return self.problem.ocp.trajectory(self._theta, x0, self.record_steps, chunk=chunk)
        pieces, x, done = [], np.asarray(x0, dtype=float).reshape(-1), 0
        while done < self.record_steps:
            small = np.abs(x).max() <= SMALL_STATE
            steps = self.record_steps - done if small else min(chunk, self.record_steps - done)
            plan = self._local_law(x, steps) if small else self.problem.ocp.trajectory(self._theta, x, steps,
                                                                                        chunk=steps)
            reached = np.flatnonzero(np.abs(plan.states[1:]).max(axis=1) <= SMALL_STATE)
            keep = steps if small or not len(reached) else int(reached[0]) + 1
            pieces.append(plan if keep == steps else _first_steps(self.problem, plan, keep))
            done, x = done + keep, plan.states[keep]
        return _stitched(self.problem, self._theta, pieces)

    def act(self, obs) -> np.ndarray:
        """The optimal input (1,) at the observation (= state) ``obs``, at any time."""
        x = np.asarray(obs, dtype=float).reshape(-1)
        if x.shape != (self.problem.n_x,) or not np.isfinite(x).all():
            raise DataError(f"{self.problem.name}: an observation is {self.problem.n_x} finite numbers, got {obs!r}")
        return self.plan(x).inputs[0]

    def _local_law(self, x0: np.ndarray, steps: int) -> Plan:
        """``steps`` steps of u = Kx through the exact dynamics from ``x0`` (one CasADi mapaccum)."""
        n = self.problem.n_x
        x = ca.SX.sym("x", n)
        closed = ca.Function("closed_loop", [x], [self.problem.dynamics(x, ca.DM(self._gain) @ x)])
        states = np.vstack([x0, np.array(closed.mapaccum(steps)(x0), dtype=float).T])
        inputs = states[:-1] @ self._gain.T
        rows = rows_per_stage(self.problem)
        return Plan(inputs, states, np.zeros(steps * rows), float(self._theta @ total_features(
            self.problem, states, inputs)), "optimal", "local-lqr")


def _first_steps(problem: InfiniteHorizonSpec, plan: Plan, k: int) -> Plan:
    rows = rows_per_stage(problem)
    return Plan(plan.inputs[:k], plan.states[: k + 1], plan.multipliers[: k * rows], plan.cost, plan.status,
                plan.backend)


def _stitched(problem: InfiniteHorizonSpec, theta: np.ndarray, pieces: list[Plan]) -> Plan:
    """One plan of consecutive pieces (each starts where the previous one ends)."""
    inputs = np.vstack([p.inputs for p in pieces])
    states = np.vstack([pieces[0].states[:1]] + [p.states[1:] for p in pieces])
    status = next((p.status for p in pieces if p.status != "optimal"), "optimal")
    backend = "+".join(dict.fromkeys(p.backend for p in pieces))
    return Plan(inputs, states, np.concatenate([p.multipliers for p in pieces]),
                float(theta @ total_features(problem, states, inputs)), status, backend)


class TorqueChangeDemonstrator(Demonstrator):
    """The minimum-torque-change demonstrator of the module docstring.

    Parameters
    ----------
    params : PendulumParams
        The env (true cost, dynamics, bound, recorded length).
    """

    def __init__(self, params: PendulumParams):
        self.params = params
        spec = _torque_change_spec(tuple(sorted(params.family_kwargs().items())), float(params.u_max),
                                   params.true_spec().name)
        theta = np.r_[params.true_theta(), TORQUE_CHANGE_WEIGHT]
        #: the exact expert of its own problem on the state (x, u_prev)
        self.expert = PendulumExpert(spec, theta, params.record_steps())

    def record(self, x0) -> Plan:
        """Its recorded trajectory from ``x0`` at rest (u_{-1} = 0), states without u_prev; its cost is
        the env's true cost."""
        plan = self.expert.record(np.r_[np.asarray(x0, dtype=float).reshape(2), 0.0])
        states = plan.states[:, :2]
        return Plan(plan.inputs, states, plan.multipliers, float(self.params.stage_costs(states, plan.inputs).sum()),
                    plan.status, plan.backend)


@dataclasses.dataclass(frozen=True)
class PendulumParams(EnvParams):
    """Parameters of ``Pendulum-v0`` (defaults: P1 §3, second example).

    Parameters
    ----------
    Q : 2x2 nested tuple
        True state weight (ground truth), symmetric positive semidefinite; default 10 I.
    r : float
        True weight of :math:`|u|` (ground truth), default 1.
    u_max : float
        Torque bound :math:`\\bar u` (Nm), default 5; a true constraint of the expert.
    initial_state : pair of float
        Nominal :math:`(\\theta, \\dot\\theta)(0)`, default (1.65, 0).
    initial_spread : float
        Half-width of a uniform perturbation of each initial-state component (0: fixed start).
    horizon : int
        Steps of an episode and of a plan window (default 200, i.e. 2 s).
    demo_seconds : float, optional
        Length of a recorded demonstration (default None: ``horizon`` steps, as the plan).
    tail_seconds : float
        Tail that approximates the infinite horizon (default 60 s).
    known_constraints : bool
        Whether the spec given to estimators contains the torque bound (default False: the
        bound is to be learned, P1 §3).
    dt, g, length, mass : float
        :math:`T_s = 0.01` s, :math:`g = 9.81`, :math:`l = 1`, :math:`m = 1`.
    """

    env_id: ClassVar[str] = f"{NAMESPACE}/Pendulum-v0"
    #: the objective and the constraint to be learned
    truth_fields: ClassVar[tuple[str, ...]] = ("Q", "r", "u_max")
    Q: tuple[tuple[float, float], tuple[float, float]] = ((10.0, 0.0), (0.0, 10.0))
    r: float = 1.0
    u_max: float = 5.0
    initial_state: tuple[float, float] = (1.65, 0.0)
    initial_spread: float = 0.0
    horizon: int = 200
    demo_seconds: float | None = None
    tail_seconds: float = 60.0
    known_constraints: bool = False
    dt: float = 0.01
    g: float = 9.81
    length: float = 1.0
    mass: float = 1.0

    def __post_init__(self):
        try:
            Q = np.asarray(self.Q, dtype=float)
            x0 = np.asarray(self.initial_state, dtype=float).reshape(-1)
        except (TypeError, ValueError):
            raise ConfigError(f"Q must be a 2x2 matrix and initial_state 2 numbers, got {self.Q!r}, "
                              f"{self.initial_state!r}") from None
        if Q.shape != (2, 2) or not np.isfinite(Q).all() or not np.allclose(Q, Q.T):
            raise ConfigError(f"Q must be a finite symmetric 2x2 matrix, got {self.Q!r}")
        if np.linalg.eigvalsh(Q).min() < -1e-12:
            raise ConfigError(f"Q must be positive semidefinite, got eigenvalues {np.linalg.eigvalsh(Q)}")
        if x0.shape != (2,) or not np.isfinite(x0).all():
            raise ConfigError(f"initial_state must be 2 finite numbers, got {self.initial_state!r}")
        object.__setattr__(self, "Q", tuple(tuple(float(v) for v in row) for row in Q))
        object.__setattr__(self, "initial_state", tuple(float(v) for v in x0))
        for key in ("r", "initial_spread"):
            if not (_is_number(getattr(self, key)) and getattr(self, key) >= 0):
                raise ConfigError(f"{key} must be a finite non-negative number, got {getattr(self, key)!r}")
        positive = ("u_max", "tail_seconds", "dt", "g", "length", "mass")
        for key in positive + ("demo_seconds",) * (self.demo_seconds is not None):
            if not (_is_number(getattr(self, key)) and getattr(self, key) > 0):
                raise ConfigError(f"{key} must be a finite positive number, got {getattr(self, key)!r}")
        if not isinstance(self.horizon, (int, np.integer)) or isinstance(self.horizon, bool) or self.horizon < 1:
            raise ConfigError(f"horizon must be a positive integer, got {self.horizon!r}")
        if not isinstance(self.known_constraints, bool):
            raise ConfigError(f"known_constraints must be True or False, got {self.known_constraints!r}")

    # ------------------------------------------------------------------ specs
    def family_kwargs(self) -> dict:
        """The keywords without the ground truth; the torque bound is one of them when the spec
        states it (``known_constraints``)."""
        kw = super().family_kwargs()
        return {**kw, "u_max": self.u_max} if self.known_constraints else kw

    def build_spec(self) -> InfiniteHorizonSpec:
        """The family handed to estimators (shared by every choice of the truth Q, r, u_max unless
        the bound is known)."""
        kw = self.family_kwargs()
        bounds = (-float(self.u_max), float(self.u_max)) if self.known_constraints else None
        # the name says what makes data of one problem data of another: dynamics, window, tail
        name = (f"{self.env_id}[dt={self.dt:g}, g={self.g:g}, l={self.length:g}, m={self.mass:g}, T={self.horizon}, "
                f"tail={self.tail_seconds:g} s" + ("" if bounds is None else f", u_max={self.u_max:g}") + "]")
        return InfiniteHorizonSpec(
            name=name, n_x=2, n_u=1, horizon=kw["horizon"], tail=_tail(kw), dt=kw["dt"],
            dynamics=_dynamics(kw), stage_features=stage_features, param_names=PARAM_NAMES,
            normalization=Normalization.fix("R"), param_lower=(0.0, -math.inf, 0.0, 0.0, 0.0),
            psd_blocks=PSD_BLOCKS, input_bounds=None if bounds is None else ([bounds[0]], [bounds[1]]),
            env_id=self.env_id, env_kwargs=kw,
            description=f"P1 §3 pendulum, Ts = {kw['dt']:g} s, stage cost x'Qx + r|u| + u^2"
                        + ("" if bounds is None else f", |u| <= {bounds[1]:g} known"))

    def true_spec(self) -> InfiniteHorizonSpec:
        """The spec with the true torque bound, solved by the expert (the known-constraints spec)."""
        return dataclasses.replace(self, known_constraints=True).spec()

    def truth(self) -> dict[str, np.ndarray]:
        """True theta, Q and r (the true constraints: :meth:`constraints_to_identify`)."""
        Q = np.array(self.Q)
        return {"theta": np.array([Q[0, 0], Q[0, 1], Q[1, 1], self.r, 1.0]), "Q": Q, "r": np.array(self.r)}

    def record_steps(self) -> int:
        """Steps of a recorded demonstration (``demo_seconds``, default one episode)."""
        return self.horizon if self.demo_seconds is None else max(1, int(round(self.demo_seconds / self.dt)))

    def expert(self) -> PendulumExpert:
        return PendulumExpert(self.true_spec(), self.true_theta(), self.record_steps())

    def cost_to_go(self, x) -> float:
        """:math:`V^*(x)` of (P1-2): the optimal cost of the ``horizon + tail``-step problem from
        ``x`` with the true weights and torque bound (the expert's own solver; the tail is long
        enough for the pendulum to have come to rest)."""
        spec = self.true_spec()
        return float(spec.ocp.solver(spec.horizon + spec.tail).solve(self.true_theta(), x).cost)

    def misspecified_demonstrator(self) -> TorqueChangeDemonstrator:
        """The minimum-torque-change human of the module docstring."""
        return TorqueChangeDemonstrator(self)

    def constraints_to_identify(self) -> tuple[LinearConstraint, ...]:
        """The torque bounds |u| <= u_max (P1-13), unless the spec states them (``known_constraints``)."""
        return () if self.known_constraints else input_bounds(2, 1, -self.u_max, self.u_max)

    def _demonstration(self, problem, source, rng, sigma_u, sigma_x0):
        """Noise-free demonstrations record the demonstrator's own states.

        The noise model (P2-3) replays the recorded inputs open loop from x(0); the Euler
        pendulum is unstable without control (each step amplifies an oscillation by
        :math:`\\sqrt{1 + T_s^2 g/l}`), so over 1000 s a replay amplifies round-off by about
        1e21 and drifts to :math:`|x| \\approx 3\\cdot10^3` from the exact states.  Without noise the
        replay is the demonstrator's trajectory itself; the noise draws are made all the same
        (stable random streams across noise levels).
        """
        if sigma_u or sigma_x0:
            return super()._demonstration(problem, source, rng, sigma_u, sigma_x0)
        plan = source.record(self.sample_initial_state(rng))
        rng.standard_normal(problem.n_x)
        rng.standard_normal(plan.inputs.shape)
        return plan.states, plan.inputs

    def sample_initial_state(self, rng: np.random.Generator) -> np.ndarray:
        """``initial_state + initial_spread * U(-1, 1)^2`` (always two draws, for stable streams)."""
        return np.array(self.initial_state) + self.initial_spread * rng.uniform(-1.0, 1.0, 2)

    def stage_costs(self, states: np.ndarray, inputs: np.ndarray) -> np.ndarray:
        return stage_cost(np.array(self.Q), self.r, states[: len(inputs)], inputs)


def _is_number(value) -> bool:
    return isinstance(value, (int, float, np.integer, np.floating)) and not isinstance(value, bool) \
        and math.isfinite(value)


class PendulumEnv(StateEnv):
    """Torque-limited pendulum of P1 §3 with the cost of its infinite-horizon controller.

    ## Description

    A pendulum of length :math:`l = 1` m and mass :math:`m = 1` kg, Euler-discretised with
    :math:`T_s = 0.01` s: ``theta+ = theta + Ts omega``, ``omega+ = omega - Ts g/l sin(theta) +
    Ts/(m l^2) u``, with ``theta = 0`` hanging down.  The task is to bring it to rest at the
    bottom with the cost ``x'Qx + r|u| + u^2`` per step under the torque limit ``|u| <= 5`` Nm;
    ``Q`` and ``r`` are the ground truth of the inverse problem (default ``Q = 10 I``, ``r = 1``).
    Source: paper P1, §3 (Figures P1-1 and P1-2).  With ``demonstrator="misspecified"``
    demonstrations come from a minimum-torque-change human (cost plus ``10 (u_k - u_{k-1})^2``,
    outside the stage-cost family; module docstring).

    ## Action Space

    ``Box(-u_max, u_max, (1,), float64)``: the torque u(k) in Nm.  Out-of-range actions are
    clipped to the bound (``info["action_clipped"]`` says so, ``info["action"]`` is the applied
    torque); NaN or inf actions raise ``DataError``.

    ## Observation Space

    ``Box(-inf, inf, (2,), float64)``:

    | Num | Observation                 | Min  | Max |
    |-----|-----------------------------|------|-----|
    | 0   | angle theta(k) (rad)        | -Inf | Inf |
    | 1   | angular velocity (rad/s)    | -Inf | Inf |

    The angle is not wrapped (the Euler model is not periodic in a cost sense).

    ## Rewards

    Minus the true stage cost ``x'Qx + r|u| + u^2`` of the step (with the clipped action).

    ## Starting State

    ``initial_state`` (default ``(1.65, 0)``) plus ``initial_spread * U(-1, 1)`` per component
    (default spread 0); pass ``options={"initial_state": x0}`` to ``reset`` to fix it.

    ## Episode End

    Truncated after ``horizon`` steps (default 200, i.e. 2 s); never terminated.  The expert
    optimises the infinite-horizon problem (P1-2), so its plan over an episode is the start of
    an infinite-horizon trajectory, not a finite-horizon optimum.

    ## Arguments

    ``gym.make("ioc_envs/Pendulum-v0", Q=((10, 0), (0, 10)), r=1.0, u_max=5.0,
    initial_state=(1.65, 0.0), initial_spread=0.0, horizon=200, demo_seconds=None,
    tail_seconds=60.0, known_constraints=False)`` — see :class:`PendulumParams`.

    ## Version History

    * v0: initial version.
    """

    params_class = PendulumParams

    def _action_space(self) -> spaces.Box:
        u_max = self.params.u_max          # the env's bound; not in the spec (it is to be learned)
        return spaces.Box(-u_max, u_max, shape=(1,), dtype=np.float64)

    def _cost_expression(self, x, u, u_prev, s):
        """The true stage cost x'Qx + r|u| + u^2 (:func:`stage_cost`)."""
        return ca.bilin(ca.DM(self.params.Q), x, x) + self.params.r * ca.fabs(u[0]) + u[0] ** 2
