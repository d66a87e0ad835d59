"""Trajectory features of a spec and their exact derivatives in the input sequence.

The condensed feature map :math:`\\phi(x_0, U)` of :mod:`ioc_envs.core.condensed` eliminates the
states through the dynamics, so its derivatives in :math:`U` are taken *through* the
dynamics.  The functions here evaluate it, and its Jacobian and per-feature Hessians, for
many trajectories in one mapped CasADi call (compiled once per spec).
"""

from __future__ import annotations

import functools

import casadi as ca
import numpy as np

from ioc_envs import ProblemSpec

__all__ = ["trajectory_features", "reward_derivatives"]


@functools.lru_cache(maxsize=32)
def _derivative_function(problem: ProblemSpec) -> ca.Function:
    """(V, x0) -> (phi, d phi/dV, d^2 phi_i/dV^2 stacked), compiled once per spec."""
    sym = problem.condensed.symbols
    V, x0, phi = sym["V"], sym["x0"], sym["phi"]
    hessians = [ca.hessian(phi[i], V)[0] for i in range(problem.n_params)]
    return ca.Function("reward_derivatives", [V, x0], [phi, ca.jacobian(phi, V), ca.vertcat(*hessians)])


def reward_derivatives(problem: ProblemSpec, inputs: np.ndarray, x0s: np.ndarray):
    """Features and their exact first and second derivatives in the inputs, for many trajectories.

    Parameters
    ----------
    problem : ProblemSpec
    inputs : ndarray, shape (D, n_v)
        Flattened input sequences (row-major over time, as ``inputs.reshape(-1)``).
    x0s : ndarray, shape (D, n_x)

    Returns
    -------
    phi : ndarray, shape (D, p)
    jac : ndarray, shape (D, p, n_v)
        :math:`\\partial\\phi/\\partial V`.
    hess : ndarray, shape (D, p, n_v, n_v)
        :math:`\\partial^2\\phi_i/\\partial V^2`.
    """
    D, n_v, p = len(inputs), problem.condensed.n_v, problem.n_params
    phi, jac, hess = (np.asarray(a) for a in _derivative_function(problem)(inputs.T, x0s.T))
    jac = jac.reshape(p, D, n_v).transpose(1, 0, 2)
    hess = hess.reshape(p, n_v, D, n_v).transpose(2, 0, 1, 3)
    return phi.T.reshape(D, p), jac, hess


def trajectory_features(problem: ProblemSpec, inputs: np.ndarray, x0s: np.ndarray) -> np.ndarray:
    """Features :math:`\\phi(x_0, U)` (N, p) of N flattened input sequences (N, n_v) in one call."""
    return np.asarray(problem.condensed.phi(inputs.T, x0s.T)).T.reshape(len(inputs), problem.n_params)
