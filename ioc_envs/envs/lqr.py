"""``ioc_envs/LQR-v0``: the unconstrained linear-quadratic regulator of thesis chapter IV §3.4.

The Riccati-based inverse methods (13), (14) assume :math:`x_{k+1} = Ax_k + Bu_k` without
constraints and the infinite-horizon cost :math:`\\sum_{k\\ge0} x_k^TQx_k + u_k^TRu_k`, whose
optimal policy is the linear feedback :math:`u_k = Kx_k` with

.. math::

    (B^TPB + R)K + B^TPA = 0, \\qquad A^TPA - P + A^TPBK + Q = 0, \\qquad P \\succ 0 .

The expert is this policy (:func:`lqr_gain`, via ``scipy.linalg.solve_discrete_are``),
rolled out for ``horizon`` steps.  Defaults: the double integrator (P2-18a) of
``ConstrainedLQ-v0`` without its input bound, :math:`Q = I`, :math:`R = 1`.

The problem family of the spec is :math:`Q = \\sum_i\\theta_iQ_i`, :math:`R = \\sum_i\\theta_iR_i`
as stage features: with ``structure="diagonal"`` the diagonal entries ``q1..q{n_x}``,
``r1..r{n_u}``; with ``structure="full"`` the upper-triangular entries ``q11, q12, ..``,
``r11, ..`` of symmetric matrices (off-diagonal features :math:`2x_ix_j`).  Diagonal entries
are non-negative, the normalisation is trace(R) = 1.  From a gain alone, the full family is
not identifiable when :math:`n_u n_x` is smaller than its dimension minus one (e.g. the
default single-input system), the diagonal one generically is.

The spec's own forward problem (``spec.ocp``, used by finite-horizon estimators) has horizon
``horizon`` and no terminal cost; for a stabilising gain the LQR trajectory has decayed by
then, and the two agree closely but not exactly in the last steps.

**Misspecified demonstrator** (``demonstrator="misspecified"``, DESIGN.md §4): a sparse-effort
human whose true cost adds the L1 effort :math:`\\rho\\|u_k\\|_1` to the LQR cost — the
:math:`r|u|` term of the P1 §3 stage cost, which makes small corrections not worth their
price.  It re-plans :math:`\\sum_k x_k^TQx_k + u_k^TRu_k + \\rho\\|u_k\\|_1` over ``2 * horizon``
steps at every step (a long-horizon receding-horizon law, the infinite-horizon policy to
about 1e-4) and applies the first input, in closed loop with the input noise of (13).  Its
policy has a dead zone and intermittent corrections, so it is no linear feedback
:math:`u = Kx` at all: the Riccati methods' model class (and the finite-horizon LQ family)
does not contain it.  ``EFFORT_WEIGHT`` :math:`\\rho = 0.2` (with R = 1): the inputs deviate
from the LQR expert's by a median P2-19 distance of about 4 % on z(0) ~ N(0, I).  (The
short-horizon MPC of ``ConstrainedLQ-v0`` would not do here: without constraints its
law is a linear gain, and with as many gain entries as diagonal weights up to scale it is
the LQR gain of other weights — inside the model class; the 3-step law of the default
system is exactly the LQR gain of Q = 0.8 I.  A reaction delay of one step destabilises the
default closed loop.)
"""

from __future__ import annotations

import dataclasses
import functools
from typing import ClassVar

import casadi as ca
import numpy as np
import scipy.linalg
from gymnasium import spaces

from ioc_envs.core.infinite_horizon import InfiniteHorizonSpec
from ioc_envs.core.plan import Plan
from ioc_envs.core.problem import Normalization, ProblemSpec
from ioc_envs.envs.base import Demonstrator, EnvParams, Expert
from ioc_envs.envs.env_rules import StateEnv
from ioc_envs.errors import ConfigError, DataError, SolveError
from ioc_envs.registration import NAMESPACE

__all__ = ["LQRParams", "LQREnv", "LQRExpert", "SparseEffortDemonstrator", "lqr_gain", "ACTION_LIMIT",
           "EFFORT_WEIGHT"]

STRUCTURES = ("diagonal", "full")
#: weight rho of the misspecified demonstrator's L1 effort rho ||u||_1
EFFORT_WEIGHT = 0.2
#: half-width of the env's action box: no constraint of the problem (the spec has no input
#: bounds), a finite box for RL libraries (SB3's PPO and check_env need one); 180 times the
#: largest expert input |Kx(0)| = 5.6 of the default system in 1e5 draws x(0) ~ N(0, I)
ACTION_LIMIT = 1e3


