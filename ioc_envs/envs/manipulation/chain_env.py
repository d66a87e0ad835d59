"""``ioc_envs/ManipulationChain-v0``: a human arm manipulating a passive kinematic object (P1 §4).

The system of P1 §4.1 (:mod:`.dynamics`): state :math:`x = (x_h, x_o) \\in \\mathbb{R}^8` — three
shoulder Euler angles and the elbow flexion, then the four object joints — and input
:math:`u = \\dot x_h \\in \\mathbb{R}^4`, the arm's joint velocities, with the dynamics (P1-16) at
:math:`T_s = 0.0185` s.  Task: bring object joints 1 and 2 to the target angles :math:`y_s`
with the stage cost (P1 §4.2)

.. math::

    l(x, u) = (Sx - y_s)^T Q (Sx - y_s) + u^T R u, \\qquad S = [0_{2\\times4}\\; I_2\\; 0_{2\\times2}],

:math:`Q \\in \\mathbb{R}^{2\\times2}, R \\in \\mathbb{R}^{4\\times4} \\succeq 0`, normalised by
:math:`\\operatorname{tr} R = 1`: 13 parameters :math:`\\theta = (Q_{11}, Q_{12}, Q_{22}, R_{11},
R_{12}, \\dots, R_{44})` with the features :math:`d_1^2, 2d_1d_2, d_2^2, u_1^2, 2u_1u_2, \\dots,
u_4^2` (:math:`d = Sx - y_s`).

**True constraints** (the subject's, to be learned; the spec states none): shoulder and elbow
angles :math:`\\underline x_{h} \\le x_h \\le \\bar x_h`, velocities :math:`|u| \\le \\bar v` and
accelerations :math:`|a(k)| \\le \\bar a` with :math:`a(k) = (u(k) - u(k-1))/T_s`, a rate
constraint (P1 §4.2; the subject starts at rest, :math:`u(-1) = 0`).  The object joints are
unconstrained.  The rate constraint makes the previous input part of the state, so the
observation (and the spec's observation layout) is :math:`[x_k, u_{k-1}]` and the expert solves
(P1-2) on the lifted state :math:`(x, u_{k-1}) \\in \\mathbb{R}^{12}`.

**Expert**: the optimal solution of the infinite-horizon problem (P1-2) with the true cost and
constraints, as a window of ``horizon + tail`` steps of the sparse shooting solver
(:mod:`ioc_envs.core.infinite_horizon`).  A correction starts after the robot has moved the
flange (:meth:`ManipulationChainParams.sample_initial_state`).  Demonstrations of the exact
expert record ``demo_seconds`` of it; the subjects' recordings with the reactive part and
motion-capture noise are the ``recording="mocap"`` demonstrations of :mod:`.recording`, and the
misspecified demonstrator is a minimum-jerk reacher (:mod:`.reaching`).

Spec construction: the symbolic condensed problem of the spec grows quadratically with the
horizon for this nonlinear system (issue 17): about 0.4 s at 10 steps, 2.5 s at 20, 15 s at 40
on one core; pass a short ``horizon`` where the episode length does not matter.
"""

from __future__ import annotations

import dataclasses
import functools
import math
from typing import ClassVar

import casadi as ca
import numpy as np
from gymnasium import spaces
from scipy.optimize import least_squares

from ioc_envs.core.constraints import LinearConstraint
from ioc_envs.core.infinite_horizon import InfiniteHorizonOCP, InfiniteHorizonSpec
from ioc_envs.core.plan import Plan
from ioc_envs.core.problem import Normalization
from ioc_envs.envs.base import EnvParams, Expert
from ioc_envs.envs.env_rules import StateEnv
from ioc_envs.envs.manipulation.dynamics import RANK_TOL, TS, ChainModel, ObjectGeometry
from ioc_envs.envs.manipulation.feasibility import infeasibility
from ioc_envs.envs.manipulation.kinematics import forward
from ioc_envs.envs.manipulation.recording import mocap_recording, to_acceleration_form
from ioc_envs.envs.manipulation.subjects import DEFAULT_TARGET
from ioc_envs.envs.manipulation.subjects import subject as get_subject
from ioc_envs.errors import ConfigError, DataError, SolveError
from ioc_envs.registration import NAMESPACE

__all__ = ["PARAM_NAMES", "FORMS", "RECORDINGS", "ManipulationChainParams", "ManipulationChainEnv", "ChainExpert", "stage_features"]

PARAM_NAMES = ("Q11", "Q12", "Q22", "R11", "R12", "R13", "R14", "R22", "R23", "R24", "R33", "R34", "R44")
PSD_BLOCKS = (("Q", (("Q11", "Q12"), ("Q12", "Q22"))),
              ("R", tuple(tuple(f"R{min(a, b)}{max(a, b)}" for b in range(1, 5)) for a in range(1, 5))))
