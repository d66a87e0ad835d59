"""The problem specification handed to every estimator (DESIGN.md §3).

A :class:`ProblemSpec` describes a *family* of finite-horizon optimal control problems

.. math::

    \\min_{V, Z} \\; \\theta^T \\phi(V, Z) \\quad \\text{s.t.} \\quad
    z_{k+1} = f(z_k, v_k),\\; g(z_k, v_k) \\le 0,\\; k = 0..T-1,\\; z_0 = z(0)   \\tag{P2-2}

with inputs :math:`V = (v_0, ..., v_{T-1})` and states :math:`Z = (z_0, ..., z_T)`.  It holds
everything an estimator may know — dimensions, dynamics, the feature map, parameter names,
the normalisation that removes the scale ambiguity of :math:`\\theta`, known constraints and
bounds — and **never** the true parameters, which live with the environment.

Dynamics, features and constraints are Python callables evaluated once on CasADi symbols,
so estimators get exact derivatives (see :mod:`ioc_envs.core.condensed`).  The same constructor
is used by the built-in environments and by users who bring their own system::

    import casadi as ca
    from ioc_envs import ProblemSpec, Normalization

    def f(x, u):                       # x: (2, 1), u: (1, 1) CasADi symbols
        return ca.vertcat(x[0] + x[1], x[1] + u[0])

    def stage(x, u):                   # one feature per parameter
        return ca.vertcat(x[0] ** 2, x[1] ** 2, u[0] ** 2)

    spec = ProblemSpec.from_stage_cost(
        name="my-double-integrator", n_x=2, n_u=1, horizon=20, dynamics=f,
        stage_features=stage, param_names=("q1", "q2", "r"),
        normalization=Normalization.fix("r"), input_bounds=([-1.0], [1.0]))
    demo = spec.trajectory(states, inputs)   # your recorded data -> a Trajectory

**Stage form on a lifted state.**  Estimators built on stage costs (shortest-path IOC, P1)
need :math:`\\theta^T\\phi = \\sum_k \\theta^T\\phi_s(x_k, u_k)`.  A cost that couples
consecutive steps, e.g. the input increments :math:`\\sum_{k\\ge1}(v_k - v_{k-1})^2` of P2 §6.1,
is not of this form in :math:`x`, but it is on an augmented state that remembers what the
cost couples.  A spec may declare such an equivalent form as its ``stage_form``
(:class:`StageForm`): dynamics and stage features on the lifted state
:math:`\\tilde x = (x, a)` (the original state first, then memory coordinates :math:`a`, e.g.
the previous input) whose stage costs sum to the same objective for every input sequence,
and the maps that lift recorded data and initial states.  The spec builds the lifted
problem, :attr:`ProblemSpec.lifted_spec`, with its own parameter names, normalisation,
bounds and constraints, and checks the identity on random inputs.  Estimators that need
stage costs fit the lifted spec on lifted data and report :math:`\\theta` in the original
parameter order (see :mod:`methods.base`); ``ioc_envs/ConstrainedLQ-v0`` is the example::

    form = StageForm(n_x=4, dynamics=lambda z, u: ca.vertcat(f(z[:2], u), u[0], 1.0),
                     stage_features=lambda z, u: ca.vertcat(z[0] ** 2, z[1] ** 2, z[3] * (u[0] - z[2]) ** 2,
                                                            u[0] ** 2),
                     lift=lift, lift_initial=lambda x0: np.r_[x0, 0.0, 0.0])
    spec = ProblemSpec(..., features=increment_features, stage_form=form)
"""

from __future__ import annotations

import dataclasses
import functools
import math
from collections.abc import Callable, Sequence
from typing import TYPE_CHECKING, Any

import numpy as np

from ioc_envs.data.trajectory import Trajectory, as_trajectory, is_trajectory
from ioc_envs.errors import DataError, SpecError

if TYPE_CHECKING:  # heavy symbolic machinery is built lazily
    from ioc_envs.core.condensed import CondensedProblem
    from ioc_envs.core.nonsmooth import AbsSplit
    from ioc_envs.core.ocp import OptimalControlProblem

__all__ = ["Normalization", "ProblemSpec", "StageForm"]

#: Key of the ``infos`` entry that tags a trajectory with the spec that made it.
PROBLEM_TAG = "problem"