def lqr_gain(A, B, Q, R) -> tuple[np.ndarray, np.ndarray]:
    """Stabilising solution of the discrete algebraic Riccati equation and its optimal gain.

    Returns
    -------
    K : ndarray, shape (n_u, n_x)
        Optimal feedback :math:`u = Kx`, :math:`K = -(R + B^TPB)^{-1}B^TPA`.
    P : ndarray, shape (n_x, n_x)

    Raises
    ------
    SolveError
        ``status="infeasible"`` if no stabilising solution exists (e.g. (A, B) not
        stabilisable, R not positive definite).
    """
    try:
        P = scipy.linalg.solve_discrete_are(A, B, Q, R)
    except (np.linalg.LinAlgError, ValueError) as exc:
        raise SolveError(f"no stabilising solution of the Riccati equation: {exc}", "infeasible") from None
    P = 0.5 * (P + P.T)
    K = -np.linalg.solve(R + B.T @ P @ B, B.T @ P @ A)
    if not (np.isfinite(K).all() and np.abs(np.linalg.eigvals(A + B @ K)).max() < 1):
        raise SolveError("the Riccati solution does not stabilise (A, B)", "infeasible")
    return K, P


def _index_pairs(n: int, structure: str) -> list[tuple[int, int]]:
    return [(i, i) for i in range(n)] if structure == "diagonal" else [(i, j) for i in range(n) for j in range(i, n)]


def _pair_names(prefix: str, n: int, structure: str) -> list[str]:
    if structure == "diagonal":
        return [f"{prefix}{i + 1}" for i in range(n)]
    return [f"{prefix}{i + 1}{j + 1}" for i, j in _index_pairs(n, structure)]


def _matrix(value, name: str, shape=None) -> np.ndarray:
    try:
        M = np.array(value, dtype=float)
    except (TypeError, ValueError):
        raise ConfigError(f"{name} must be a matrix of numbers, got {value!r}") from None
    if M.ndim != 2 or (shape is not None and M.shape != shape) or not np.isfinite(M).all():
        raise ConfigError(f"{name} must be a finite matrix{'' if shape is None else f' of shape {shape}'}, got {value!r}")
    return M