#: the coordinates of spec, data and env (:class:`ManipulationChainParams` ``form``)
FORMS = ("velocity", "acceleration")
#: what a demonstration records (:class:`ManipulationChainParams` ``recording``)
RECORDINGS = ("predictive", "mocap")
#: shoulder flexion, abduction, rotation, elbow flexion
ARM_JOINTS = ("shoulder flexion", "shoulder abduction", "shoulder rotation", "elbow flexion")


def stage_features(target):
    """The 13 features of the module docstring for targets ``target`` (y_s) of object joints 1-2."""
    y = np.asarray(target, dtype=float)

    def features(x, u):
        d = x[4:6] - ca.DM(y)
        quad = [(a, b) for a in range(4) for b in range(a, 4)]
        return ca.vertcat(d[0] ** 2, 2 * d[0] * d[1], d[1] ** 2,
                          *[(1 if a == b else 2) * u[a] * u[b] for a, b in quad])

    return features


def theta_of(Q, R) -> np.ndarray:
    """θ in :data:`PARAM_NAMES` order from the matrices Q (2x2) and R (4x4)."""
    Q, R = np.asarray(Q, dtype=float), np.asarray(R, dtype=float)
    return np.r_[Q[0, 0], Q[0, 1], Q[1, 1], [R[a, b] for a in range(4) for b in range(a, 4)]]


def _matrix(value, shape, name) -> tuple:
    try:
        M = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise ConfigError(f"{name} must be a {shape[0]}x{shape[1]} matrix, got {value!r}") from None
    if M.shape != shape or not np.isfinite(M).all() or not np.allclose(M, M.T, atol=1e-14):
        raise ConfigError(f"{name} must be a finite symmetric {shape[0]}x{shape[1]} matrix, got {value!r}")
    if np.linalg.eigvalsh(M).min() < -1e-12 * max(1.0, np.abs(M).max()):
        raise ConfigError(f"{name} must be positive semidefinite, got eigenvalues {np.linalg.eigvalsh(M)}")
    return tuple(tuple(float(v) for v in row) for row in M)


def _vector(value, n, name, positive=True) -> tuple:
    try:
        v = np.asarray(value, dtype=float).reshape(-1)
    except (TypeError, ValueError):
        raise ConfigError(f"{name} must be {n} numbers, got {value!r}") from None
    if v.shape != (n,) or not np.isfinite(v).all() or (positive and (v <= 0).any()):
        raise ConfigError(f"{name} must be {n} finite{' positive' if positive else ''} numbers, got {value!r}")
    return tuple(map(float, v))


class RestStartOCP(InfiniteHorizonOCP):
    """:class:`~ioc_envs.core.infinite_horizon.InfiniteHorizonOCP` whose solves start, unless given a
    guess, from rest at the initial state (constant states, zero inputs) instead of the origin:
    the origin of this system puts the object at a rank loss of :math:`J_o` (joints 2, 3 at 0)."""

    def solve(self, theta, x0, *, initial_guess=None) -> Plan:
        return self.trajectory(theta, x0, self.spec.horizon, initial_guess=initial_guess)

    def trajectory(self, theta, x0, steps: int, *, chunk: int | None = None, initial_guess=None) -> Plan:
        if initial_guess is None:
            x0 = np.asarray(x0, dtype=float).reshape(-1)
            n = int(chunk or self.spec.horizon) + self.spec.tail
            initial_guess = Plan(np.zeros((n, self.spec.n_u)), np.tile(x0, (n + 1, 1)), np.zeros(0), 0.0, "guess",
                                 "rest")
        return super().trajectory(theta, x0, steps, chunk=chunk, initial_guess=initial_guess)

    def rest_solve(self, theta, x0, steps: int, initial_guess=None) -> Plan:
        """The ``steps``-step problem from ``x0`` (all of it, no tail), by default started from rest."""
        guess = initial_guess or Plan(np.zeros((steps, self.spec.n_u)),
                                      np.tile(np.asarray(x0, dtype=float), (steps + 1, 1)), np.zeros(0), 0.0, "guess",
                                      "rest")
        return self.solver(steps).solve(theta, x0, initial_guess=guess)


@dataclasses.dataclass(frozen=True, eq=False)
class ChainSpec(InfiniteHorizonSpec):
    """The infinite-horizon spec of this env, planned by :class:`RestStartOCP`."""

    @functools.cached_property
    def ocp(self) -> RestStartOCP:
        return RestStartOCP(self)