@dataclasses.dataclass(frozen=True)
class Normalization:
    """Linear normalisation :math:`\\sum_i c_i \\theta_i = \\text{value}` of the parameters.

    A cost :math:`\\theta^T\\phi` and :math:`\\mu\\theta^T\\phi` (:math:`\\mu > 0`) have the
    same minimisers, so estimators fix the scale, e.g. one parameter to 1 (P2 §6.1) or
    trace(R) = 1.

    Parameters
    ----------
    weights : tuple of (str, float)
        Parameter names and their coefficients :math:`c_i`.
    value : float
        Right-hand side.
    """

    weights: tuple[tuple[str, float], ...]
    value: float = 1.0

    def __post_init__(self):
        if not self.weights:
            raise SpecError("Normalization needs at least one weighted parameter")
        if not all(math.isfinite(c) and c != 0 for _, c in self.weights):
            raise SpecError(f"Normalization weights must be finite and non-zero: {self.weights}")
        if not (math.isfinite(self.value) and self.value > 0):
            raise SpecError(f"Normalization value must be finite and positive, got {self.value}")

    @classmethod
    def fix(cls, name: str, value: float = 1.0) -> Normalization:
        """Fix parameter ``name`` to ``value`` (the normalisation of P2 §6.1)."""
        return cls(((name, 1.0),), float(value))

    @classmethod
    def unit_sum(cls, names: Sequence[str], value: float = 1.0) -> Normalization:
        """Fix the sum of the named parameters, e.g. trace(R) = 1."""
        return cls(tuple((n, 1.0) for n in names), float(value))

    @property
    def fixed_parameter(self) -> str | None:
        """Name of the single fixed parameter, or None for a general linear normalisation."""
        return self.weights[0][0] if len(self.weights) == 1 else None

    def coefficients(self, param_names: Sequence[str]) -> np.ndarray:
        """The coefficient vector :math:`c` in the order of ``param_names``."""
        c = np.zeros(len(param_names))
        for name, coef in self.weights:
            c[list(param_names).index(name)] = coef
        return c

    def apply(self, theta: np.ndarray, param_names: Sequence[str]) -> np.ndarray:
        """Rescale ``theta`` by a positive factor so that it satisfies the normalisation.

        Raises
        ------
        DataError
            If :math:`c^T\\theta \\le 0`, where no positive rescaling exists.
        """
        s = float(self.coefficients(param_names) @ theta)
        if not s > 0:
            raise DataError(f"cannot normalise theta={theta}: c^T theta = {s} is not positive")
        return np.asarray(theta, dtype=float) * (self.value / s)


def _as_bounds(bounds, n: int, what: str) -> tuple[np.ndarray, np.ndarray] | None:
    if bounds is None:
        return None
    try:
        lo, hi = (np.asarray(b, dtype=float).reshape(-1) for b in bounds)
    except (TypeError, ValueError) as exc:
        raise SpecError(f"{what} must be a pair (lower, upper) of length-{n} arrays") from exc
    if lo.shape != (n,) or hi.shape != (n,):
        raise SpecError(f"{what} must be a pair of length-{n} arrays, got {lo.shape}, {hi.shape}")
    if np.isnan(lo).any() or np.isnan(hi).any() or (lo > hi).any():
        raise SpecError(f"{what} must satisfy lower <= upper without NaN: {lo}, {hi}")
    return lo, hi


def _as_psd_blocks(blocks, names: tuple[str, ...]) -> tuple:
    try:
        blocks = tuple((str(label), tuple(tuple(str(v) for v in row) for row in matrix)) for label, matrix in blocks)
    except (TypeError, ValueError) as exc:
        raise SpecError(f"psd_blocks must be pairs (name, square matrix of parameter names): {exc}") from None
    for label, matrix in blocks:
        size = len(matrix)
        if size == 0 or any(len(row) != size for row in matrix):
            raise SpecError(f"psd block {label!r} must be a non-empty square matrix of names")
        if any(matrix[a][b] != matrix[b][a] for a in range(size) for b in range(size)):
            raise SpecError(f"psd block {label!r} must be symmetric (the same name at (a, b) and (b, a))")
        unknown = sorted({v for row in matrix for v in row} - set(names))
        if unknown:
            raise SpecError(f"psd block {label!r} refers to unknown parameters {unknown}")
    return blocks


