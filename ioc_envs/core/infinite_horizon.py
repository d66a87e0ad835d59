"""Infinite-horizon specs (P1-2): windows of the sparse shooting solver, stitched.

(P1-2) is approximated by solving ``horizon + tail`` steps with
:class:`~ioc_envs.core.shooting.ShootingSolver` and keeping the first ``horizon``: by
Bellman's principle the kept window converges to the infinite-horizon solution as the tail
grows (environments test that it has converged).  Longer trajectories are stitched from such
windows, each solved from the end state of the previous one.  :class:`InfiniteHorizonSpec` is
a :class:`~ioc_envs.ProblemSpec` whose ``ocp`` does this, so experts, ``FittedResult.plan``
and metrics all use infinite-horizon plans.
"""

from __future__ import annotations

import dataclasses
import functools

import numpy as np

from ioc_envs.core.plan import Plan, check_theta_x0
from ioc_envs.core.problem import ProblemSpec
from ioc_envs.core.shooting import ShootingSolver, kkt_residual, rows_per_stage, total_features
from ioc_envs.errors import DataError, SpecError

__all__ = ["InfiniteHorizonSpec", "InfiniteHorizonOCP"]


@dataclasses.dataclass(frozen=True, eq=False)
class InfiniteHorizonSpec(ProblemSpec):
    """A :class:`~ioc_envs.ProblemSpec` of the infinite-horizon problem (P1-2).

    ``horizon`` is the window that plans and episodes cover; ``ocp`` solves
    ``horizon + tail`` steps and keeps the window (see the module docstring).  Needs stage
    features (the objective is a sum of stage costs) and no terminal features.

    Parameters
    ----------
    tail : int
        Extra steps solved beyond every window; long enough that the window no longer
        changes (P1-2 approximated).
    **kwargs
        Those of :class:`~ioc_envs.ProblemSpec`.
    """

    tail: int = 500

    def __post_init__(self):
        if not (isinstance(self.tail, (int, np.integer)) and self.tail > 0):
            raise SpecError(f"tail must be a positive integer, got {self.tail!r}")
        if self.stage_features is None or self.terminal_features is not None:
            raise SpecError("an infinite-horizon spec needs stage_features and no terminal_features")
        super().__post_init__()

    @functools.cached_property
    def ocp(self) -> InfiniteHorizonOCP:
        """Infinite-horizon plans (windows of ``horizon + tail``-step solves)."""
        return InfiniteHorizonOCP(self)


class InfiniteHorizonOCP:
    """Forward solver of (P1-2) for an :class:`InfiniteHorizonSpec` (same API as ``spec.ocp``)."""

    backend = "shooting"

    def __init__(self, spec: InfiniteHorizonSpec):
        self.spec = spec
        self._solvers: dict[int, ShootingSolver] = {}

    def solver(self, steps: int) -> ShootingSolver:
        """The compiled :class:`ShootingSolver` of ``steps`` inputs (built once)."""
        if steps not in self._solvers:
            self._solvers[steps] = ShootingSolver(self.spec, steps)
        return self._solvers[steps]

    def solve(self, theta, x0, *, initial_guess=None) -> Plan:
        """The first ``horizon`` steps of the infinite-horizon plan from ``x0``.

        ``initial_guess`` (horizon + tail inputs) seeds the solver.
        """
        return self.trajectory(theta, x0, self.spec.horizon, initial_guess=initial_guess)

    def trajectory(self, theta, x0, steps: int, *, chunk: int | None = None, initial_guess=None) -> Plan:
        """The first ``steps`` steps of the infinite-horizon plan, stitched from windows.

        Each window of ``chunk`` steps (default ``horizon``) is the start of a
        ``chunk + tail``-step solve from the end state of the previous window.

        Raises
        ------
        SolveError
            If a window cannot be solved.
        """
        theta, x0 = check_theta_x0(self.spec, theta, x0)
        if not (isinstance(steps, (int, np.integer)) and steps > 0):
            raise DataError(f"steps must be a positive integer, got {steps!r}")
        chunk = int(chunk or self.spec.horizon)
        solver = self.solver(chunk + self.spec.tail)
        n_rows = rows_per_stage(self.spec)
        inputs, states, multipliers, status = [], [x0], [], "optimal"
        guess, x = initial_guess, x0
        while sum(len(u) for u in inputs) < steps:
            plan = solver.solve(theta, x, initial_guess=guess)
            keep = min(chunk, steps - sum(len(u) for u in inputs))
            inputs.append(plan.inputs[:keep])
            states.append(plan.states[1: keep + 1])
            multipliers.append(plan.multipliers[: keep * n_rows])
            status = plan.status if plan.status != "optimal" else status
            guess = Plan(plan.inputs[keep:], plan.states[keep:], plan.multipliers, plan.cost, plan.status,
                         plan.backend)
            x = plan.states[keep]
        inputs, states = np.vstack(inputs), np.vstack(states)
        cost = float(theta @ total_features(self.spec, states, inputs))
        return Plan(inputs, states, np.concatenate(multipliers), cost, status, self.backend)

    def kkt_residual(self, theta, x0, inputs, **tolerances) -> float:
        """KKT residual of ``inputs`` for the ``len(inputs)``-step problem (:func:`kkt_residual`)."""
        return kkt_residual(self.spec, theta, x0, inputs, **tolerances)