@functools.lru_cache(maxsize=8)
def _true_spec(family: tuple, limits: tuple, name: str) -> ChainSpec:
    """(P1-2) of the subject on the lifted state (x, u_prev): the stage cost of the spec, the angle
    limits as state bounds, the velocity limits as input bounds, the acceleration limits as
    stage constraints |u - u_prev| <= Ts a_max.  ``family`` holds what the true problem depends
    on (subject, target, horizon, tail, dt): every form and recording of a subject shares one
    expert and its compiled solvers."""
    kw = dict(family)
    p = ManipulationChainParams(**kw)
    model, features = p.model(), stage_features(p.target)
    angles, velocity, acceleration = (np.asarray(v, dtype=float) for v in limits)
    dt = model.dt

    def dynamics(z, u):
        return ca.vertcat(model.casadi_dynamics(z[:8], u), u)

    def rate(z, u):
        a = (u - z[8:12]) / dt
        return ca.vertcat(a - ca.DM(acceleration), -a - ca.DM(acceleration))

    lo_x, hi_x = np.full(12, -np.inf), np.full(12, np.inf)
    lo_x[:4], hi_x[:4] = angles[:, 0], angles[:, 1]
    return ChainSpec(
        name=f"{name}[true constraints]", n_x=12, n_u=4, horizon=kw["horizon"], tail=p.tail_steps(), dt=dt,
        dynamics=dynamics, stage_features=lambda z, u: features(z[:8], u), param_names=PARAM_NAMES,
        normalization=Normalization.unit_sum(("R11", "R22", "R33", "R44")), psd_blocks=PSD_BLOCKS,
        input_bounds=(-velocity, velocity), state_bounds=(lo_x, hi_x), constraints=rate,
        description="P1 §4 manipulation chain on (x, u_prev), true constraints")


class ChainExpert(Expert):
    """The subject's exact infinite-horizon controller (P1-2) on the lifted state (x, u_prev).

    It speaks the form of the env's spec: in the velocity form :meth:`plan` and :meth:`record`
    take the 8-dimensional state of a correction (the subject at rest, u(-1) = 0) and return
    8-dimensional states and velocities, and :meth:`act` takes the observation
    ``[x_k, u_{k-1}]``; in the acceleration form states are (x, u_prev) and inputs accelerations.
    """

    def __init__(self, params: ManipulationChainParams):
        theta = params.true_theta()
        # the minimisers do not change with the scale of theta (the cost is linear in it); the
        # solver's tolerances are absolute, so it solves with a tracking weight of order one
        # (a subject's Q may be 1e-6, Figure P1-4) and the multipliers are scaled back
        self.scale = 1.0 / max(float(np.abs(theta[:3]).max()), 1e-300) if np.abs(theta[:3]).max() > 0 else 1.0
        super().__init__(params.true_spec(), theta * self.scale)
        self.params = params

    def _converted(self, plan: Plan) -> Plan:
        """A plan of the lifted problem in the spec's form, with the true cost."""
        states, inputs = plan.states[:, :8], plan.inputs
        if self.params.form == "acceleration":
            states, inputs = to_acceleration_form(states, inputs, self.params.dt)
            states[0, 8:] = plan.states[0, 8:]
        return Plan(inputs, states, plan.multipliers / self.scale,
                    float(self.params.stage_costs(states, inputs).sum()), plan.status, plan.backend)

    def _lift(self, x0) -> np.ndarray:
        """The lifted state (x, u_prev) of a state of the spec (velocity form: at rest)."""
        n = self.params.spec().n_x
        x = np.asarray(x0, dtype=float).reshape(-1)
        if x.shape != (n,) or not np.isfinite(x).all():
            raise DataError(f"{self.params.env_id}: a state is {n} finite numbers, got {x0!r}")
        return x if n == 12 else np.r_[x, np.zeros(4)]

    def _guess(self, z: np.ndarray, steps: int) -> Plan:
        """A start for the solver from the lifted state z: at z's place, the last velocity
        u_prev run down to rest over 20 steps (zero inputs would break the rate limit at once)."""
        fade = np.clip(1.0 - np.arange(steps) / 20.0, 0.0, 1.0)[:, None]
        return Plan(fade * z[8:12], np.tile(z, (steps + 1, 1)), np.zeros(0), 0.0, "guess", "rest")

    def plan(self, x0) -> Plan:
        """The first ``horizon`` steps of the infinite-horizon optimum from ``x0``."""
        z = self._lift(x0)
        guess = self._guess(z, self.problem.horizon + self.problem.tail)
        return self._converted(self.problem.ocp.solve(self._theta, z, initial_guess=guess))

    def record(self, x0) -> Plan:
        """The first ``demo_seconds`` of the infinite-horizon optimum from ``x0``."""
        steps, z = self.params.record_steps(), self._lift(x0)
        chunk = max(steps, self.problem.horizon)
        return self._converted(self.problem.ocp.trajectory(self._theta, z, steps, chunk=chunk,
                                                           initial_guess=self._guess(z, chunk + self.problem.tail)))

    def act(self, obs) -> np.ndarray:
        """The optimal input at an observation (12 numbers: ``[x_k, u_{k-1}]`` or z_k)."""
        obs = np.asarray(obs, dtype=float).reshape(-1)
        if obs.shape != (12,) or not np.isfinite(obs).all():
            raise DataError(f"{self.params.env_id}: an observation is 12 finite numbers, got {obs!r}")
        guess = self._guess(obs, self.problem.horizon + self.problem.tail)
        u = self.problem.ocp.solve(self._theta, obs, initial_guess=guess).inputs[0]
        return (u - obs[8:]) / self.params.dt if self.params.form == "acceleration" else u

    def cost_to_go(self, x) -> float:
        """:math:`V^*(x)`: the optimal ``horizon + tail``-step cost (true weights and limits) from
        the lifted state (x, u_prev) — in the velocity form, whose state does not hold the last
        input, from rest (u_prev = 0).

        ``inf`` (the value of an infeasible problem) where the true limits certainly admit no
        continuation (:func:`.feasibility.infeasibility`, e.g. |u_prev| > v_max + Ts a_max).

        Raises
        ------
        SolveError
            If the solver fails on a problem that is not certainly infeasible.
        """
        spec, z, p = self.problem, self._lift(x), self.params
        steps = spec.horizon + spec.tail
        if infeasibility(z[:4], z[8:12], p.angle_limits, p.velocity_limits, p.acceleration_limits, p.dt, steps):
            return math.inf
        return self._converted(spec.ocp.rest_solve(self._theta, z, steps, self._guess(z, steps))).cost


