"""Stage constraints as data: what an environment states as its truth and what an estimator identifies.

P1 learns constraints :math:`C(x, u) \\le 0` that the problem specification does not state
(P1 §2.2): candidates tight around the data, identified by their multiplier sums
:math:`\\Lambda_j` (P1-11), e.g. the input bounds (P1-13), facets of a convex hull or an
ellipsoid (chapter III addendum).  Both sides of that comparison use the types here, so
that evaluation needs no estimator's own classes:

* the environment states its true constraints (ground truth, read only by experts and
  ``eval``: :meth:`ioc_envs.EnvParams.constraints_to_identify`);
* every fitted result lists the constraints it identified
  (:attr:`methods.FittedResult.identified_constraints`), possibly none.

A constraint acts on one stage point :math:`z_k = [x_k; u_k]` and is labelled like the
candidates of :mod:`methods.candidates` (``"u0 <= 5"``).
"""

from __future__ import annotations

import dataclasses
from typing import Union

import numpy as np

__all__ = ["LinearConstraint", "EllipsoidConstraint", "StageConstraint", "input_bounds", "violated",
           "with_stage_constraints"]


def _stage_points(states, inputs) -> np.ndarray:
    """:math:`z_k = [x_k; u_k]`, k = 0..T-1, of a trajectory (states (T+1, n_x) or (T, n_x))."""
    inputs = np.asarray(inputs, dtype=float).reshape(len(inputs), -1)
    return np.hstack([np.asarray(states, dtype=float)[: len(inputs)], inputs])


@dataclasses.dataclass(frozen=True)
class LinearConstraint:
    """A half-space :math:`a^T[x_k; u_k] \\le b` on every stage.

    Attributes
    ----------
    label : str
        Readable form, e.g. ``"u0 <= 5"``.
    a : tuple of float
        Coefficients on :math:`z = [x; u]` (length n_x + n_u).
    b : float
    """

    label: str
    a: tuple[float, ...]
    b: float

    def values(self, states: np.ndarray, inputs: np.ndarray) -> np.ndarray:
        """:math:`a^T[x_k; u_k] - b` for k = 0..T-1 of a trajectory (<= 0 where it holds)."""
        return _stage_points(states, inputs) @ np.asarray(self.a) - self.b

    def violation(self, states: np.ndarray, inputs: np.ndarray) -> float:
        """Largest violation in the units of :math:`z` (the distance :math:`(a^Tz - b)/\\|a\\|`
        beyond the half-space), relative to :math:`1 + |b|/\\|a\\|`; <= 0 where it holds."""
        norm = float(np.linalg.norm(self.a))
        return float(self.values(states, inputs).max(initial=-np.inf)) / norm / (1.0 + abs(self.b) / norm)


@dataclasses.dataclass(frozen=True)
class EllipsoidConstraint:
    """An ellipsoid :math:`\\|A[x_k; u_k] + b\\|_2^2 \\le 1` on every stage (chapter III addendum).

    Attributes
    ----------
    label : str
    A : tuple of tuple of float
        Square matrix on :math:`z = [x; u]` (or fewer rows for a flat ellipsoid).
    b : tuple of float
    """

    label: str
    A: tuple[tuple[float, ...], ...]
    b: tuple[float, ...]

    def values(self, states: np.ndarray, inputs: np.ndarray) -> np.ndarray:
        """:math:`\\|Az_k + b\\|^2 - 1` for k = 0..T-1 (<= 0 where it holds)."""
        r = _stage_points(states, inputs) @ np.asarray(self.A).T + np.asarray(self.b)
        return (r * r).sum(axis=1) - 1.0

    def violation(self, states: np.ndarray, inputs: np.ndarray) -> float:
        """Largest :math:`\\|Az_k + b\\|^2 - 1` (dimensionless); <= 0 where it holds."""
        return float(self.values(states, inputs).max(initial=-np.inf))


#: a stage constraint of a demonstrator or of a fitted result
StageConstraint = Union[LinearConstraint, EllipsoidConstraint]


