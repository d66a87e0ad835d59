"""P2 Method 1: convex relaxation of the KKT conditions (P2-6a), registered as ``kkt-relaxed``.

Math
----
If the demonstrated inputs U were optimal for (P2-2) from x(0), the KKT conditions (P2-5)
would hold at V = U for the true parameters.  With noisy data they do not, and Method 1
minimises the violation of stationarity instead,

.. math::

    \\hat\\theta = \\arg\\min_{\\theta, \\lambda}
        \\big\\| \\nabla_V \\mathcal{L}_\\theta(V, x(0)) |_{V=U} \\big\\|_2^2
    \\quad \\text{s.t.} \\quad \\lambda \\ge 0, \\;\\; \\lambda_{-\\text{idx}} = 0,     \\tag{P2-6a}

where complementary slackness is relaxed to the active-set rule of P2 §3: constraint i is
taken inactive, :math:`-\\text{idx}_i = 1`, where :math:`g_i(U, x(0)) < 0` on the data (noisy
data may violate the bounds; such constraints stay active).  The gradient of the Lagrangian
is linear in the unknowns, :math:`\\nabla_V\\mathcal{L} = J_\\phi^T\\theta + J_g^T\\lambda` with the
exact CasADi Jacobians of the condensed problem, so (P2-6a) is a linear least-squares problem
with bounds.  Several demonstrations share θ and have their own λ; their squared residuals
are summed.  The scale of θ is fixed by the spec's normalisation (P2 §6.1: θ4 = 1) — without
it, θ = 0 is a trivial minimiser (Theorem 2) — and the spec's admissible set is imposed: its
lower bounds on θ (e.g. θ >= 0 for weights of squared features) and its PSD blocks
:math:`Q(\\theta) \\succeq 0` (:mod:`methods.admissible`).

The bounded least-squares problem is solved exactly (:func:`methods.bounded_lsq.solve_bounded_lsq`).
With PSD blocks, (P2-6a) is a semidefinite least-squares problem; its feasible set is that of
the bounded problem intersected with the PSD cone, so the bounded minimiser solves it too
whenever it is admissible, and is returned unchanged.  Otherwise the semidefinite program is
solved (cvxpy + Clarabel; the residual norm is minimised, so the solver tolerance applies to
the residual itself) and its θ is projected onto the admissible set against round-off.

Failure mode: if the stationarity equations do not determine θ (e.g. every input of every
demonstration sits on a bound, so the multipliers absorb any θ), the result has status
``"ill_posed"`` rather than an arbitrary θ.
"""

from __future__ import annotations

import dataclasses
from typing import ClassVar

import cvxpy as cp
import numpy as np
from scipy.linalg import block_diag

from ioc_envs import SolveError

from methods.admissible import parameter_constraints
from methods.base import FAILED, ILL_POSED, INACCURATE, OPTIMAL, FittedResult
from methods.bounded_lsq import solve_bounded_lsq
from methods.normalised import ParametrisedEstimator, normalised_parametrisation
from methods.numerics import RANK_RTOL, shared_null_directions
from methods.validation import check

__all__ = ["KKTRelaxed"]