def _pose_residual(g_a: np.ndarray, g_b: np.ndarray) -> np.ndarray:
    """Position difference and the rotation vector (small-angle) between two frames."""
    dR = g_a[:3, :3].T @ g_b[:3, :3]
    return np.r_[g_a[:3, 3] - g_b[:3, 3], 0.5 * np.array([dR[2, 1] - dR[1, 2], dR[0, 2] - dR[2, 0], dR[1, 0] - dR[0, 1]])]


@dataclasses.dataclass(frozen=True)
class ManipulationChainParams(EnvParams):
    """Parameters of ``ManipulationChain-v0`` (defaults: subject 1 of :mod:`.subjects`).

    Parameters
    ----------
    subject : {1, 2, 3}
        The synthetic subject: arm geometry and nominal posture (problem family) and, unless
        given, the true weights and limits.
    Q, R : matrices, optional
        True weights (ground truth), Q 2x2 and R 4x4 positive semidefinite, trace(R) = 1;
        default the subject's.
    angle_limits : 4 pairs, optional
        True (lower, upper) limits (rad) of the shoulder angles and the elbow; default the subject's.
    velocity_limits, acceleration_limits : 4 floats, optional
        True limits :math:`|u_j| \\le \\bar v_j`, :math:`|a_j| \\le \\bar a_j`; default the subject's.
    target : 2 floats
        :math:`y_s`, target angles (rad) of object joints 1 and 2 (default (0.5, -1.2)).
    horizon : int
        Steps of an episode and of a plan window (default 20, 0.37 s: what follows an episode
        is scored by :meth:`cost_to_go`; the thesis' segments of e = 65 steps are cut from
        recorded corrections, whatever the window).  The spec's construction time grows
        quadratically with it (module docstring).
    demo_seconds : float
        Length of a recorded correction (default 2.0 s).
    tail_seconds : float
        Tail approximating the infinite horizon (default 5.0 s: a longer one changes the
        recorded inputs by less than 1e-9 rad/s, 3 s by up to 1e-6).
    disturbance : pair of float
        Range (rad) of the reference error of object joints 1 and 2 after the robot's move;
        each error has a random sign (default (0.15, 0.35)).
    flange_shift, flange_turn : float
        Half-widths of the uniform displacement (m) and yaw (rad) of the level flange (default
        0.03 m, 0.1 rad).
    form : {"velocity", "acceleration"}
        The coordinates of the spec, the data and the env.  ``"velocity"`` (default): state x
        (8), input u = arm joint velocities, as (P1-16).  ``"acceleration"``: the same problem
        on the state z = (x, u(k-1)) (12) with the input a(k) = (u(k) - u(k-1))/Ts, dynamics
        z+ = (f(x, u_prev + Ts a), u_prev + Ts a) and the stage cost in u = u_prev + Ts a;
        there every true constraint (angles, velocities, accelerations) bounds one coordinate
        of the stage point [z; a], so stage-constraint learning (P1-11) sees the rate constraints.
    recording : {"predictive", "mocap"}
        What a demonstration records: the subject's predictive behaviour (the exact expert, or
        the misspecified reacher) under the noise model (P2-3) of ``sigma_u``, ``sigma_x0``
        (default), or a motion-capture recording of :mod:`.recording` — reactive corrections
        after 1.4 s, measurement noise, Kalman smoothing, finite-difference inputs.
    mocap_sigma : float
        Standard deviation (rad) of the measured angles of a ``mocap`` recording (default 0.2°).
    filter_sigma : float, optional
        Process standard deviation (rad per step) of its smoothing filter (default ``mocap_sigma``).
    dt : float
        :math:`T_s` (default 0.0185 s).
    """

    env_id: ClassVar[str] = f"{NAMESPACE}/ManipulationChain-v0"
    truth_fields: ClassVar[tuple[str, ...]] = ("Q", "R", "angle_limits", "velocity_limits", "acceleration_limits")
    subject: int = 1
    Q: tuple | None = None
    R: tuple | None = None
    angle_limits: tuple | None = None
    velocity_limits: tuple | None = None
    acceleration_limits: tuple | None = None
    target: tuple[float, float] = DEFAULT_TARGET
    horizon: int = 20
    demo_seconds: float = 2.0
    tail_seconds: float = 5.0
    disturbance: tuple[float, float] = (0.15, 0.35)
    flange_shift: float = 0.03
    flange_turn: float = 0.1
    form: str = "velocity"
    recording: str = "predictive"
    mocap_sigma: float = math.radians(0.2)
    filter_sigma: float | None = None
    dt: float = TS

    def __post_init__(self):
        sub = get_subject(self.subject)
        Q = _matrix(sub.Q if self.Q is None else self.Q, (2, 2), "Q")
        R = _matrix(sub.R if self.R is None else self.R, (4, 4), "R")
        if not math.isclose(float(np.trace(R)), 1.0, rel_tol=1e-9):
            raise ConfigError(f"R must have trace 1 (the normalisation of P1 §4.2), got trace {np.trace(R):.6g}")
        angles = sub.angle_limits if self.angle_limits is None else self.angle_limits
        try:
            angles = np.asarray(angles, dtype=float)
        except (TypeError, ValueError):
            raise ConfigError(f"angle_limits must be 4 (lower, upper) pairs, got {self.angle_limits!r}") from None
        if angles.shape != (4, 2) or np.isnan(angles).any() or (angles[:, 0] >= angles[:, 1]).any():
            raise ConfigError(f"angle_limits must be 4 (lower, upper) pairs with lower < upper, got {angles.tolist()}")
        for key, value in (("Q", Q), ("R", R), ("angle_limits", tuple(map(tuple, angles.tolist()))),
                           ("velocity_limits", _vector(sub.velocity_limits if self.velocity_limits is None
                                                       else self.velocity_limits, 4, "velocity_limits")),
                           ("acceleration_limits", _vector(sub.acceleration_limits if self.acceleration_limits is None
                                                           else self.acceleration_limits, 4, "acceleration_limits")),
                           ("target", _vector(self.target, 2, "target", positive=False)),
                           ("disturbance", _vector(self.disturbance, 2, "disturbance", positive=False))):
            object.__setattr__(self, key, value)
        if not 0 <= self.disturbance[0] <= self.disturbance[1] < 1.0:
            raise ConfigError(f"disturbance must be a range 0 <= low <= high < 1 rad, got {self.disturbance}")
        if not (isinstance(self.horizon, (int, np.integer)) and not isinstance(self.horizon, bool) and self.horizon > 0):
            raise ConfigError(f"horizon must be a positive integer, got {self.horizon!r}")
        for key in ("demo_seconds", "tail_seconds", "dt"):
            _vector(getattr(self, key), 1, key)
        if self.form not in FORMS:
            raise ConfigError(f"form must be one of {FORMS}, got {self.form!r}")
        if self.recording not in RECORDINGS:
            raise ConfigError(f"recording must be one of {RECORDINGS}, got {self.recording!r}")
        _vector(self.mocap_sigma, 1, "mocap_sigma")
        if self.filter_sigma is not None:
            _vector(self.filter_sigma, 1, "filter_sigma")
        for key in ("flange_shift", "flange_turn"):
            _vector(getattr(self, key), 1, key, positive=False)
            if getattr(self, key) < 0:
                raise ConfigError(f"{key} must be non-negative, got {getattr(self, key)!r}")

    # ------------------------------------------------------------------ model
    def model(self) -> ChainModel:
        """The subject's chains and dynamics (P1-16), handle on the grip at the nominal posture on target."""
        sub = get_subject(self.subject)
        return _model(sub.arm, sub.posture, self.target, self.dt)

    def tail_steps(self) -> int:
        return max(1, int(round(self.tail_seconds / self.dt)))

    def record_steps(self) -> int:
        """Steps of a recorded correction (``demo_seconds``)."""
        return max(1, int(round(self.demo_seconds / self.dt)))

    # ------------------------------------------------------------------ specs
    def build_spec(self) -> ChainSpec:
        """The family handed to estimators: dynamics, features, normalisation, PSD blocks; no constraints."""
        kw = self.family_kwargs()
        model = self.model()
        name = (f"{self.env_id}[subject={self.subject}, y_s=({self.target[0]:g}, {self.target[1]:g}), "
                f"dt={self.dt:g}, T={self.horizon}, tail={self.tail_seconds:g} s, {self.form}]")
        features, dt = stage_features(self.target), self.dt
        if self.form == "velocity":
            n_x, dynamics, stage = 8, model.casadi_dynamics, features
        else:                                   # z = (x, u_prev), input a, u = u_prev + Ts a
            def dynamics(z, a):
                u = z[8:12] + dt * a
                return ca.vertcat(model.casadi_dynamics(z[:8], u), u)

            def stage(z, a):
                return features(z[:8], z[8:12] + dt * a)
            n_x = 12
        return ChainSpec(
            name=name, n_x=n_x, n_u=4, horizon=self.horizon, tail=self.tail_steps(), dt=dt,
            dynamics=dynamics, stage_features=stage, param_names=PARAM_NAMES,
            # Q, R >= 0 as PSD blocks (their diagonals need no separate bounds, which would
            # leave the trace normalisation no unbounded parameter to eliminate)
            normalization=Normalization.unit_sum(("R11", "R22", "R33", "R44")),
            psd_blocks=PSD_BLOCKS, observe_previous_input=self.form == "velocity", env_id=self.env_id,
            env_kwargs=kw, description=f"P1 §4 human arm + passive object, subject {self.subject}, Ts = {dt:g} s, "
                                       f"stage cost (Sx - y_s)'Q(Sx - y_s) + u'Ru, trace(R) = 1, {self.form} form")

    def true_spec(self) -> ChainSpec:
        """(P1-2) with the subject's constraints on the lifted state (x, u_prev), solved by the expert."""
        limits = (self.angle_limits, self.velocity_limits, self.acceleration_limits)
        family = {k: getattr(self, k) for k in ("subject", "target", "horizon", "tail_seconds", "dt")}
        name = (f"{self.env_id}[subject={self.subject}, y_s=({self.target[0]:g}, {self.target[1]:g}), dt={self.dt:g}, "
                f"T={self.horizon}, tail={self.tail_seconds:g} s]")
        return _true_spec(tuple(sorted(family.items())), limits, name)

    def truth(self) -> dict[str, np.ndarray]:
        """True θ, Q and R (the true constraints: :meth:`constraints_to_identify`, :meth:`rate_limits`)."""
        return {"theta": theta_of(self.Q, self.R), "Q": np.array(self.Q), "R": np.array(self.R)}

    def expert(self) -> ChainExpert:
        return ChainExpert(self)

    def cost_to_go(self, x) -> float:
        """:math:`V^*` of (P1-2) from ``x``: the optimal ``horizon + tail``-step cost with the true
        weights and limits (:meth:`ChainExpert.cost_to_go`).  In the acceleration form ``x`` =
        (x, u_prev) holds the last input, which the rate limit couples to the next; the velocity
        form's state does not hold it and the continuation starts at rest (u_prev = 0).  ``inf``
        where the true limits certainly admit no continuation (:mod:`.feasibility`): a behaviour
        that ends there violates a true constraint."""
        return self.expert().cost_to_go(x)

    def misspecified_demonstrator(self):
        """The minimum-jerk reacher of :mod:`.reaching`."""
        from ioc_envs.envs.manipulation.reaching import MinimumJerkReacher

        return MinimumJerkReacher(self)

    def constraints_to_identify(self) -> tuple[LinearConstraint, ...]:
        """The true limits as stage constraints on the spec's stage point: in the velocity form
        the angle limits (rows on x_0..x_3) and velocity limits (rows on u; the acceleration
        limits couple two steps there and are :meth:`rate_limits`); in the acceleration form
        the angle limits, the velocity limits (rows on x_8..x_11 = u(k-1)) and the acceleration
        limits (rows on a)."""
        v = [(-b, b) for b in self.velocity_limits]
        if self.form == "velocity":
            groups = ((0, "x", self.angle_limits), (8, "u", v))
        else:
            groups = ((0, "x", self.angle_limits), (8, "x", v), (12, "u", [(-b, b) for b in self.acceleration_limits]))
        n = 12 if self.form == "velocity" else 16
        out = []
        for offset, prefix, pairs in groups:
            for j, (lo, hi) in enumerate(pairs):
                index = offset + j if prefix == "x" else j
                for sign, value, op in ((1.0, hi, "<="), (-1.0, lo, ">=")):
                    a = np.zeros(n)
                    a[offset + j] = sign
                    out.append(LinearConstraint(f"{prefix}{index} {op} {value:g}", tuple(a), sign * value))
        return tuple(out)

    def candidate_groups(self) -> dict[str, tuple[int, ...]]:
        """The joint groups of P1 §4.2 and Table P1-1 as columns of the spec's stage point [x; u]:
        where candidate constraints are built (family knowledge, no truth; the object joints are
        modelled as unconstrained and get none).  The acceleration groups exist in the
        acceleration form only (in the velocity form a(k) couples two stages)."""
        groups = {"shoulder angle": (0, 1, 2), "elbow angle": (3,), "shoulder velocity": (8, 9, 10),
                  "elbow velocity": (11,)}
        if self.form == "acceleration":
            groups.update({"shoulder acceleration": (12, 13, 14), "elbow acceleration": (15,)})
        return groups

    def rate_limits(self) -> dict[str, float]:
        """The true acceleration limits :math:`|u_j(k) - u_j(k-1)| \\le T_s \\bar a_j` by arm joint."""
        return dict(zip(ARM_JOINTS, self.acceleration_limits))

    def stage_costs(self, states: np.ndarray, inputs: np.ndarray) -> np.ndarray:
        inputs = np.asarray(inputs, dtype=float).reshape(-1, 4)
        states = np.asarray(states, dtype=float)[: len(inputs)]
        u = inputs if self.form == "velocity" else states[:, 8:12] + self.dt * inputs
        d = states[:, 4:6] - np.array(self.target)
        return np.einsum("ka,ab,kb->k", d, np.array(self.Q), d) + np.einsum("ka,ab,kb->k", u, np.array(self.R), u)

    def _demonstration(self, problem, source, rng, sigma_u, sigma_x0):
        """A predictive demonstration (P2-3), or a ``mocap`` recording of :mod:`.recording` (its
        own noise model: ``sigma_u`` and ``sigma_x0`` must be 0)."""
        if self.recording == "predictive":
            return super()._demonstration(problem, source, rng, sigma_u, sigma_x0)
        if sigma_u or sigma_x0:
            raise ConfigError("mocap recordings have their own noise model (mocap_sigma); sigma_u and sigma_x0 "
                              f"must be 0, got {sigma_u}, {sigma_x0}")
        plan = source.record(self.sample_initial_state(rng))
        sigma = self.mocap_sigma if self.filter_sigma is None else self.filter_sigma
        states, inputs = mocap_recording(self, plan.states[:, :8], rng, self.mocap_sigma, sigma)
        return (states, inputs) if self.form == "velocity" else to_acceleration_form(states, inputs, self.dt)

    # ------------------------------------------------------------------ corrections
    def sample_initial_state(self, rng: np.random.Generator) -> np.ndarray:
        """The state after the robot's move (at rest: u(-1) = 0 in the acceleration form): a reference error of object joints 1 and 2 of random sign
        and size in ``disturbance``, the level flange shifted and turned, and the arm angles and
        object joints 3, 4 that close the chain there (Gauss–Newton from the nominal posture).

        Always the same number of draws (2 signs, 2 sizes, 3 shifts, 1 turn); a draw whose closure
        does not converge (out of reach) or whose arm angles lie outside the subject's angle
        limits (the subject holds the handle within them) is redrawn.

        Raises
        ------
        SolveError
            If 20 draws in a row cannot be closed.
        """
        model, sub = self.model(), get_subject(self.subject)
        x_nom = np.r_[sub.posture, self.target, 0.0, 0.0]
        flange0 = model.flange(x_nom)
        lo, hi = self.disturbance
        for _ in range(20):
            error = rng.choice([-1.0, 1.0], 2) * rng.uniform(lo, hi, 2)
            shift, turn = rng.uniform(-1, 1, 3) * self.flange_shift, rng.uniform(-1, 1) * self.flange_turn
            move = np.eye(4)
            move[:3, :3] = [[np.cos(turn), -np.sin(turn), 0], [np.sin(turn), np.cos(turn), 0], [0, 0, 1]]
            move[:3, 3] = shift
            flange = move @ flange0
            x_o12 = np.array(self.target) + error

            def residual(w):
                return _pose_residual(forward(model.arm, w[:4]), flange @ forward(model.obj, np.r_[x_o12, w[4:]]))

            sol = least_squares(residual, np.r_[sub.posture, 0.0, 0.0], xtol=1e-15, ftol=1e-15, gtol=1e-15)
            x0 = np.r_[sol.x[:4], x_o12, sol.x[4:]]
            angles = np.array(self.angle_limits)
            inside = bool(np.all((angles[:, 0] <= x0[:4]) & (x0[:4] <= angles[:, 1])))
            if inside and np.abs(residual(sol.x)).max() < 1e-10 and model.rank_margin(x0[4:]) > 1e-3:
                return x0 if self.form == "velocity" else np.r_[x0, np.zeros(4)]
        raise SolveError(f"{self.env_id}: no closed chain for 20 disturbances in a row; reduce `disturbance`")