@dataclasses.dataclass(frozen=True, eq=False)
class StageForm:
    """An equivalent stage-cost form of a problem's objective on a lifted state.

    The lifted state is :math:`\\tilde x = (x, a)`: the original state in the first ``n_x``
    coordinates, then memory coordinates :math:`a` (e.g. the previous input).  For every
    initial state :math:`x_0` and input sequence :math:`V` the lifted dynamics, rolled out from
    ``lift_initial(x0)`` under the same inputs, visit the states ``lift(X, V)``, and the
    lifted stage features summed over the horizon (plus terminal features) equal the
    original features :math:`\\phi(X, V)`; so both problems have the same optimal inputs and
    equivalent KKT conditions.  The spec builds the lifted problem itself
    (:attr:`ProblemSpec.lifted_spec`): parameter names, normalisation, parameter bounds,
    input bounds and the horizon are the original ones, and so are the constraints (on the
    first ``n_x`` coordinates), which keeps them consistent by construction; the identity is
    checked numerically when the spec is built.

    Parameters
    ----------
    n_x : int
        Dimension of the lifted state (at least the original ``n_x``).
    dynamics : callable
        Lifted dynamics ``f(x_lifted, u) -> x_lifted_next`` on CasADi symbols; its first
        ``n_x`` outputs are the original dynamics.
    stage_features : callable
        ``phi_s(x_lifted, u)``, one entry per parameter (as :meth:`ProblemSpec.from_stage_cost`).
    lift : callable
        ``lift(states, inputs) -> lifted_states``: recorded states (T'+1, n_x) and inputs
        (T', n_u) of a trajectory that starts at step 0, T' <= horizon, to lifted states
        (T'+1, n_x lifted) whose first ``n_x`` columns are ``states``.
    lift_initial : callable
        ``lift_initial(x0) -> lifted_x0``.
    terminal_features : callable, optional
        ``phi_T(x_lifted)`` at the final state.

    Notes
    -----
    Data are lifted as trajectories from step 0 (memory from ``lift_initial``): a segment cut
    from the middle of a demonstration does not carry what it should remember (e.g. the
    input before it); fit whole demonstrations or their prefixes.
    """

    n_x: int
    dynamics: Callable[[Any, Any], Any]
    stage_features: Callable[[Any, Any], Any]
    lift: Callable[[np.ndarray, np.ndarray], np.ndarray]
    lift_initial: Callable[[np.ndarray], np.ndarray]
    terminal_features: Callable[[Any], Any] | None = None

    def lift_state(self, x0) -> np.ndarray:
        """The lifted initial state (n_x lifted,) of ``x0``."""
        lifted = np.asarray(self.lift_initial(np.asarray(x0, dtype=float).reshape(-1)), dtype=float).reshape(-1)
        if lifted.shape != (self.n_x,):
            raise SpecError(f"stage form: lift_initial returned shape {lifted.shape}, expected ({self.n_x},)")
        return lifted

    def lift_trajectory(self, states: np.ndarray, inputs: np.ndarray) -> np.ndarray:
        """Lifted states (T'+1, n_x lifted) of recorded ``states`` (T'+1, n_x) and ``inputs`` (T', n_u).

        Raises
        ------
        SpecError
            If ``lift`` returns the wrong shape or changes the original state coordinates.
        """
        states = np.asarray(states, dtype=float)
        lifted = np.asarray(self.lift(states, np.asarray(inputs, dtype=float)), dtype=float)
        if lifted.shape != (len(states), self.n_x):
            raise SpecError(f"stage form: lift returned shape {lifted.shape}, expected ({len(states)}, {self.n_x})")
        if not np.array_equal(lifted[:, : states.shape[1]], states):
            raise SpecError(f"stage form: the first {states.shape[1]} lifted coordinates must be the original states")
        return lifted