@dataclasses.dataclass(frozen=True)
class LQRParams(EnvParams):
    """Parameters of ``LQR-v0`` (nested tuples, so that they are hashable).

    Parameters
    ----------
    A, B : matrices
        Dynamics :math:`x_{k+1} = Ax_k + Bu_k`; default (P2-18a).
    Q, R : matrices
        True weights (ground truth); symmetric, Q positive semi-definite, R positive definite.
    structure : {"diagonal", "full"}
        Parametrisation of the family (see module docstring); the truth must belong to it.
    horizon : int
        Steps of an episode and of a demonstration.
    """

    env_id: ClassVar[str] = f"{NAMESPACE}/LQR-v0"
    truth_fields: ClassVar[tuple[str, ...]] = ("Q", "R")
    A: tuple = ((1.0, 1.0), (0.0, 1.0))
    B: tuple = ((0.0,), (1.0,))
    Q: tuple = ((1.0, 0.0), (0.0, 1.0))
    R: tuple = ((1.0,),)
    structure: str = "diagonal"
    horizon: int = 40

    def __post_init__(self):
        A = _matrix(self.A, "A")
        if A.shape[0] != A.shape[1]:
            raise ConfigError(f"A must be square, got shape {A.shape}")
        n_x = A.shape[0]
        B = _matrix(self.B, "B")
        if B.shape[0] != n_x:
            raise ConfigError(f"B must have {n_x} rows, got shape {B.shape}")
        Q, R = _matrix(self.Q, "Q", (n_x, n_x)), _matrix(self.R, "R", (B.shape[1], B.shape[1]))
        if self.structure not in STRUCTURES:
            raise ConfigError(f"structure must be one of {STRUCTURES}, got {self.structure!r}")
        for name, M, strict in (("Q", Q, False), ("R", R, True)):
            if not np.allclose(M, M.T):
                raise ConfigError(f"{name} must be symmetric, got {M.tolist()}")
            low = np.linalg.eigvalsh(M).min()
            if low < 0 or (strict and low <= 0):
                raise ConfigError(f"{name} must be positive {'definite' if strict else 'semi-definite'}, got {M.tolist()}")
            if self.structure == "diagonal" and np.any(M != np.diag(np.diag(M))):
                raise ConfigError(f"structure='diagonal' needs a diagonal {name}, got {M.tolist()}")
        if not isinstance(self.horizon, (int, np.integer)) or isinstance(self.horizon, bool) or self.horizon < 1:
            raise ConfigError(f"horizon must be a positive integer, got {self.horizon!r}")
        for name, M in (("A", A), ("B", B), ("Q", Q), ("R", R)):
            object.__setattr__(self, name, tuple(map(tuple, M.tolist())))
        try:
            lqr_gain(A, B, Q, R)
        except SolveError as exc:
            raise ConfigError(f"LQR-v0 needs a stabilisable (A, B) with a stabilising LQR solution: {exc}") from None

    # -- matrices and parameter vectors ----------------------------------------------------
    def matrices(self) -> tuple[np.ndarray, ...]:
        """``A, B, Q, R`` as arrays."""
        return tuple(np.array(M, dtype=float) for M in (self.A, self.B, self.Q, self.R))

    def _pairs(self) -> tuple[list, list]:
        A, B, _, _ = self.matrices()
        return _index_pairs(A.shape[0], self.structure), _index_pairs(B.shape[1], self.structure)

    def build_spec(self) -> ProblemSpec:
        A, B, _, _ = self.matrices()
        n_x, n_u = B.shape
        q_pairs, r_pairs = self._pairs()
        r_names = _pair_names("r", n_u, self.structure)
        diag = [i == j for i, j in q_pairs] + [i == j for i, j in r_pairs]
        A_dm, B_dm = ca.DM(A), ca.DM(B)

        def stage(x, u):
            quad = [(1.0 if i == j else 2.0) * x[i] * x[j] for i, j in q_pairs]
            return ca.vertcat(*quad, *[(1.0 if i == j else 2.0) * u[i] * u[j] for i, j in r_pairs])

        return ProblemSpec.from_stage_cost(
            name=f"{self.env_id}[n_x={n_x}, n_u={n_u}, {self.structure}, T={self.horizon}]",
            n_x=n_x, n_u=n_u, horizon=self.horizon, dt=1.0,
            dynamics=lambda x, u: ca.mtimes(A_dm, x) + ca.mtimes(B_dm, u), stage_features=stage,
            param_names=tuple(_pair_names("q", n_x, self.structure) + r_names),
            normalization=Normalization.unit_sum([n for n, (i, j) in zip(r_names, r_pairs) if i == j]),
            param_lower=tuple(0.0 if d else -np.inf for d in diag),
            description=f"chapter IV §3.4 unconstrained LQR, n_x = {n_x}, n_u = {n_u}, {self.structure} Q, R",
            env_id=self.env_id, env_kwargs=self.family_kwargs())

    def truth(self) -> dict[str, np.ndarray]:
        """True ``theta`` (spec order, trace(R) = 1 as the spec's normalisation), ``Q`` and ``R``."""
        _, _, Q, R = self.matrices()
        q_pairs, r_pairs = self._pairs()
        scale = 1.0 / np.trace(R)
        theta = np.array([Q[i, j] for i, j in q_pairs] + [R[i, j] for i, j in r_pairs]) * scale
        return {"theta": theta, "Q": Q * scale, "R": R * scale}

    def expert(self) -> LQRExpert:
        A, B, Q, R = self.matrices()
        return LQRExpert(self.spec(), self.true_theta(), lqr_gain(A, B, Q, R)[0])

    def cost_to_go(self, x) -> float:
        """:math:`V^*(x) = x^TPx` with the stabilising Riccati solution P of the true Q, R."""
        A, B, Q, R = self.matrices()
        x = np.asarray(x, dtype=float).reshape(-1)
        return float(x @ lqr_gain(A, B, Q, R)[1] @ x)

    def misspecified_demonstrator(self) -> SparseEffortDemonstrator:
        """The sparse-effort human of the module docstring."""
        return SparseEffortDemonstrator(self, _sparse_effort_spec(self.A, self.B, self.Q, self.R, self.horizon))

    def sample_initial_state(self, rng: np.random.Generator) -> np.ndarray:
        """x(0) ~ N(0, I)."""
        return rng.standard_normal(len(self.A))

    def stage_costs(self, states: np.ndarray, inputs: np.ndarray) -> np.ndarray:
        _, _, Q, R = self.matrices()
        x = states[: len(inputs)]
        return np.einsum("ki,ij,kj->k", x, Q, x) + np.einsum("ki,ij,kj->k", inputs, R, inputs)

    def _demonstration(self, problem: ProblemSpec, source, rng: np.random.Generator, sigma_u: float,
                       sigma_x0: float) -> tuple[np.ndarray, np.ndarray]:
        """One closed-loop demonstration of the noisy LQR policy, the noise model of (13).

        z(0) from the initial-state distribution, the initial state
        x(0) = z(0) + sigma_x0 * eps, then u_k = K x_k + sigma_u * eta_k applied in closed
        loop, so that the recorded inputs scatter around the policy, p(u_k | K x_k, Sigma)
        (the misspecified demonstrator's policy in place of K x_k).  Draws happen in this order
        for every noise level and demonstrator (same seed, same z(0), eps, eta).
        """
        x = self.sample_initial_state(rng)
        x = x + sigma_x0 * rng.standard_normal(problem.n_x)
        eta = sigma_u * rng.standard_normal((problem.horizon, problem.n_u))
        return _closed_loop(problem, source.policy, x, eta)


