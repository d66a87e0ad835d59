"""The base classes of the built-in problems: demonstrators, the exact expert and the env parameters.

Every environment module defines a frozen dataclass deriving from :class:`EnvParams`: its
fields are the env's keyword arguments (ground truth included, with the thesis' defaults),
and its methods give the problem spec (never the truth), the true parameters, the exact
expert, the initial-state distribution, true stage costs and the demonstrations of the
synthetic humans.  The Gymnasium env class of the same module takes the same keywords.

Demonstrators (DESIGN.md §4): ``demonstrator="exact"`` (the default) records the exact
expert, the estimators' own model class; ``demonstrator="misspecified"`` records the env's
misspecified synthetic human, whose behaviour no member of the spec's family reproduces, so
that a benchmark is not an "inverse crime".  Each env module documents its misspecified
demonstrator; the ground truth (and the reference of the metrics) stays the env's truth.
"""

from __future__ import annotations

import abc
import dataclasses
import functools
import math
from typing import ClassVar

import numpy as np

from ioc_envs.core.constraints import LinearConstraint
from ioc_envs.core.plan import Plan
from ioc_envs.core.problem import ProblemSpec
from ioc_envs.data.trajectory import Trajectory, TrajectoryWithRew
from ioc_envs.errors import ConfigError, DataError

__all__ = ["DEMONSTRATORS", "Demonstrator", "EnvParams", "Expert", "check_count"]

#: names of the demonstrators every env offers (:meth:`EnvParams.demonstrator`)
DEMONSTRATORS = ("exact", "misspecified")


class Demonstrator(abc.ABC):
    """A synthetic human that records demonstrations (the exact expert or a misspecified one)."""

    @abc.abstractmethod
    def record(self, x0) -> Plan:
        """The noise-free behaviour a demonstration records from the nominal initial state ``x0``."""

    def policy(self, x) -> np.ndarray:
        """Its input (n_u,) at state ``x``, for envs whose noise model acts in closed loop
        (``LQR-v0``: u_k = policy(x_k) + noise); demonstrators of other envs need not have one.

        Raises
        ------
        ConfigError
            If the demonstrator has no feedback policy.
        """
        raise ConfigError(f"{type(self).__name__} has no feedback policy; closed-loop demonstrations need one")


class Expert(Demonstrator):
    """The exact optimal controller of a problem for its true parameters.

    Parameters
    ----------
    problem : ProblemSpec
    theta : ndarray
        True parameter vector (spec order).
    """

    def __init__(self, problem: ProblemSpec, theta: np.ndarray):
        self.problem, self._theta = problem, np.asarray(theta, dtype=float)

    def plan(self, x0) -> Plan:
        """Optimal open-loop plan (P2-2) from ``x0``."""
        return self.problem.ocp.solve(self._theta, x0)

    def act(self, obs) -> np.ndarray:
        """The exact optimal input (n_u,) at an observation ``[x_k, u_{k-1}, k/T]``.

        The first input of the optimal plan of the remaining problem from step k (see
        :mod:`ioc_envs.core.tail`), so the expert is a time-varying feedback law that is optimal
        from any state, on or off its own trajectories (what DAgger queries).  Along the
        plan from ``x0`` it reproduces ``plan(x0).inputs[k]``.

        Raises
        ------
        DataError
            Malformed observation, or k outside ``0..T-1``.
        SolveError
            The remaining problem cannot be solved.
        """
        from ioc_envs.core.tail import tail_problem  # CasADi: loaded by a query, not by the env listings

        x, u_prev, k = self.problem.parse_observation(obs)
        if k == 0:
            return self.plan(x).inputs[0]
        return tail_problem(self.problem, k).ocp.solve(self._theta, np.r_[x, u_prev]).inputs[0]

    def record(self, x0) -> Plan:
        """The plan a demonstration records from ``x0``: :meth:`plan` unless an env records
        a longer window than it plans (infinite-horizon experts)."""
        return self.plan(x0)


