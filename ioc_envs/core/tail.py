"""The remaining problem of (P2-2) from step k: the exact expert as a feedback law.

Interactive imitation (DAgger) asks the expert for its input at states the expert itself
never visits, mid-episode.  On a fixed horizon the exact answer is the first input of the
optimal plan of the *remaining* problem (Bellman's principle of optimality): from step k,
with state :math:`x_k` and previous input :math:`u_{k-1}`,

.. math::

    \\min_{v_k..v_{T-1}} \\; \\theta^T \\phi(X, U) \\quad \\text{s.t.} \\quad
    z_{j+1} = f(z_j, v_j),\\; g(z_j, v_j) \\le 0,\\; j = k..T-1,\\; z_k = x_k ,

where the inputs and states before k are fixed.  Costs of earlier steps are constants; what
couples the past to the future is the observation layout's reason to exist: a cost on input
increments, :math:`\\theta_3 (v_k - u_{k-1})^2` for ConstrainedLQ-v0 (P2 §6.1), which makes
the tail problem depend on :math:`u_{k-1}` — restarting the full problem (P2-2) from
:math:`x_k` would drop this term and is *not* the optimal continuation.

The tail problem is itself a :class:`~ioc_envs.core.problem.ProblemSpec` on the augmented state
:math:`\\tilde z = (x, u_{\\text{prev}})` with :math:`\\tilde z_{j+1} = (f(x_j, v_j), v_j)`,
horizon :math:`T - k` and the features of the full problem evaluated on the trajectory with a
zero prefix for the steps before k and :math:`u_{k-1}` in place; so the forward solver of
:mod:`ioc_envs.core.ocp` solves it exactly (a box QP for linear-quadratic problems).  This is exact
whenever the observation layout makes the cost Markov (the states of different steps are not
coupled, inputs at most with the previous one), which is what the layout promises.
"""

from __future__ import annotations

import functools

import casadi as ca
import numpy as np

from ioc_envs.core.problem import ProblemSpec
from ioc_envs.errors import DataError

__all__ = ["tail_problem"]


@functools.lru_cache(maxsize=256)
def tail_problem(spec: ProblemSpec, k: int) -> ProblemSpec:
    """The remaining problem of ``spec`` from step ``k`` on the state ``(x_k, u_{k-1})``.

    Parameters
    ----------
    spec : ProblemSpec
    k : int
        First remaining step, ``0 <= k < spec.horizon``.

    Returns
    -------
    ProblemSpec
        Horizon ``T - k``, state dimension ``n_x + n_u``; its optimal plan from
        ``[x_k, u_{k-1}]`` for the parameters of ``spec`` is the optimal continuation.
    """
    if not (isinstance(k, (int, np.integer)) and 0 <= k < spec.horizon):
        raise DataError(f"{spec.name}: the tail starts at a step 0 <= k < {spec.horizon}, got {k!r}")
    k = int(k)
    n_x, n_u = spec.n_x, spec.n_u

    def dynamics(z, u):
        return ca.vertcat(spec.condensed.step(z[:n_x], u), u)

    terms = {}
    if spec.stage_features is not None:  # stage costs: the past is a constant, u_{k-1} irrelevant
        terms["stage_features"] = lambda z, u: spec.stage_features(z[:n_x], u)
        if spec.terminal_features is not None:
            terms["terminal_features"] = lambda z: spec.terminal_features(z[:n_x])
    else:
        def features(Z, V):
            X = ca.vertcat(ca.SX.zeros(k, n_x), Z[:, :n_x])
            U = ca.vertcat(ca.SX.zeros(max(k - 1, 0), n_u), Z[0, n_x:], V) if k else V
            return spec.features(X, U)

        terms["features"] = features
    if spec.constraints is not None:
        terms["constraints"] = lambda z, u: spec.constraints(z[:n_x], u)
    state_bounds = None
    if spec.state_bounds is not None:
        lo, hi = spec.state_bounds
        state_bounds = (np.r_[lo, np.full(n_u, -np.inf)], np.r_[hi, np.full(n_u, np.inf)])
    return ProblemSpec(
        name=f"{spec.name}[tail from k={k}]", n_x=n_x + n_u, n_u=n_u, horizon=spec.horizon - k,
        dynamics=dynamics, param_names=spec.param_names, normalization=spec.normalization,
        param_lower=spec.param_lower, dt=spec.dt, input_bounds=spec.input_bounds,
        state_bounds=state_bounds, description=f"remaining problem of {spec.name} from step {k}",
        **terms)
