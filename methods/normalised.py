"""Estimators that report the parameters normalised by the spec, and the normalised parametrisation.

An estimator whose ``params["theta"]`` satisfies the spec's normalisation (so that its
scale-free estimate can be planned with and compared) cannot fit a spec without one; the
base class :class:`NormalisedEstimator` says so in
:meth:`~methods.base.Estimator.unsupported_reason`, so that ``supports`` is False and
``fit`` raises :class:`~ioc_envs.UnsupportedProblemError` before any work is done.

Math
----
The normalisation :math:`c^T\\theta = v` (e.g. one weight fixed to 1, P2 §6.1) is an affine
subspace of the parameters.  Eliminating one parameter j with :math:`c_j \\ne 0`,

.. math::

    \\theta = \\theta_0 + E\\eta, \\qquad
    \\theta_j = \\big(v - \\textstyle\\sum_{i \\ne j} c_i\\theta_i\\big)/c_j ,

turns it into free coordinates :math:`\\eta` (:func:`normalised_parametrisation`); the lower
bounds of the other parameters stay bounds on :math:`\\eta`.  :class:`ParametrisedEstimator`
declares support only where that elimination exists.
"""

from __future__ import annotations

import numpy as np

from ioc_envs import ProblemSpec, UnsupportedProblemError

from methods.base import Estimator

__all__ = ["NormalisedEstimator", "ParametrisedEstimator", "normalised_parametrisation"]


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


def normalised_parametrisation(problem: ProblemSpec, *, allow_bounded: bool = False
                               ) -> tuple[np.ndarray, np.ndarray, int]:
    """Affine map :math:`\\theta = \\theta_0 + E\\eta` that satisfies the normalisation.

    One parameter j of the normalisation :math:`c^T\\theta = v` is eliminated,
    :math:`\\theta_j = (v - \\sum_{i \\ne j} c_i\\theta_i)/c_j`; ``eta`` are the others.
    An unbounded parameter is preferred; with ``allow_bounded=True`` a bounded one may be
    eliminated when the normalisation involves no other, and the caller must then enforce
    its lower bound :math:`\\theta_j \\ge \\ell_j` (a general linear inequality in ``eta``).

    Returns
    -------
    theta0 : ndarray, shape (p,)
    E : ndarray, shape (p, p - 1)
    j : int
        Index of the eliminated parameter.

    Raises
    ------
    UnsupportedProblemError
        Without a normalisation, or when every parameter it involves is bounded (the
        elimination would turn a bound into a general linear inequality).
    """
    norm = problem.normalization
    if norm is None:
        raise UnsupportedProblemError(
            f"{problem.name} has no normalisation; the KKT relaxation needs one (P2 §6.1), otherwise "
            "theta = 0 is a trivial minimiser (P2 Theorem 2)")
    names, lower = problem.param_names, problem.lower_bounds()
    c = norm.coefficients(names)
    candidates = [i for i in np.flatnonzero(c)
                  if len(norm.weights) == 1 or allow_bounded or not np.isfinite(lower[i])]
    candidates.sort(key=lambda i: bool(np.isfinite(lower[i])))
    if not candidates:
        raise UnsupportedProblemError(
            f"normalisation {norm} of {problem.name} involves only bounded parameters; "
            "eliminating one would need general inequality constraints")
    j = int(candidates[0])
    if len(norm.weights) == 1 and norm.value / c[j] < lower[j]:
        raise UnsupportedProblemError(f"normalisation {norm} violates the lower bound of {names[j]}")
    keep = np.delete(np.arange(len(names)), j)
    theta0 = np.zeros(len(names))
    theta0[j] = norm.value / c[j]
    E = np.zeros((len(names), len(keep)))
    E[keep, np.arange(len(keep))] = 1.0
    E[j] = -c[keep] / c[j]
    return theta0, E, j


class ParametrisedEstimator(NormalisedEstimator):
    """An estimator that works on :func:`normalised_parametrisation` of the spec.

    Besides a normalisation (:class:`~methods.normalised.NormalisedEstimator`), the spec must
    admit the elimination, so that ``supports`` is False where ``fit`` would fail on it.
    """

    @classmethod
    def check_problem(cls, problem: ProblemSpec) -> None:
        normalised_parametrisation(problem)
