"""What a forward solve returns: the :class:`Plan` of (P2-2), the shared input check and the
IPOPT status map of the solvers in :mod:`ioc_envs.core.ocp` and :mod:`ioc_envs.core.shooting`."""

from __future__ import annotations

import dataclasses
from typing import TYPE_CHECKING

import numpy as np

from ioc_envs.errors import DataError

if TYPE_CHECKING:
    from ioc_envs.core.problem import ProblemSpec

__all__ = ["Plan", "check_theta_x0", "ipopt_status"]

_IPOPT_STATUS = {
    "Solve_Succeeded": "optimal",
    "Solved_To_Acceptable_Level": "optimal_inaccurate",
    "Infeasible_Problem_Detected": "infeasible",
    "Maximum_Iterations_Exceeded": "max_iter",
    "Diverging_Iterates": "unbounded",
}


def ipopt_status(return_status: str) -> str:
    """The plan or :class:`~ioc_envs.SolveError` status of an IPOPT ``return_status`` (``"failed"``
    for one without a name of its own); a plan needs ``"optimal"`` or ``"optimal_inaccurate"``."""
    return _IPOPT_STATUS.get(return_status, "failed")


def check_theta_x0(spec: ProblemSpec, theta, x0) -> tuple[np.ndarray, np.ndarray]:
    """``theta`` and ``x0`` of ``spec`` as flat float arrays.

    Raises
    ------
    DataError
        Wrong lengths or non-finite values.
    """
    theta = np.asarray(theta, dtype=float).reshape(-1)
    x0 = np.asarray(x0, dtype=float).reshape(-1)
    if theta.shape != (spec.n_params,) or x0.shape != (spec.n_x,):
        raise DataError(f"{spec.name}: expected theta of length {spec.n_params} and x0 of length "
                        f"{spec.n_x}, got {theta.shape} and {x0.shape}")
    if not (np.isfinite(theta).all() and np.isfinite(x0).all()):
        raise DataError(f"{spec.name}: theta and x0 must be finite, got {theta}, {x0}")
    return theta, x0


@dataclasses.dataclass(frozen=True)
class Plan:
    """Solution of (P2-2) from one initial state.

    Attributes
    ----------
    inputs : ndarray, shape (T, n_u)
        Optimal inputs :math:`v_0..v_{T-1}`.
    states : ndarray, shape (T+1, n_x)
        Predicted states :math:`z_0..z_T`.
    multipliers : ndarray, shape (n_g,)
        KKT multipliers of the stacked constraints (see :mod:`ioc_envs.core.condensed`).
    cost : float
        :math:`\\theta^T\\phi` at the solution.
    status : str
        ``"optimal"`` or ``"optimal_inaccurate"``.
    backend : str
        ``"qp"``, ``"shooting"`` or ``"nlp"``.
    """

    inputs: np.ndarray
    states: np.ndarray
    multipliers: np.ndarray
    cost: float
    status: str
    backend: str

    @property
    def active(self) -> np.ndarray:
        """Boolean mask of constraints with a positive multiplier."""
        return self.multipliers > 0
