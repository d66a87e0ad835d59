"""Closed-loop rollout of a policy on the model of a spec (torch-free, shared by policy results)."""

from __future__ import annotations

import numpy as np

from ioc_envs import DataError, ProblemSpec

__all__ = ["policy_rollout"]


def policy_rollout(problem: ProblemSpec, policy, x0) -> tuple[np.ndarray, np.ndarray]:
    """Closed-loop rollout of ``policy`` on the model of ``problem`` from ``x0``.

    The same rule as the envs: observation ``[x_k, u_{k-1}, k/T]`` (the spec's layout), the
    deterministic action clipped to the input bounds, ``x_{k+1} = f(x_k, u_k)``.

    Returns
    -------
    states : ndarray, shape (T+1, n_x)
    inputs : ndarray, shape (T, n_u)
    """
    x = np.asarray(x0, dtype=float).reshape(-1)
    if x.shape != (problem.n_x,) or not np.isfinite(x).all():
        raise DataError(f"{problem.name}: x0 must be {problem.n_x} finite numbers, got {x0!r}")
    states, inputs = [x], []
    u = np.zeros(problem.n_u)
    for k in range(problem.horizon):
        action, _ = policy.predict(problem.observation(x, u, k), deterministic=True)
        u = np.asarray(action, dtype=float).reshape(problem.n_u)
        if problem.input_bounds is not None:
            u = np.clip(u, *problem.input_bounds)
        x = problem.step(x, u)
        states.append(x)
        inputs.append(u)
    return np.array(states), np.array(inputs)
