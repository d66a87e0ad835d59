"""The admissible parameters of a spec as cvxpy constraints, for the convex estimators.

Math
----
A spec declares its admissible parameter set (:meth:`ioc_envs.ProblemSpec.inadmissibility`):
the lower bounds :math:`\\theta \\ge \\theta_{\\min}` (e.g. non-negative weights of squared
features) and the PSD blocks :math:`Q(\\theta) \\succeq 0` (P1 §3: the state weight of the
pendulum), to which an estimator reporting normalised parameters adds the normalisation
:math:`c^T\\theta = v`.  All three are convex in θ — linear equalities, linear inequalities and
linear matrix inequalities — so a convex program over θ keeps them exactly.
"""

from __future__ import annotations

import cvxpy as cp
import numpy as np

from ioc_envs import ProblemSpec

__all__ = ["parameter_constraints"]


def parameter_constraints(spec: ProblemSpec, theta: cp.Variable) -> list:
    """Normalisation, lower bounds and PSD blocks of ``spec``'s parameters on the variable ``theta``.

    A 1x1 PSD block is the inequality of its entry; larger blocks are ``cp.bmat(...) >> 0``
    (symmetric by the spec's construction).
    """
    c = spec.normalization.coefficients(spec.param_names)
    cons = [c @ theta == spec.normalization.value]
    lower = spec.lower_bounds()
    bounded = np.flatnonzero(np.isfinite(lower))
    if len(bounded):
        cons.append(theta[bounded] >= lower[bounded])
    index = {name: i for i, name in enumerate(spec.param_names)}
    for _, matrix in spec.psd_blocks:
        entries = [[theta[index[v]] for v in row] for row in matrix]
        cons.append(cp.bmat(entries) >> 0 if len(matrix) > 1 else entries[0][0] >= 0)
    return cons