@dataclasses.dataclass(frozen=True, eq=False)
class ProblemSpec:
    """Immutable specification of a parametric finite-horizon optimal control problem.

    Parameters
    ----------
    name : str
        Identifier, e.g. ``"ioc_envs/ConstrainedLQ-v0[linear]"``; it tags trajectories.
    n_x, n_u : int
        State and input dimension.
    horizon : int
        Number of input steps :math:`T`; trajectories have :math:`T+1` states.
    dynamics : callable
        ``f(x, u) -> x_next`` on CasADi column vectors (P2-1).
    param_names : tuple of str
        Names of the objective parameters :math:`\\theta`, in order.
    features : callable, optional
        Trajectory feature map ``phi(X, U)`` with ``X`` of shape (T+1, n_x) and ``U`` of
        shape (T, n_u) (CasADi), returning one entry per parameter.  Give either this or
        ``stage_features`` (see :meth:`from_stage_cost`).
    stage_features, terminal_features : callable, optional
        Stage features ``phi_s(x, u)`` summed over k = 0..T-1, and terminal features
        ``phi_T(x)`` at k = T, for objectives that are a sum of stage costs.
    normalization : Normalization, optional
        Removes the scale ambiguity of :math:`\\theta`.
    param_lower : sequence of float, optional
        Lower bounds of the admissible parameters (``-inf`` for unbounded); e.g. 0 for
        weights of squared features.
    dt : float
        Sampling time in seconds.
    constraints : callable, optional
        Stage constraints ``g(x, u) <= 0`` imposed for k = 0..T-1.
    input_bounds, state_bounds : pair of arrays, optional
        Box bounds; state bounds apply to :math:`z_1..z_T`.
    observe_previous_input, observe_time : bool
        Observation layout of the Gymnasium env and of trajectories: ``[x, u_{k-1}, k/T]``,
        which makes a cost that couples consecutive inputs on a fixed horizon Markov.
    psd_blocks : tuple of (str, matrix of str)
        Named symmetric matrices of parameters that must be positive semidefinite, e.g.
        ``(("Q", (("Q11", "Q12"), ("Q12", "Q22"))),)`` for a stage cost :math:`x^TQx` with
        features :math:`x_1^2, 2x_1x_2, x_2^2` (P1 §3-§4: :math:`Q \\succeq 0`).
    description : str
        One line for tables and ``ioc-bench envs``.
    env_id : str, optional
        Id of the registered Gymnasium env whose problem this is (set by the built-in envs;
        ``None`` for a spec built by hand).  Estimators that learn by interacting with the
        system (GAIL, AIRL, DAgger) make their environment with it.
    env_kwargs : mapping, optional
        Keyword arguments of ``env_id`` that define this problem family (system, horizon,
        bounds) — never the ground-truth keywords, so ``gymnasium.make(env_id, **env_kwargs)``
        has these dynamics, observations and initial states but the env's *default*
        objective.  Stored as a sorted tuple of ``(key, value)`` pairs.
    stage_form : StageForm, optional
        An equivalent stage-cost form of the objective on a lifted state, for estimators
        that need stage costs when ``features`` couples steps (e.g. input increments); the
        lifted problem is :attr:`lifted_spec`.
    """

    name: str
    n_x: int
    n_u: int
    horizon: int
    dynamics: Callable[[Any, Any], Any]
    param_names: tuple[str, ...]
    features: Callable[[Any, Any], Any] | None = None
    normalization: Normalization | None = None
    param_lower: tuple[float, ...] | None = None
    dt: float = 1.0
    constraints: Callable[[Any, Any], Any] | None = None
    input_bounds: tuple[np.ndarray, np.ndarray] | None = None
    state_bounds: tuple[np.ndarray, np.ndarray] | None = None
    stage_features: Callable[[Any, Any], Any] | None = None
    terminal_features: Callable[[Any], Any] | None = None
    observe_previous_input: bool = False
    observe_time: bool = False
    psd_blocks: tuple[tuple[str, tuple[tuple[str, ...], ...]], ...] = ()
    description: str = ""
    env_id: str | None = None
    env_kwargs: tuple[tuple[str, Any], ...] = ()
    stage_form: StageForm | None = None

    def __post_init__(self):
        for field in ("n_x", "n_u", "horizon"):
            value = getattr(self, field)
            if not (isinstance(value, (int, np.integer)) and value > 0):
                raise SpecError(f"{field} must be a positive integer, got {value!r}")
        if not (math.isfinite(self.dt) and self.dt > 0):
            raise SpecError(f"dt must be a positive number, got {self.dt!r}")
        names = tuple(self.param_names)
        if not names or len(set(names)) != len(names):
            raise SpecError(f"param_names must be non-empty and unique, got {names}")
        object.__setattr__(self, "param_names", names)
        if (self.features is None) == (self.stage_features is None):
            raise SpecError("give exactly one of `features` and `stage_features`")
        if self.terminal_features is not None and self.stage_features is None:
            raise SpecError("`terminal_features` needs `stage_features`")
        if self.normalization is not None:
            unknown = [n for n, _ in self.normalization.weights if n not in names]
            if unknown:
                raise SpecError(f"normalization refers to unknown parameters {unknown}")
        if self.param_lower is not None:
            lower = tuple(float(v) for v in self.param_lower)
            if len(lower) != len(names) or any(math.isnan(v) for v in lower):
                raise SpecError(f"param_lower must hold {len(names)} numbers, got {lower}")
            object.__setattr__(self, "param_lower", lower)
        object.__setattr__(self, "psd_blocks", _as_psd_blocks(self.psd_blocks, names))
        object.__setattr__(self, "input_bounds", _as_bounds(self.input_bounds, self.n_u, "input_bounds"))
        object.__setattr__(self, "state_bounds", _as_bounds(self.state_bounds, self.n_x, "state_bounds"))
        if self.env_id is None and self.env_kwargs:
            raise SpecError("env_kwargs need an env_id")
        if self.env_id is not None and not isinstance(self.env_id, str):
            raise SpecError(f"env_id must be a string, got {self.env_id!r}")
        object.__setattr__(self, "env_kwargs", tuple(sorted(dict(self.env_kwargs).items())))
        self.condensed  # build the symbolic problem now: malformed callables fail here
        if self.stage_form is not None:
            self._check_stage_form()

    # ------------------------------------------------------------------ constructors
    @classmethod
    def from_stage_cost(cls, *, stage_features, terminal_features=None, **kwargs) -> ProblemSpec:
        """Build a spec whose objective is :math:`\\sum_k \\theta^T\\phi_s(x_k,u_k) + \\theta^T\\phi_T(x_T)`.

        All other keyword arguments are those of :class:`ProblemSpec`.
        """
        return cls(stage_features=stage_features, terminal_features=terminal_features, **kwargs)

    def _check_stage_form(self, draws: int = 3) -> None:
        """The lifted spec builds, and the stage form is the same objective on random inputs (fixed seed)."""
        form = self.stage_form
        if not isinstance(form, StageForm):
            raise SpecError(f"stage_form must be a StageForm, got {type(form).__name__}")
        if not (isinstance(form.n_x, (int, np.integer)) and form.n_x >= self.n_x):
            raise SpecError(f"a stage form's state extends the original one: n_x {form.n_x!r} < {self.n_x}")
        lifted, rng = self.lifted_spec, np.random.default_rng(0)
        for _ in range(draws):
            x0 = 0.5 * rng.standard_normal(self.n_x)
            inputs = 0.5 * rng.standard_normal((self.horizon, self.n_u))
            v, z0 = inputs.reshape(-1), form.lift_state(x0)
            states = form.lift_trajectory(self.rollout(x0, inputs), inputs)
            pairs = {"lifted states differ from the lifted dynamics' rollout": (states, lifted.rollout(z0, inputs)),
                     "summed lifted stage features differ from the features":
                         (np.asarray(lifted.condensed.phi(v, z0)), np.asarray(self.condensed.phi(v, x0)))}
            for what, (a, b) in pairs.items():
                if np.isfinite(b).all() and not np.allclose(a, b, rtol=1e-9, atol=1e-9):
                    raise SpecError(f"the stage form of {self.name} is not equivalent: the {what} "
                                    f"(by {np.abs(a - b).max():.3g} on random inputs)")

    # ------------------------------------------------------------------ derived objects
    @functools.cached_property
    def condensed(self) -> CondensedProblem:
        """Compiled CasADi functions of the problem condensed in the inputs (exact derivatives)."""
        from ioc_envs.core.condensed import CondensedProblem

        return CondensedProblem(self)

    @functools.cached_property
    def abs_split(self) -> AbsSplit | None:
        """The stage features split into :math:`h + D|c|` (:func:`ioc_envs.core.nonsmooth.split_abs`),
        computed once; None without stage features."""
        if self.stage_features is None:
            return None
        from ioc_envs.core.nonsmooth import split_abs

        return split_abs(self.stage_features, self.n_x, self.n_u)

    @functools.cached_property
    def lifted_spec(self) -> ProblemSpec | None:
        """The stage-cost spec of :attr:`stage_form` on the lifted state (None without one).

        Dynamics and features from the stage form; horizon, sampling time, parameter names,
        normalisation, parameter bounds, PSD blocks and input bounds from this spec; its
        constraints and state bounds act on the first ``n_x`` lifted coordinates.
        """
        form = self.stage_form
        if form is None:
            return None
        n, extra = self.n_x, form.n_x - self.n_x
        state_bounds = None
        if self.state_bounds is not None:
            lo, hi = self.state_bounds
            state_bounds = (np.r_[lo, np.full(extra, -np.inf)], np.r_[hi, np.full(extra, np.inf)])
        constraints = None if self.constraints is None else (lambda x, u: self.constraints(x[:n], u))
        return ProblemSpec.from_stage_cost(
            name=f"{self.name}[stage form]", n_x=form.n_x, n_u=self.n_u, horizon=self.horizon, dt=self.dt,
            dynamics=form.dynamics, stage_features=form.stage_features, terminal_features=form.terminal_features,
            param_names=self.param_names, normalization=self.normalization, param_lower=self.param_lower,
            psd_blocks=self.psd_blocks, constraints=constraints, input_bounds=self.input_bounds,
            state_bounds=state_bounds, description=f"stage form of {self.name} on a lifted state")

    @functools.cached_property
    def ocp(self) -> OptimalControlProblem:
        """The forward solver of (P2-2) for a given parameter vector (shared by experts and plans)."""
        from ioc_envs.core.ocp import OptimalControlProblem

        return OptimalControlProblem(self)

    @property
    def n_params(self) -> int:
        return len(self.param_names)

    @property
    def properties(self) -> frozenset[str]:
        """Problem-class tags, e.g. ``{"linear-dynamics", "quadratic-cost", ...}``.

        Estimators declare the tags they require; see :mod:`methods.base`.
        """
        return self.condensed.properties

    @property
    def obs_dim(self) -> int:
        return self.n_x + self.n_u * self.observe_previous_input + int(self.observe_time)

    def lower_bounds(self) -> np.ndarray:
        """Lower bounds of the admissible parameters (``-inf`` where unbounded)."""
        if self.param_lower is None:
            return np.full(self.n_params, -np.inf)
        return np.array(self.param_lower)

    def inadmissibility(self, theta, *, tol: float = 1e-8) -> str | None:
        """Why ``theta`` is outside the admissible set, or None if it is inside.

        Admissible: finite, every entry at or above :meth:`lower_bounds` and every PSD block
        positive semidefinite, both to ``tol`` relative to the largest entry of ``theta`` (the
        cost's scale is arbitrary).
        """
        theta = np.asarray(theta, dtype=float).reshape(-1)
        if theta.shape != (self.n_params,) or not np.isfinite(theta).all():
            return f"theta must be {self.n_params} finite numbers, got {theta}"
        slack = tol * max(float(np.abs(theta).max()), 1e-300)
        below = [f"{n} = {v:.3g} < {lo:.3g}" for n, v, lo in zip(self.param_names, theta, self.lower_bounds())
                 if v < lo - slack]
        indefinite = [f"{label} has eigenvalue {np.linalg.eigvalsh(M).min():.3g}"
                      for label, M in self.psd_matrices(theta).items() if np.linalg.eigvalsh(M).min() < -slack]
        wrong = below + [f"{text} (must be positive semidefinite)" for text in indefinite]
        return "; ".join(wrong) if wrong else None

    def project_params(self, theta) -> np.ndarray:
        """The nearest admissible parameter vector: PSD blocks by eigenvalue clipping, the other
        entries clipped to :meth:`lower_bounds`.

        Estimators use it on solver output, whose round-off leaves bounded weights at about
        -1e-9 (which a forward solver rightly refuses, e.g. a negative weight on |u|).
        """
        theta = np.array(theta, dtype=float)
        index = {name: i for i, name in enumerate(self.param_names)}
        in_blocks = np.zeros(self.n_params, dtype=bool)
        for _, matrix in self.psd_blocks:
            idx = np.array([[index[v] for v in row] for row in matrix])
            vals, vecs = np.linalg.eigh(theta[idx])
            theta[idx] = (vecs * np.maximum(vals, 0.0)) @ vecs.T
            in_blocks[idx.ravel()] = True
        theta[~in_blocks] = np.maximum(theta[~in_blocks], self.lower_bounds()[~in_blocks])
        return theta

    def psd_matrices(self, theta: np.ndarray) -> dict[str, np.ndarray]:
        """The :attr:`psd_blocks` as numeric matrices for a parameter vector."""
        index = {n: i for i, n in enumerate(self.param_names)}
        theta = np.asarray(theta, dtype=float)
        return {label: np.array([[theta[index[v]] for v in row] for row in matrix])
                for label, matrix in self.psd_blocks}

    def theta_vector(self, params: dict[str, Any]) -> np.ndarray:
        """Parameter vector in ``param_names`` order from a dict of named values."""
        missing = [n for n in self.param_names if n not in params]
        if missing:
            raise DataError(f"parameters {missing} missing for {self.name}")
        return np.array([float(np.asarray(params[n]).reshape(())) for n in self.param_names])

    # ------------------------------------------------------------------ numerics
    def step(self, x: np.ndarray, u: np.ndarray) -> np.ndarray:
        """One step of the dynamics (P2-1), numerically."""
        return np.asarray(self.condensed.step(x, u)).reshape(self.n_x)

    def rollout(self, x0: np.ndarray, inputs: np.ndarray) -> np.ndarray:
        """States (T'+1, n_x) from ``x0`` under ``inputs`` (T', n_u), any length T'."""
        inputs = np.asarray(inputs, dtype=float).reshape(-1, self.n_u)
        return self.condensed.rollout(np.asarray(x0, dtype=float).reshape(self.n_x), inputs)

    # ------------------------------------------------------------------ data
    def observation(self, x: np.ndarray, u_prev: np.ndarray, k: int) -> np.ndarray:
        """One observation ``[x_k, u_{k-1}, k/T]`` (the parts the layout enables)."""
        parts = [np.asarray(x, dtype=float).reshape(self.n_x)]
        if self.observe_previous_input:
            parts.append(np.asarray(u_prev, dtype=float).reshape(self.n_u))
        if self.observe_time:
            parts.append(np.array([k / self.horizon]))
        return np.concatenate(parts)

    def parse_observation(self, obs) -> tuple[np.ndarray, np.ndarray, int]:
        """Inverse of :meth:`observation`: ``(x_k, u_{k-1}, k)`` of one observation.

        Raises
        ------
        DataError
            Wrong length, non-finite entries, or a layout without the elapsed time (then the
            step k of a finite-horizon problem cannot be read from an observation).
        """
        obs = np.asarray(obs, dtype=float).reshape(-1)
        if obs.shape != (self.obs_dim,) or not np.isfinite(obs).all():
            raise DataError(f"{self.name}: an observation is {self.obs_dim} finite numbers, got {obs}")
        if not self.observe_time:
            raise DataError(f"{self.name} does not observe the elapsed time; k is unknown")
        u_prev = obs[self.n_x: self.n_x + self.n_u] if self.observe_previous_input else np.zeros(self.n_u)
        return obs[: self.n_x], u_prev, int(round(obs[-1] * self.horizon))

    def observe(self, states: np.ndarray, inputs: np.ndarray) -> np.ndarray:
        """Observations of a whole trajectory, k = 0..T' (vectorised :meth:`observation`)."""
        states, inputs = self._check_arrays(states, inputs)
        parts = [states]
        if self.observe_previous_input:
            parts.append(np.vstack([np.zeros((1, self.n_u)), inputs]))
        if self.observe_time:
            parts.append(np.arange(len(states), dtype=float)[:, None] / self.horizon)
        return np.hstack(parts)

    def trajectory(self, states: np.ndarray, inputs: np.ndarray) -> Trajectory:
        """Build a :class:`~ioc_envs.data.trajectory.Trajectory` (``imitation``'s fields) from physical data.

        Parameters
        ----------
        states : array_like, shape (T+1, n_x)
        inputs : array_like, shape (T, n_u)
        """
        obs = self.observe(states, inputs)
        infos = np.array([{PROBLEM_TAG: self.name} for _ in range(len(obs) - 1)])
        return Trajectory(obs=obs, acts=np.asarray(inputs, dtype=float).reshape(-1, self.n_u),
                          infos=infos, terminal=True)

    def states(self, traj: Trajectory) -> np.ndarray:
        """Physical states (T+1, n_x) of a trajectory of this problem."""
        return np.asarray(self._check_trajectory(traj).obs, dtype=float)[:, : self.n_x]

    def inputs(self, traj: Trajectory) -> np.ndarray:
        """Physical inputs (T, n_u) of a trajectory of this problem."""
        return np.asarray(self._check_trajectory(traj).acts, dtype=float).reshape(-1, self.n_u)

    def unpack(self, demos: Sequence[Trajectory], *, exact_horizon: bool = False,
               dynamics_tol: float | None = 1e-6) -> list[tuple[np.ndarray, np.ndarray]]:
        """Validate demonstrations and return their ``(states, inputs)`` arrays.

        Parameters
        ----------
        demos : sequence of Trajectory
            Non-empty list of trajectories of this problem (``ioc_envs``' or ``imitation``'s type).
        exact_horizon : bool
            Require exactly ``horizon`` inputs per trajectory (finite-horizon estimators).
        dynamics_tol : float or None
            Maximum allowed :math:`\\|x_{k+1} - f(x_k,u_k)\\|_\\infty / (1 + \\|x\\|_\\infty)`;
            catches data from another system.  ``None`` skips the check (process noise).

        Raises
        ------
        DataError
            Empty list, wrong type or shape, non-finite values, a trajectory tagged with
            another problem, or states that do not follow the dynamics.
        """
        if is_trajectory(demos):
            demos = [demos]
        if not isinstance(demos, Sequence) or len(demos) == 0:
            raise DataError(f"{self.name}: expected a non-empty list of trajectories, got {demos!r:.80}")
        out = []
        for i, traj in enumerate(demos):
            try:
                states, inputs = self.states(traj), self.inputs(traj)
            except DataError as exc:
                raise DataError(f"demonstration {i}: {exc}") from None
            if exact_horizon and len(inputs) != self.horizon:
                raise DataError(f"demonstration {i}: {self.name} needs exactly {self.horizon} inputs, "
                                f"got {len(inputs)}")
            if dynamics_tol is not None:
                pred = self.condensed.step_many(states[:-1], inputs)
                err = np.max(np.abs(pred - states[1:]) / (1.0 + np.abs(states[1:])))
                if err > dynamics_tol:
                    raise DataError(f"demonstration {i}: states do not follow the dynamics of {self.name} "
                                    f"(relative residual {err:.2e} > {dynamics_tol:g}); is it from another "
                                    "problem? Pass dynamics_tol=None for data with process noise.")
            out.append((states, inputs))
        return out

    def _check_arrays(self, states, inputs) -> tuple[np.ndarray, np.ndarray]:
        try:
            states = np.asarray(states, dtype=float)
            inputs = np.asarray(inputs, dtype=float)
        except (TypeError, ValueError) as exc:
            raise DataError(f"states and inputs must be numeric arrays: {exc}") from None
        if inputs.ndim == 1 and self.n_u == 1:
            inputs = inputs[:, None]
        if states.ndim != 2 or states.shape[1] != self.n_x:
            raise DataError(f"states must have shape (T+1, {self.n_x}), got {states.shape}")
        if inputs.ndim != 2 or inputs.shape[1] != self.n_u or len(inputs) != len(states) - 1:
            raise DataError(f"inputs must have shape ({len(states) - 1}, {self.n_u}) for "
                            f"{len(states)} states, got {inputs.shape}")
        if len(inputs) == 0:
            raise DataError("a trajectory needs at least one input")
        if not (np.isfinite(states).all() and np.isfinite(inputs).all()):
            raise DataError("states and inputs must be finite (found NaN or inf)")
        return states, inputs

    def _check_trajectory(self, traj) -> Trajectory:
        traj = as_trajectory(traj)
        obs, acts = np.asarray(traj.obs), np.asarray(traj.acts)
        if obs.ndim != 2 or obs.shape[1] != self.obs_dim:
            raise DataError(f"{self.name} observations have {self.obs_dim} columns, got shape "
                            f"{obs.shape}; is this a trajectory of another problem?")
        if traj.infos is not None and len(traj.infos) and isinstance(traj.infos[0], dict):
            tag = traj.infos[0].get(PROBLEM_TAG)
            if tag is not None and tag != self.name:
                raise DataError(f"trajectory of problem {tag!r} given to {self.name!r}")
        self._check_arrays(obs[:, : self.n_x], acts.reshape(len(acts), -1) if acts.ndim else acts)
        return traj
