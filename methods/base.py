"""The one estimator interface (DESIGN.md §3).

An estimator is a dataclass whose fields are its configuration, with a registry ``name``,
the ``data_kind`` it learns from and the spec ``requires`` tags (problem classes, see
:attr:`ioc_envs.ProblemSpec.properties`) it needs.  ``fit(problem, data, *, seed=None)``
checks support, validates the data, times the fit and returns a :class:`FittedResult`,
which every evaluation uses in the same way: ``params``, ``status``, ``plan(x0)`` and/or
``policy``.

Writing a new estimator::

    @dataclasses.dataclass
    class MyMethod(Estimator):
        name: ClassVar[str] = "my-method"
        requires: ClassVar[frozenset[str]] = frozenset({"quadratic-cost"})
        step_size: float = 0.1                      # configuration

        def _fit(self, problem, demos, rng) -> FittedResult:
            ...
            return FittedResult(self.name, problem, {"theta": theta}, OPTIMAL)

and register it with :func:`methods.register` or the ``ioc_bench.estimators`` entry point.

**Stage forms.**  An estimator with ``uses_stage_form = True`` also fits a spec that lacks a
required tag if the spec declares an equivalent stage-cost form on a lifted state
(:class:`ioc_envs.StageForm`) that has it: :meth:`Estimator.stage_form_for` says when, and
in ``_fit`` :meth:`Estimator.fit_target` gives the lifted spec and the lifted data to work
on.  The result still belongs to the original problem — ``problem`` is the original spec,
``params["theta"]`` is in its (identical) parameter order, and ``plan(x0)`` solves the
original problem for the learned θ, whose optimal inputs are those of the lifted problem
from the lifted ``x0`` (for ``ConstrainedLQ-v0`` the original is an exact QP, the lifted cost
``s (u - p)^2`` is cubic) — and records the form in ``stage_form`` and
``diagnostics["stage_form"]``.
"""

from __future__ import annotations

import abc
import dataclasses
import functools
import time
from collections.abc import Sequence
from typing import Any, ClassVar

import numpy as np

from ioc_envs import ConfigError, ProblemSpec, SolveError, StageForm, UnsupportedProblemError
from ioc_envs.core.constraints import StageConstraint, with_stage_constraints
from ioc_envs.data import kinds as data_kinds

__all__ = ["OPTIMAL", "INACCURATE", "FAILED", "INFEASIBLE", "ILL_POSED", "INADMISSIBLE", "OK_STATUSES",
           "Estimator", "FittedResult"]

OPTIMAL = "optimal"
INACCURATE = "optimal_inaccurate"
FAILED = "failed"
INFEASIBLE = "infeasible"
#: the data do not determine the parameters (rank-deficient KKT system)
ILL_POSED = "ill_posed"
#: the estimate lies outside the spec's admissible set (a lower bound or a PSD block violated)
INADMISSIBLE = "inadmissible"
OK_STATUSES = frozenset({OPTIMAL, INACCURATE})


