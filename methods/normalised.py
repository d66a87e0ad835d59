"""Support declaration of estimators that report the parameters normalised by the spec.

An estimator whose ``params["theta"]`` satisfies the spec's normalisation (so that its
scale-free estimate can be planned with and compared) cannot fit a spec without one; this
base class says so in :meth:`~methods.base.Estimator.unsupported_reason`, so that
``supports`` is False and ``fit`` raises :class:`~ioc_envs.UnsupportedProblemError` before
any work is done.
"""

from __future__ import annotations

from ioc_envs import ProblemSpec, UnsupportedProblemError

from methods.base import Estimator

__all__ = ["NormalisedEstimator"]


class NormalisedEstimator(Estimator):
    """An :class:`~methods.base.Estimator` that needs the spec's normalisation.

    A subclass with a further requirement on the spec overrides :meth:`check_problem`.
    """

    @classmethod
    def unsupported_reason(cls, problem: ProblemSpec) -> str | None:
        reason = super().unsupported_reason(problem)
        if reason is None and problem.normalization is None:
            return (f"{cls.name} reports theta normalised by the spec, but {problem.name} has no normalisation "
                    "(the scale of a cost is not identifiable without one)")
        if reason is None:
            try:
                cls.check_problem(problem)
            except UnsupportedProblemError as exc:
                return f"{cls.name}: {exc}"
        return reason

    @classmethod
    def check_problem(cls, problem: ProblemSpec) -> None:
        """Raise :class:`~ioc_envs.UnsupportedProblemError` if ``problem`` (normalised, with the
        required tags) still cannot be fitted; nothing here."""