def _closed_loop(problem: ProblemSpec, policy, x0: np.ndarray, eta: np.ndarray):
    """States (T+1, n_x) and inputs (T, n_u) of u_k = policy(x_k) + eta_k."""
    states, inputs = [np.asarray(x0, dtype=float)], []
    for e in eta:
        inputs.append(policy(states[-1]) + e)
        states.append(problem.step(states[-1], inputs[-1]))
    return np.array(states), np.array(inputs)


@functools.lru_cache(maxsize=16)
def _sparse_effort_spec(A: tuple, B: tuple, Q: tuple, R: tuple, horizon: int) -> InfiniteHorizonSpec:
    """Plans of one step plus a ``2 * horizon - 1`` tail for x'Qx + u'Ru + rho ||u||_1 (theta = (1, rho))."""
    A_dm, B_dm, Q_dm, R_dm = (ca.DM(np.array(M, dtype=float)) for M in (A, B, Q, R))
    n_x, n_u = len(A), len(B[0])

    def features(x, u):
        return ca.vertcat(ca.bilin(Q_dm, x, x) + ca.bilin(R_dm, u, u), sum(ca.fabs(u[j]) for j in range(n_u)))

    return InfiniteHorizonSpec(
        name=f"{LQRParams.env_id}[sparse effort, window {2 * horizon}]", n_x=n_x, n_u=n_u, horizon=1,
        tail=2 * horizon - 1, dt=1.0, dynamics=lambda x, u: ca.mtimes(A_dm, x) + ca.mtimes(B_dm, u),
        stage_features=features, param_names=("quadratic", "effort"), normalization=Normalization.fix("quadratic"),
        description="LQR cost plus L1 effort, receding horizon")


class SparseEffortDemonstrator(Demonstrator):
    """The sparse-effort demonstrator of the module docstring.

    Parameters
    ----------
    params : LQRParams
        The env (its spec sets the dynamics and horizon of the recorded closed loop).
    planner : InfiniteHorizonSpec
        Its receding-horizon problem, parameters ``(1, EFFORT_WEIGHT)``.
    """

    def __init__(self, params: LQRParams, planner: InfiniteHorizonSpec):
        self.params, self.problem, self.planner = params, params.spec(), planner
        self._theta = np.array([1.0, EFFORT_WEIGHT])

    def policy(self, x) -> np.ndarray:
        """Its input (n_u,) at state ``x``: the first of the re-planned window."""
        return self.planner.ocp.solve(self._theta, x).inputs[0]

    def record(self, x0) -> Plan:
        """The noise-free closed loop from ``x0`` (the receding-horizon trajectory of the planner:
        one kept step per window); its cost is the env's true cost (no multipliers).

        Every window is an IPOPT solution polished by Newton steps where they converge (else
        accurate to IPOPT's tolerance, 1e-10, and the plan's status is ``"optimal_inaccurate"``).
        """
        x0 = np.asarray(x0, dtype=float).reshape(self.problem.n_x)
        plan = self.planner.ocp.trajectory(self._theta, x0, self.problem.horizon, chunk=1)
        return Plan(plan.inputs, plan.states, np.zeros(0), float(self.params.stage_costs(plan.states, plan.inputs).sum()),
                    plan.status, "receding-horizon")