@dataclasses.dataclass
class FittedResult:
    """What every estimator returns.

    Attributes
    ----------
    method : str
        Registry name of the estimator.
    problem : ProblemSpec
        The spec it was fitted on.
    params : dict of str to ndarray
        Learned parameters by name (``"theta"`` in the spec's ``param_names`` order for the
        feature-weight methods; may be empty for a neural baseline).
    status : str
        ``"optimal"``, ``"optimal_inaccurate"``, ``"infeasible"``, ``"ill_posed"``,
        ``"failed"``, ... — only the first two count as success (:attr:`ok`).
    fit_seconds : float
        Wall time of ``fit`` (set by :meth:`Estimator.fit`).
    identified_constraints : tuple of StageConstraint
        Constraints the method learned that the spec does not state (P1-11), on
        :math:`[x; u]` (:mod:`ioc_envs.core.constraints`); empty for most methods.
        :meth:`plan` obeys them, and evaluation scores them against the env's truth.
    constraint_candidates : int
        How many candidate constraints the method chose the identified ones from (0: it
        identifies none; evaluation then scores no constraint identification).
    active_constraints : tuple of str
        Labels of the spec's own constraints active at the estimate (e.g. the index set of
        ``kkt-ml``); diagnostic.
    diagnostics : dict
        Method-specific numbers (residuals, iteration counts, ...); JSON-serialisable.
    data_used : dict
        ``{"demonstrations": n, "transitions": n_steps, "env_steps": 0, ...}``.
    policy : object, optional
        A Gymnasium/SB3-style policy (``policy.predict(obs)``), for policy-learning methods.
    stage_form : StageForm, optional
        The problem's stage form if the estimator fitted its lifted spec
        (``problem.lifted_spec``, set by :meth:`Estimator.fit`); ``None`` if it fitted
        ``problem`` itself.
    """

    method: str
    problem: ProblemSpec
    params: dict[str, np.ndarray]
    status: str
    fit_seconds: float = float("nan")
    identified_constraints: tuple[StageConstraint, ...] = ()
    constraint_candidates: int = 0
    active_constraints: tuple[str, ...] = ()
    diagnostics: dict[str, Any] = dataclasses.field(default_factory=dict)
    data_used: dict[str, int] = dataclasses.field(default_factory=dict)
    policy: Any = None
    stage_form: StageForm | None = None

    @property
    def ok(self) -> bool:
        """Whether the fit succeeded (status optimal or optimal_inaccurate)."""
        return self.status in OK_STATUSES

    @property
    def theta(self) -> np.ndarray:
        """The learned parameter vector (spec order)."""
        if "theta" not in self.params:
            raise UnsupportedProblemError(f"{self.method} learned no parameter vector 'theta'")
        return np.asarray(self.params["theta"], dtype=float)

    @property
    def identified_labels(self) -> tuple[str, ...]:
        """Labels of :attr:`identified_constraints`."""
        return tuple(c.label for c in self.identified_constraints)

    @functools.cached_property
    def planning_problem(self) -> ProblemSpec:
        """The spec :meth:`plan` solves: ``problem`` plus the identified constraints
        (:func:`ioc_envs.core.constraints.with_stage_constraints`)."""
        return with_stage_constraints(self.problem, self.identified_constraints)

    def plan(self, x0) -> np.ndarray:
        """Open-loop prediction: optimal inputs (T, n_u) of the learned objective from ``x0``,
        obeying the identified constraints.

        Raises
        ------
        SolveError
            If the fit failed (its status is carried over) or the forward problem cannot be
            solved for the learned parameters.
        """
        if not self.ok:
            raise SolveError(f"{self.method} fit has status {self.status!r}; no plan", self.status)
        return self.planning_problem.ocp.solve(self.theta, x0).inputs