@dataclasses.dataclass(frozen=True)
class EnvParams(abc.ABC):
    """Base of the per-env parameter dataclasses (fields = env keyword arguments)."""

    env_id: ClassVar[str]
    #: fields holding the ground truth; every other field defines the problem family
    truth_fields: ClassVar[tuple[str, ...]]
    #: the data kinds (:mod:`ioc_envs.data.kinds`) the env's synthetic humans generate
    data_kinds: ClassVar[tuple[str, ...]] = ("demonstrations",)

    @classmethod
    def from_kwargs(cls, **kwargs) -> EnvParams:
        """Build from env keyword arguments, with a clear error for unknown ones."""
        names = [f.name for f in dataclasses.fields(cls)]
        unknown = sorted(set(kwargs) - set(names))
        if unknown:
            raise ConfigError(f"{cls.env_id} got unknown keyword(s) {unknown}; valid: {names}")
        return cls(**kwargs)

    # -- to implement per env -------------------------------------------------------
    @abc.abstractmethod
    def build_spec(self) -> ProblemSpec:
        """The problem spec (no ground truth in it): it may read only :meth:`family_kwargs`, by
        which :meth:`spec` caches it."""

    @abc.abstractmethod
    def truth(self) -> dict[str, np.ndarray]:
        """True parameters by name (``{"theta": ...}``)."""

    @abc.abstractmethod
    def sample_initial_state(self, rng: np.random.Generator) -> np.ndarray:
        """One draw of the nominal initial state z(0)."""

    @abc.abstractmethod
    def stage_costs(self, states: np.ndarray, inputs: np.ndarray) -> np.ndarray:
        """True stage costs (T,) of a trajectory; rewards are their negatives."""

    @abc.abstractmethod
    def misspecified_demonstrator(self) -> Demonstrator:
        """The env's misspecified demonstrator (outside the spec's family, see its module)."""

    # -- shared behaviour -------------------------------------------------------------
    def spec(self) -> ProblemSpec:
        """The problem spec, built once per problem family (params that differ only in the
        truth share it; ``build_spec`` must read no truth field)."""
        return _cached_spec(self)

    def reset_state(self, options: dict | None, rng: np.random.Generator) -> np.ndarray:
        """Initial state of an env's ``reset``: ``options["initial_state"]`` if given, else a draw.

        Raises
        ------
        DataError
            If the given initial state is not ``n_x`` finite numbers.
        """
        x0 = (options or {}).get("initial_state")
        if x0 is None:
            return self.sample_initial_state(rng)
        n_x = self.spec().n_x
        x = np.asarray(x0, dtype=np.float64).reshape(-1)
        if x.shape != (n_x,) or not np.isfinite(x).all():
            raise DataError(f"initial_state must be {n_x} finite numbers, got {x0!r}")
        return x

    def family_kwargs(self) -> dict:
        """The env keyword arguments without the ground truth (the spec's ``env_kwargs``)."""
        return {f.name: getattr(self, f.name) for f in dataclasses.fields(self)
                if f.name not in self.truth_fields}

    def true_theta(self) -> np.ndarray:
        """True parameter vector in the spec's ``param_names`` order."""
        return np.asarray(self.truth()["theta"], dtype=float)

    def expert(self) -> Expert:
        """The exact expert for the true parameters."""
        return Expert(self.spec(), self.true_theta())

    def demonstrator(self, name: str = "exact") -> Demonstrator:
        """The demonstrator ``name`` of :data:`DEMONSTRATORS`: the exact expert or the misspecified one.

        Raises
        ------
        ConfigError
            For another name.
        """
        if name == "exact":
            return self.expert()
        if name == "misspecified":
            return self.misspecified_demonstrator()
        raise ConfigError(f"{self.env_id}: unknown demonstrator {name!r}; valid: {list(DEMONSTRATORS)}")

    def constraints_to_identify(self) -> tuple[LinearConstraint, ...]:
        """True stage constraints of the demonstrators that the spec does not state (ground truth).

        What constraint learning (P1 §2.2, P1-11) is to identify; constraints the spec states
        are known to every estimator and not among them.  Default: none.
        """
        return ()

    def cost_to_go(self, x) -> float:
        """True optimal cost from state ``x`` after an episode (ground truth).

        0 for a finite-horizon problem (the episode is the whole problem).  Envs whose expert
        optimises an infinite horizon (P1-2) return its value :math:`V^*(x)`, so that the cost
        of an episode plus ``cost_to_go`` of its last state is the true cost of behaving so
        and handing over to the optimal controller — at least the expert's, whatever the
        window (a behaviour cannot score below the expert by leaving its work to the tail).
        ``inf`` (the value of an infeasible problem) where the true constraints certainly admit
        no continuation from ``x``; a behaviour that ends there violates a true constraint.
        """
        return 0.0

    def demonstrations(self, n: int, *, seed: int | None, sigma_u: float = 0.0, sigma_x0: float = 0.0,
                       demonstrator: str = "exact", rewards: bool = False) -> list[Trajectory]:
        """Demonstrations of the noise model (P2-3).

        For each demonstration: z(0) from the initial-state distribution, the demonstrator's
        noise-free behaviour V from z(0) (the exact expert's plan by default), the recorded
        initial state x(0) = z(0) + sigma_x0 * eps (P2-3a), the recorded inputs
        U = V + sigma_u * eta (P2-3b), and the recorded states propagated from x(0) with U.
        Draws happen in this order for every level of noise and every demonstrator, so demos
        with the same seed share z(0), eps and eta across noise levels and demonstrators.

        ``rewards=True`` returns ``TrajectoryWithRew`` whose ``rews`` are minus the true stage
        costs (for RL code); they are ground truth, so estimators never get them.
        """
        n = check_count(n)
        sigma_u, sigma_x0 = _check_sigma(sigma_u, "sigma_u"), _check_sigma(sigma_x0, "sigma_x0")
        if not isinstance(rewards, bool):
            raise ConfigError(f"rewards must be True or False, got {rewards!r}")
        problem, source = self.spec(), self.demonstrator(demonstrator)
        rng = np.random.default_rng(seed)
        demos = []
        for _ in range(n):
            states, inputs = self._demonstration(problem, source, rng, sigma_u, sigma_x0)
            traj = problem.trajectory(states, inputs)
            if rewards:
                traj = TrajectoryWithRew(obs=traj.obs, acts=traj.acts, infos=traj.infos, terminal=True,
                                         rews=-self.stage_costs(states, inputs))
            demos.append(traj)
        return demos

    def _demonstration(self, problem: ProblemSpec, source, rng: np.random.Generator, sigma_u: float,
                       sigma_x0: float) -> tuple[np.ndarray, np.ndarray]:
        """Recorded (states, inputs) of one demonstration of the noise model (P2-3); envs with
        another noise model override it (see :meth:`demonstrations`)."""
        z0 = self.sample_initial_state(rng)
        plan = source.record(z0)
        x0 = z0 + sigma_x0 * rng.standard_normal(problem.n_x)                   # (P2-3a)
        inputs = plan.inputs + sigma_u * rng.standard_normal(plan.inputs.shape)  # (P2-3b)
        return problem.rollout(x0, inputs), inputs


class _Family:
    """Params keyed by their family (type and :meth:`EnvParams.family_kwargs`), which is all
    ``build_spec`` reads: params that differ only in the truth share one spec."""

    def __init__(self, p: EnvParams):
        self.params, self.key = p, (type(p), tuple(sorted(p.family_kwargs().items())))

    def __hash__(self):
        return hash(self.key)

    def __eq__(self, other):
        return isinstance(other, _Family) and self.key == other.key


@functools.lru_cache(maxsize=64)
def _family_spec(family: _Family) -> ProblemSpec:
    return family.params.build_spec()


def _cached_spec(p: EnvParams) -> ProblemSpec:
    return _family_spec(_Family(p))


def check_count(n) -> int:
    if not isinstance(n, (int, np.integer)) or isinstance(n, bool) or n < 1:
        raise ConfigError(f"the number of demonstrations must be a positive integer, got {n!r}")
    return int(n)


def _check_sigma(value, name: str) -> float:
    try:
        value = float(value)
    except (TypeError, ValueError):
        raise ConfigError(f"{name} must be a number, got {value!r}") from None
    if not (math.isfinite(value) and value >= 0):
        raise ConfigError(f"{name} must be finite and non-negative, got {value}")
    return value