def violated(constraint: StageConstraint, states: np.ndarray, inputs: np.ndarray, tol: float = 1e-6) -> bool:
    """Whether a trajectory violates ``constraint`` by more than the relative tolerance ``tol``:
    at its stage points :math:`z_k = [x_k; u_k]`, k < T, and, for a constraint on the state
    alone (no input coefficient), also at its end state :math:`x_T`."""
    if constraint.violation(states, inputs) > tol:
        return True
    states = np.asarray(states, dtype=float)
    inputs = np.asarray(inputs, dtype=float).reshape(len(inputs), -1)
    n_x = states.shape[1]
    coefficients = np.atleast_2d(np.asarray(constraint.a if isinstance(constraint, LinearConstraint)
                                            else constraint.A, dtype=float))
    if len(states) <= len(inputs) or np.any(coefficients[:, n_x:]):
        return False
    return constraint.violation(states[-1:], np.zeros((1, inputs.shape[1]))) > tol


def input_bounds(n_x: int, n_u: int, lower, upper) -> tuple[LinearConstraint, ...]:
    """The finite bounds :math:`u_j \\le \\bar u_j` and :math:`u_j \\ge \\underline u_j` (P1-13) as constraints."""
    out = []
    for j, (lo, hi) in enumerate(zip(np.broadcast_to(lower, n_u), np.broadcast_to(upper, n_u))):
        for sign, value, op in ((1.0, float(hi), "<="), (-1.0, float(lo), ">=")):
            if np.isfinite(value):
                a = np.zeros(n_x + n_u)
                a[n_x + j] = sign
                out.append(LinearConstraint(f"u{j} {op} {value:g}", tuple(a), sign * value))
    return tuple(out)


def with_stage_constraints(spec, constraints):
    """``spec`` with stage constraints added: axis-aligned half-spaces as bounds, the others as ``g <= 0``.

    How a fitted result plans with what it identified (:meth:`methods.FittedResult.plan`).
    A stage form of ``spec`` is kept: its lifted spec inherits the new constraints.

    Parameters
    ----------
    spec : ProblemSpec
    constraints : sequence of StageConstraint
        Constraints on :math:`[x; u]` of ``spec`` (length n_x + n_u).

    Returns
    -------
    ProblemSpec
        ``spec`` itself if ``constraints`` is empty.
    """
    constraints = tuple(constraints)
    if not constraints:
        return spec
    n, m = spec.n_x, spec.n_u
    lo_u, hi_u = (np.array(b, dtype=float) for b in (spec.input_bounds or (np.full(m, -np.inf), np.full(m, np.inf))))
    lo_x, hi_x = (np.array(b, dtype=float) for b in (spec.state_bounds or (np.full(n, -np.inf), np.full(n, np.inf))))
    general = []
    for c in constraints:
        nz = np.flatnonzero(np.abs(c.a) > 1e-12) if isinstance(c, LinearConstraint) else ()
        if len(nz) != 1:
            general.append(c)
            continue
        j = nz[0]
        value = c.b / c.a[j]
        lo, hi, k = (lo_x, hi_x, j) if j < n else (lo_u, hi_u, j - n)
        if c.a[j] > 0:
            hi[k] = min(hi[k], value)
        else:
            lo[k] = max(lo[k], value)
    old = spec.constraints

    def stage_constraints(x, u):
        import casadi as ca  # the symbolic form only: the data types above need no CasADi

        z = ca.vertcat(x, u)
        rows = [old(x, u)] if old is not None else []
        for c in general:
            if isinstance(c, LinearConstraint):
                rows.append(ca.dot(ca.DM(c.a), z) - c.b)
            else:
                r = ca.mtimes(ca.DM(np.asarray(c.A)), z) + ca.DM(np.asarray(c.b))
                rows.append(ca.dot(r, r) - 1.0)
        return ca.vertcat(*rows)

    return dataclasses.replace(
        spec, name=f"{spec.name} + identified({'; '.join(c.label for c in constraints)})",
        input_bounds=(lo_u, hi_u) if np.isfinite(np.r_[lo_u, hi_u]).any() else None,
        state_bounds=(lo_x, hi_x) if np.isfinite(np.r_[lo_x, hi_x]).any() else None,
        constraints=stage_constraints if (old is not None or general) else None)