@dataclasses.dataclass
class Estimator(abc.ABC):
    """Base class of every estimator; subclasses are dataclasses of their configuration."""

    #: registry name, e.g. "kkt-relaxed"
    name: ClassVar[str]
    #: the registered data kind of ``fit``'s ``data`` argument (:mod:`ioc_envs.data.kinds`)
    data_kind: ClassVar[str] = data_kinds.DEMONSTRATIONS
    #: spec property tags the problem must have
    requires: ClassVar[frozenset[str]] = frozenset()
    #: horizon rule: finite-horizon methods need exactly ``problem.horizon`` inputs per demo
    exact_horizon: ClassVar[bool] = True
    #: interactive methods (DAgger) query the demonstrator during ``fit``: they receive it as
    #: ``fit(..., oracle=...)`` (the runner passes the task's exact expert, :func:`ioc_envs.expert`)
    #: and implement ``_fit(problem, data, rng, oracle)``
    interactive: ClassVar[bool] = False
    #: fit a spec without the ``requires`` tags through its stage form (see the module docstring)
    uses_stage_form: ClassVar[bool] = False

    @classmethod
    def stage_form_for(cls, problem: ProblemSpec) -> StageForm | None:
        """The stage form whose lifted spec this estimator fits instead of ``problem``, or None.

        Only where ``problem`` itself lacks a required tag: a spec that has them is fitted as is.
        """
        if not cls.uses_stage_form or problem.stage_form is None or cls.requires <= problem.properties:
            return None
        return problem.stage_form

    @classmethod
    def unsupported_reason(cls, problem: ProblemSpec) -> str | None:
        """Why this estimator cannot fit ``problem``, or None if it can."""
        form = cls.stage_form_for(problem)
        target = problem if form is None else problem.lifted_spec
        missing = sorted(cls.requires - target.properties)
        if missing:
            has = f"{problem.name} has {sorted(problem.properties)}"
            if form is not None:
                has += f" and its stage form {sorted(target.properties)}"
            elif cls.uses_stage_form:
                has += " and declares no stage form"
            return f"{cls.name} requires a problem with {missing}; {has}"
        return None

    @classmethod
    def fit_target(cls, problem: ProblemSpec, demos: list[tuple[np.ndarray, np.ndarray]]):
        """The spec and ``(states, inputs)`` data to fit: ``problem``'s, or its stage form's lifted ones.

        Returns
        -------
        spec : ProblemSpec
        data : list of (ndarray, ndarray)
            Lifted states (:meth:`ioc_envs.StageForm.lift_trajectory`) with the same inputs.
        """
        form = cls.stage_form_for(problem)
        if form is None:
            return problem, demos
        return problem.lifted_spec, [(form.lift_trajectory(x, u), u) for x, u in demos]

    @classmethod
    def supports(cls, problem: ProblemSpec) -> bool:
        """Whether this estimator can fit ``problem``."""
        return cls.unsupported_reason(problem) is None

    def fit(self, problem: ProblemSpec, data: Sequence, *, seed: int | None = None, oracle=None) -> FittedResult:
        """Fit the estimator to data of ``problem``.

        Parameters
        ----------
        problem : ProblemSpec
            The problem family (never the ground truth).
        data : sequence or container
            Data of the estimator's :attr:`data_kind`: for ``"demonstrations"`` a non-empty
            list of :class:`ioc_envs.Trajectory` (or ``imitation.data.types.Trajectory``); a
            :class:`ioc_envs.Ratings` for ``"ratings"``, a list of :class:`ioc_envs.DrivingLog`
            for ``"driving-log"``.
        seed : int, optional
            Seed of any randomness of the estimator.
        oracle : ioc_envs.Demonstrator, optional
            The demonstrator an :attr:`interactive` estimator queries (``oracle.act(obs)``);
            required by those, refused by the others.

        Raises
        ------
        UnsupportedProblemError
            If the problem class or the data kind is not supported.
        DataError
            If the data are malformed or from another problem.
        ConfigError
            An interactive estimator without an oracle, or an oracle for another one.
        """
        if not isinstance(problem, ProblemSpec):
            raise UnsupportedProblemError(f"{self.name}.fit needs a ProblemSpec, got {type(problem).__name__}")
        reason = self.unsupported_reason(problem)
        if reason:
            raise UnsupportedProblemError(reason)
        if self.interactive and not callable(getattr(oracle, "act", None)):
            raise ConfigError(f"{self.name} is interactive: pass oracle=ioc_envs.expert(env_id, **env_kwargs) "
                              f"(an object with .act(obs)), got {oracle!r}")
        if not self.interactive and oracle is not None:
            raise ConfigError(f"{self.name} is not interactive and takes no oracle")
        kind = data_kinds.get(self.data_kind)
        validated = kind.validate(problem, data, exact_horizon=self.exact_horizon)
        start = time.perf_counter()
        rng = np.random.default_rng(seed)
        result = self._fit(problem, validated, rng, oracle) if self.interactive else self._fit(problem, validated, rng)
        result.fit_seconds = time.perf_counter() - start
        _refuse_inadmissible(result)
        form = self.stage_form_for(problem)
        if form is not None:
            result.stage_form = form
            result.diagnostics.setdefault("stage_form", {"lifted_spec": problem.lifted_spec.name, "n_x": form.n_x})
        for key, value in kind.used(validated).items():
            result.data_used.setdefault(key, value)
        result.data_used.setdefault("env_steps", 0)
        return result

    @abc.abstractmethod
    def _fit(self, problem: ProblemSpec, demos: list[tuple[np.ndarray, np.ndarray]],
             rng: np.random.Generator) -> FittedResult:
        """Fit on the validated data — ``(states, inputs)`` arrays for demonstrations, the
        container of the other kinds (:mod:`ioc_envs.data.kinds`); return a result (timing is
        added).  Interactive estimators take the ``oracle`` as a fourth argument."""


def _refuse_inadmissible(result: FittedResult) -> None:
    """A successful θ outside the spec's admissible set (:meth:`ioc_envs.ProblemSpec.inadmissibility`)
    is no success: status ``"inadmissible"``, θ kept for diagnosis, the reason in ``diagnostics["error"]``."""
    if not result.ok or "theta" not in result.params:
        return
    reason = result.problem.inadmissibility(result.params["theta"])
    if reason is not None:
        result.status = INADMISSIBLE
        result.diagnostics["error"] = f"{result.method} returned theta outside the admissible set: {reason}"