@dataclasses.dataclass
class KKTRelaxed(ParametrisedEstimator):
    """P2 Method 1 — least-squares violation of the KKT stationarity condition (P2-6a).

    Parameters
    ----------
    active_tol : float
        Constraint i counts as inactive where ``g_i(U, x(0)) < -active_tol`` (P2 §3 uses 0;
        a small positive tolerance absorbs round-off of data that sit exactly on a bound).
    rank_tol : float
        Relative singular-value threshold of the identifiability check (the rank rule of
        :mod:`methods.numerics`).
    """

    name: ClassVar[str] = "kkt-relaxed"
    active_tol: float = 1e-9
    rank_tol: float = RANK_RTOL

    def __post_init__(self):
        check(self.name, "non-negative", active_tol=self.active_tol, rank_tol=self.rank_tol)

    def _fit(self, problem, demos, rng) -> FittedResult:
        theta0, E, j = normalised_parametrisation(problem)
        condensed = problem.condensed
        n = len(demos)
        inputs = np.stack([u.reshape(-1) for _, u in demos], axis=1)  # (n_v, n)
        x0s = np.stack([x[0] for x, _ in demos], axis=1)              # (n_x, n)
        j_phi, g, j_g = (np.asarray(a) for a in condensed.kkt_terms(inputs, x0s))  # one mapped call
        j_phi = j_phi.reshape(problem.n_params, n, condensed.n_v).transpose(1, 2, 0)  # (n, n_v, p): J_phi^T
        j_g = j_g.reshape(condensed.n_g, n, condensed.n_v).transpose(1, 2, 0)         # (n, n_v, n_g): J_g^T
        active = (g >= -self.active_tol).T                                            # (n, n_g), P2 §3 rule

        # residual_d = J_phi,d^T (theta0 + E eta) + J_g,d[active]^T lambda_d  (stacked over d)
        A_theta = j_phi.reshape(n * condensed.n_v, -1)
        A_eta = A_theta @ E
        A_lam = block_diag(*[j_g[d][:, active[d]] for d in range(n)]).reshape(n * condensed.n_v, -1)
        A = np.hstack([A_eta, A_lam])
        b = A_theta @ theta0
        lower = np.concatenate([np.delete(problem.lower_bounds(), j), np.zeros(A_lam.shape[1])])
        diagnostics = {"active_constraints": int(active.sum()), "semidefinite_program": False}
        try:
            w = solve_bounded_lsq(A, b, lower)
            theta, lam, status = theta0 + E @ w[: E.shape[1]], w[E.shape[1]:], OPTIMAL
            if problem.inadmissibility(theta) is not None:   # a PSD block is violated: (P2-6a) with Q >= 0
                diagnostics["semidefinite_program"] = True
                theta, lam, status = self._semidefinite(problem, A_theta, A_lam)
        except SolveError as exc:
            diagnostics["error"] = str(exc)
            return FittedResult(self.name, problem, {}, exc.status, diagnostics=diagnostics)
        residual = A_theta @ theta + A_lam @ lam
        diagnostics.update(residual_norm=float(np.linalg.norm(residual)), positive_multipliers=int((lam > 0).sum()))
        if not self._identifiable(A_eta, A_lam[:, lam > 0]):
            status = ILL_POSED
        return FittedResult(self.name, problem, {"theta": theta}, status, diagnostics=diagnostics)

    def _semidefinite(self, problem, A_theta: np.ndarray, A_lam: np.ndarray) -> tuple[np.ndarray, np.ndarray, str]:
        """(P2-6a) over the admissible set: min ||A_theta θ + A_lam λ|| s.t. λ >= 0 and the
        spec's normalisation, lower bounds and PSD blocks; returns (θ, λ, status).

        Raises
        ------
        SolveError
            If Clarabel fails or reports neither an optimal nor an inaccurate optimal solution.
        """
        theta, lam = cp.Variable(problem.n_params), cp.Variable(A_lam.shape[1], nonneg=True)
        program = cp.Problem(cp.Minimize(cp.norm(A_theta @ theta + A_lam @ lam, 2)),
                             parameter_constraints(problem, theta))
        try:
            program.solve(solver=cp.CLARABEL)
        except cp.error.SolverError as exc:
            raise SolveError(f"Clarabel failed on the semidefinite (P2-6a): {exc}", FAILED) from None
        status = {cp.OPTIMAL: OPTIMAL, cp.OPTIMAL_INACCURATE: INACCURATE}.get(program.status)
        if status is None or theta.value is None:
            raise SolveError(f"semidefinite (P2-6a): {program.status}", program.status or FAILED)
        lam_value = np.maximum(lam.value, 0.0) if A_lam.shape[1] else np.zeros(0)
        return problem.project_params(theta.value), lam_value, status

    def _identifiable(self, A_eta: np.ndarray, A_free_lam: np.ndarray) -> bool:
        """No direction of (eta, positive lambda) leaves the residual unchanged and moves eta
        (:func:`methods.numerics.shared_null_directions`)."""
        directions, _ = shared_null_directions([(A_eta, A_free_lam)], rtol=self.rank_tol)
        return directions.shape[1] == 0
