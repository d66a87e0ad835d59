"""True stage constraints of a demonstrator, as ground truth for constraint identification.

P1 learns constraints :math:`C(x, u) \\le 0` that the problem specification does not state
(P1 §2.2): candidates tight around the data, identified by their multiplier sums
:math:`\\Lambda_j` (P1-11), e.g. the input bounds (P1-13).  To score such an identification
(:func:`eval.metrics.constraint_identification`) the environment states the true ones in the
same form, a half-space :math:`a^T[x; u] \\le b` on one stage, labelled like the candidates of
:mod:`methods.candidates` (``"u0 <= 5"``).  They are ground truth: only experts and ``eval``
read them (:meth:`ioc_envs.EnvParams.constraints_to_identify`).
"""

from __future__ import annotations

import dataclasses

import numpy as np

__all__ = ["LinearConstraint", "input_bounds"]


@dataclasses.dataclass(frozen=True)
class LinearConstraint:
    """A stage constraint :math:`a^T[x_k; u_k] \\le b` of a demonstrator.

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
        inputs = np.asarray(inputs, dtype=float).reshape(len(inputs), -1)
        z = np.hstack([np.asarray(states, dtype=float)[: len(inputs)], inputs])
        return z @ np.asarray(self.a) - self.b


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
