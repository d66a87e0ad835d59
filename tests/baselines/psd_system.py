"""A user-defined LQ system with a full state weight Q, declared PSD or not (tests of admissibility).

x+ = (x1 + 0.2 x2, x2 + 0.2 u), horizon 12, stage features (x1^2, 2 x1 x2, x2^2, u^2), so
theta^T phi = x^T Q x + r u^2 with theta = (Q11, Q12, Q22, r), normalised by r = 1.  The true
Q = [[2, 0.5], [0.5, 1]] is positive definite, so the unconstrained answer of an exact
estimator is already admissible and declaring the block PSD must not change it.
"""

from __future__ import annotations

import functools

import casadi as ca
import numpy as np

from ioc_envs import Normalization, ProblemSpec

THETA = np.array([2.0, 0.5, 1.0, 1.0])
STARTS = ([1.0, 0.0], [0.0, 1.0], [-1.0, 0.5])


@functools.lru_cache(maxsize=None)
def lq_spec(psd: bool) -> ProblemSpec:
    """The system of the module docstring; ``psd`` declares Q a PSD block (built and compiled once)."""
    return ProblemSpec.from_stage_cost(
        name=f"full-q-lq[psd={psd}]", n_x=2, n_u=1, horizon=12, dt=0.2,
        dynamics=lambda x, u: ca.vertcat(x[0] + 0.2 * x[1], x[1] + 0.2 * u[0]),
        stage_features=lambda x, u: ca.vertcat(x[0] ** 2, 2 * x[0] * x[1], x[1] ** 2, u[0] ** 2),
        param_names=("Q11", "Q12", "Q22", "r"), normalization=Normalization.fix("r"),
        param_lower=(0.0, -np.inf, 0.0, 0.0),
        psd_blocks=((("Q", (("Q11", "Q12"), ("Q12", "Q22"))),) if psd else ()))


def lq_demos(spec: ProblemSpec) -> list:
    """Noise-free optimal demonstrations of ``THETA`` from ``STARTS``."""
    return [spec.trajectory(p.states, p.inputs) for p in (spec.ocp.solve(THETA, np.array(x0)) for x0 in STARTS)]