@functools.lru_cache(maxsize=8)
def _model(arm, posture, target, dt) -> ChainModel:
    return ChainModel.build(arm, ObjectGeometry(), posture, np.r_[target, 0.0, 0.0], dt)


class ManipulationChainEnv(StateEnv):
    """A human arm holding a passive four-joint object corrects a disturbance (P1 §4).

    ## Description

    The arm — shoulder as three revolute joints (flexion, abduction, rotation), elbow flexion;
    wrist braced, forearm and handle one rigid body — holds the handle (joint 4) of a passive
    object whose joint 1 is mounted on a robot flange; object joints 1 and 2 turn about vertical
    axes.  The robot has moved the flange to disturb the object, the subject brings object joints
    1 and 2 back to the target angles ``y_s`` by moving the arm.  Dynamics (P1-16) with
    ``Ts = 0.0185`` s: ``x_h+ = x_h + Ts u``, ``x_o+ = x_o + Ts J_o^+(x_o) J_h(x_h) u``.
    Source: paper P1, §4 (Figure P1-3; Tables P1-1 to P1-3); the subjects are synthetic
    (``subject=1, 2, 3``).

    ## Action Space

    ``Box(-v_max, v_max, (4,), float64)``: the arm joint velocities u(k) (rad/s), limited by the
    subject's true velocity limits (with ``form="acceleration"``: the accelerations a(k) in
    rad/s^2 within the acceleration limits).  Out-of-range actions are clipped (``info["action_clipped"]``,
    the applied input in ``info["action"]``); NaN or inf actions raise ``DataError``.

    ## Observation Space

    ``Box(-inf, inf, (12,), float64)``:

    | Num  | Observation                                      | Min  | Max |
    |------|--------------------------------------------------|------|-----|
    | 0-2  | shoulder flexion, abduction, rotation (rad)      | -Inf | Inf |
    | 3    | elbow flexion (rad)                              | -Inf | Inf |
    | 4-7  | object joints 1-4 (rad)                          | -Inf | Inf |
    | 8-11 | previous input u(k-1) (rad/s; 0 after reset)     | -Inf | Inf |

    The previous input makes the acceleration limits a Markov constraint.  With
    ``form="acceleration"`` the state is this vector z = (x, u(k-1)) itself.

    ## Rewards

    Minus the subject's stage cost ``(Sx - y_s)'Q(Sx - y_s) + u'Ru`` of the step.

    ## Starting State

    :meth:`ManipulationChainParams.sample_initial_state`: object joints 1, 2 off target by
    0.15-0.35 rad each, flange shifted by up to 3 cm and turned by up to 0.1 rad, arm and
    object joints 3, 4 closing the chain; ``options={"initial_state": x0}`` fixes it.

    ## Episode End

    Truncated after ``horizon`` steps (default 20, 0.37 s); never terminated.  Stepping into a
    configuration where ``J_o`` loses column rank raises ``DataError``.  The expert optimises
    the infinite-horizon problem (P1-2): ``params.cost_to_go`` scores what an episode leaves.

    ## Arguments

    ``gym.make("ioc_envs/ManipulationChain-v0", subject=1, target=(0.5, -1.2), horizon=20,
    demo_seconds=2.0, tail_seconds=5.0, disturbance=(0.15, 0.35), flange_shift=0.03,
    flange_turn=0.1, recording="predictive", mocap_sigma=0.0035, filter_sigma=None)`` and the truth keywords ``Q, R, angle_limits, velocity_limits,
    acceleration_limits`` — see :class:`ManipulationChainParams`.

    ## Version History

    * v0: initial version.
    """

    params_class = ManipulationChainParams

    def _action_space(self) -> spaces.Box:
        v = np.array(self.params.velocity_limits if self.params.form == "velocity" else self.params.acceleration_limits)
        return spaces.Box(-v, v, shape=(4,), dtype=np.float64)

    def _cost_expression(self, x, u, u_prev, s):
        """The subject's stage cost (Sx - y_s)'Q(Sx - y_s) + u'Ru on CasADi symbols, equal to
        :meth:`ManipulationChainParams.stage_costs` (the input u(k) = u(k-1) + Ts a(k) of the
        acceleration form)."""
        p = self.params
        v = u if p.form == "velocity" else x[8:12] + p.dt * u
        d = x[4:6] - ca.DM(p.target)
        return ca.bilin(ca.DM(np.array(p.Q)), d, d) + ca.bilin(ca.DM(np.array(p.R)), v, v)

    def step(self, action):
        margin = self.params.model().rank_margin(self._x[4:])
        if margin < RANK_TOL:
            raise DataError(f"J_o has lost column rank at x_o = {self._x[4:]} (sigma ratio {margin:.1e}); "
                            "(P1-16) does not apply")
        return super().step(action)