class LQRExpert(Expert):
    """The infinite-horizon LQR policy :math:`u = Kx`, rolled out over the spec's horizon.

    Attributes
    ----------
    gain : ndarray, shape (n_u, n_x)
    """

    def __init__(self, problem: ProblemSpec, theta: np.ndarray, gain: np.ndarray):
        super().__init__(problem, theta)
        self.gain = gain

    def plan(self, x0) -> Plan:
        """The closed-loop LQR trajectory from ``x0`` (no constraints, so no multipliers)."""
        x0 = np.asarray(x0, dtype=float).reshape(-1)
        if x0.shape != (self.problem.n_x,) or not np.isfinite(x0).all():
            raise DataError(f"x0 must be {self.problem.n_x} finite numbers, got {x0}")
        states, inputs = _closed_loop(self.problem, self.policy, x0, np.zeros((self.problem.horizon, self.problem.n_u)))
        cost = float(self._theta @ np.asarray(self.problem.condensed.phi(inputs.reshape(-1), x0)).ravel())
        return Plan(inputs, states, np.zeros(0), cost, "optimal", "lqr")

    def policy(self, x: np.ndarray) -> np.ndarray:
        """``K x`` without input checks (the closed loops of :meth:`plan` and the demonstrations)."""
        return self.gain @ x

    def act(self, obs) -> np.ndarray:
        """The LQR input ``K x`` at an observation (the state): time-invariant, so exact anywhere."""
        x = np.asarray(obs, dtype=float).reshape(-1)
        if x.shape != (self.problem.n_x,) or not np.isfinite(x).all():
            raise DataError(f"an observation of {self.problem.name} is {self.problem.n_x} finite numbers, got {obs!r}")
        return self.gain @ x


class LQREnv(StateEnv):
    """Unconstrained discrete-time linear-quadratic regulator (thesis chapter IV §3.4).

    ## Description

    The linear system ``x+ = A x + B u`` (default: the double integrator (P2-18a),
    ``A = [[1, 1], [0, 1]]``, ``B = [0, 1]'``) is regulated to the origin; the true objective
    is the infinite-horizon LQR cost ``sum_k x_k' Q x_k + u_k' R u_k`` with ``Q = I``,
    ``R = 1`` by default.  There are no constraints.  The expert is the LQR feedback
    ``u = K x`` from the discrete algebraic Riccati equation.  Source: thesis chapter IV,
    §3.4 (Riccati-based learning).  With ``demonstrator="misspecified"`` demonstrations come
    from a sparse-effort human (cost plus ``0.2 ||u||_1``, no linear feedback; module docstring).

    ## Action Space

    ``Box(-1000, 1000, (n_u,), float64)``: the input u(k).  The problem is unconstrained (its
    spec has no input bounds); the box (``ACTION_LIMIT``) is only there because RL libraries
    need a finite one (SB3's ``check_env`` and PPO), and it is wide: 180 times the largest
    expert input of the default system in 1e5 draws of x(0).  Like every env, it clips actions
    outside the box (``info["action_clipped"]``, ``info["action"]`` is the applied input), and
    the evaluation does not count such requests as constraint violations
    (``action_bounds_constrain = False``).  NaN or inf actions raise ``DataError``.

    ## Observation Space

    ``Box(-inf, inf, (n_x,), float64)``: the state x(k) (the policy is time-invariant).

    | Num | Observation (default system) | Min  | Max |
    |-----|------------------------------|------|-----|
    | 0   | position x1(k)               | -Inf | Inf |
    | 1   | velocity x2(k)               | -Inf | Inf |

    ## Rewards

    Minus the true stage cost ``x' Q x + u' R u`` of the step.

    ## Starting State

    ``x(0) ~ N(0, I)``; pass ``options={"initial_state": x0}`` to ``reset`` to fix it.

    ## Episode End

    Truncated after ``horizon`` steps (default 40; the task itself has an infinite
    horizon); never terminated.

    ## Arguments

    ``gym.make("ioc_envs/LQR-v0", A=..., B=..., Q=..., R=..., structure="diagonal", horizon=40)``
    — see :class:`LQRParams`.

    ## Version History

    * v0: initial version.  Its action box was unbounded at first and is now ``±ACTION_LIMIT``;
      no expert, demonstration or evaluated behaviour comes near it, so no result changes.
    """

    params_class = LQRParams
    action_bounds_constrain = False

    def _action_space(self) -> spaces.Box:
        return spaces.Box(-ACTION_LIMIT, ACTION_LIMIT, shape=(self.problem.n_u,), dtype=np.float64)

    def _cost_expression(self, x, u, u_prev, s):
        """The true stage cost x'Qx + u'Ru."""
        _, _, Q, R = self.params.matrices()
        return ca.bilin(ca.DM(Q), x, x) + ca.bilin(ca.DM(R), u, u)
