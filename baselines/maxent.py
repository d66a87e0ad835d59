"""Shared pieces of the maximum-entropy baselines of thesis chapter IV §2.2.

Math
----
The spec's objective is a cost :math:`\\theta^T\\phi(x_0, U)`; the maximum-entropy model (8)
of [39] is stated for the reward :math:`r_w(x_0, U) = -w^T\\phi(x_0, U)`,

.. math::

    p(U \\mid x_0, w) = \\frac{\\exp(r_w(x_0, U))}{Z_w(x_0)}, \\qquad
    Z_w(x_0) = \\int \\exp(r_w(x_0, \\tilde U))\\, d\\tilde U .                       \\tag{8}

**Scale.**  The forward problem is invariant to the scale of the cost, which is why the spec
fixes it by a normalisation :math:`c^T\\theta = v`.  The likelihood (8) is not: writing
:math:`w = \\beta\\theta` with :math:`\\theta` normalised, :math:`\\beta > 0` is the
*rationality* (inverse temperature) of the demonstrator.  The baselines maximise over
:math:`w` — over :math:`\\theta` and :math:`\\beta` jointly, as [39], [41], [53], [54] do —
and report the normalised :math:`\\theta = w/\\beta`, which is what ``plan(x0)`` and the
scale-invariant metrics use.  On noise-free demonstrations the likelihood keeps increasing as
:math:`\\beta \\to \\infty` (a perfectly rational demonstrator), so :math:`\\beta` is capped at
``max_rationality``; whether the cap is active is reported in the diagnostics.

**Coordinates.**  With the normalised parametrisation :math:`\\theta = \\theta_0 + E\\eta` of
:func:`methods.normalised.normalised_parametrisation` (one parameter of the normalisation
eliminated), the reward weights are :math:`w = \\beta\\theta = \\beta\\theta_0 + E\\omega` with
:math:`\\omega = \\beta\\eta` the unnormalised free weights.  The coordinates
:math:`y = (\\xi, m, \\beta)` make the spec's admissible set (6b) a box:

* an entry :math:`i` outside the PSD blocks: :math:`\\omega_i = \\xi_i + \\beta\\ell_{f,i}`
  (:math:`\\ell_f` is the lower bound :math:`\\ell` with :math:`-\\infty` replaced by 0), so
  :math:`\\eta_i \\ge \\ell_i \\Leftrightarrow \\xi_i \\ge 0`;
* a PSD block :math:`W = \\beta Q` (:attr:`ioc_envs.ProblemSpec.psd_blocks`):
  :math:`W = MM^T` with :math:`M` lower triangular, :math:`m` its entries and
  :math:`M_{aa} \\ge 0` (the Cholesky factor), so :math:`Q \\succeq 0` for every :math:`y`
  in the box;
* :math:`0 \\le \\beta \\le \\beta_{max}`.

Every :math:`w_i` is then a quadratic function of :math:`y`,
:math:`w_i = T_i y + \\tfrac12 y^TB_iy` (:math:`B = 0` without PSD blocks), and a
log-likelihood :math:`\\ell(w)` with gradient :math:`g` and Hessian :math:`H` has
:math:`\\nabla_y = J^Tg`, :math:`\\nabla_y^2 = J^THJ + \\sum_i g_iB_i` with
:math:`J = T + By`.  The projected Newton solver of :mod:`methods.projected_newton`
applies, so **every estimate is admissible by construction** (lower bounds and PSD blocks).
Without PSD blocks the map is linear and a likelihood concave in :math:`w` stays concave in
:math:`y`; with them it is not, but every local maximiser with a full-rank factor is global
for a concave likelihood (the factorisation is a diffeomorphism onto the positive definite
matrices), and one on a singular block is a maximiser on that face.  The factor
coordinates have a saddle at :math:`M = 0`, so starting points have positive definite
blocks.  Newton steps on the curved image of a ray :math:`w = s w_0` are slow where the
scale runs off (noise-free data), so :func:`maximise_admissible` first ascends in the
linear coordinates (lower bounds only) and switches to the factor coordinates only if that
maximiser has an indefinite block: an answer that is already admissible is not changed by
the constraint.  Not expressible, so not supported (``supports()`` is False with the reason): a
normalisation that can only be eliminated through a PSD-block entry, a parameter in two
blocks, and a finite lower bound on a block entry other than 0 on its diagonal.

**Sampled partition functions** (10), (11).  With samples :math:`U^{(k)}` and log weights
:math:`a_k` (0 for (10), :math:`\\log z_k - \\log K` for (11)),

.. math::

    \\ell(w) = \\sum_d \\Big[-w^T\\phi_d - \\log\\sum_k \\exp(a_{dk} - w^T\\Phi_{dk})\\Big]
               - \\tfrac{\\lambda}{2}\\|w\\|^2 ,

a log-sum-exp of affine functions (concave), with gradient
:math:`\\sum_d (-\\phi_d + \\mathbb{E}_{\\pi_d}\\Phi_d) - \\lambda w` and Hessian
:math:`-\\sum_d \\operatorname{Cov}_{\\pi_d}\\Phi_d - \\lambda I`, where :math:`\\pi_d` are the
softmax weights of the samples.  The optional Gauss prior :math:`\\lambda` is the ridge prior
of chapter IV ("Discussion of the prior").
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from ioc_envs import ProblemSpec, UnsupportedProblemError
from methods.base import FAILED, INACCURATE, OPTIMAL, FittedResult
from methods.normalised import NormalisedEstimator, normalised_parametrisation
from methods.projected_newton import AscentResult, maximise

__all__ = ["RewardScale", "MaxEntEstimator", "lower_factor", "blocks_psd", "maximise_admissible",
           "sampled_log_likelihood", "fitted_result"]


def lower_factor(S: np.ndarray) -> np.ndarray:
    """Lower-triangular :math:`M` with non-negative diagonal and :math:`MM^T = S` for a PSD ``S``.

    The Cholesky factor where ``S`` is positive definite; for a singular ``S`` the triangular
    factor of a symmetric square root (``S`` = :math:`FF^T`, :math:`F^T = QR`, :math:`M = R^T`).
    """
    vals, vecs = np.linalg.eigh(0.5 * (S + S.T))
    root = vecs * np.sqrt(np.maximum(vals, 0.0))
    M = np.linalg.qr(root.T, mode="r").T
    return M * np.where(np.diag(M) < 0, -1.0, 1.0)


def _block_positions(problem: ProblemSpec, kept: np.ndarray) -> list[np.ndarray]:
    """Per PSD block, the (n, n) positions of its entries among the free weights ``kept``.

    Raises
    ------
    UnsupportedProblemError
        Where the block is not expressible in factor coordinates (module docstring).
    """
    index = {name: i for i, name in enumerate(problem.param_names)}
    where = {int(k): pos for pos, k in enumerate(kept)}
    lower, seen, blocks = problem.lower_bounds(), set(), []
    for label, matrix in problem.psd_blocks:
        params = np.array([[index[name] for name in row] for row in matrix])
        missing = sorted({problem.param_names[i] for i in params.ravel() if i not in where})
        if missing:
            raise UnsupportedProblemError(
                f"the normalisation of {problem.name} is eliminated through {missing} of PSD block {label}; "
                "the factor coordinates need it outside the blocks")
        if seen & set(params.ravel().tolist()):
            raise UnsupportedProblemError(f"PSD block {label} of {problem.name} shares parameters with another block")
        seen |= set(params.ravel().tolist())
        diagonal = np.eye(len(params), dtype=bool)
        bad = [problem.param_names[i] for i, on_diag in zip(params.ravel(), diagonal.ravel())
               if np.isfinite(lower[i]) and not (on_diag and lower[i] == 0.0)]
        if bad:
            raise UnsupportedProblemError(
                f"lower bounds on {sorted(set(bad))} of PSD block {label} of {problem.name} are not expressible in "
                "its Cholesky coordinates (only 0 on the diagonal, implied by the block, is)")
        blocks.append(np.vectorize(where.get)(params))
    return blocks


class RewardScale:
    """The coordinates :math:`y = (\\xi, m, \\beta)` of the reward weights :math:`w(y)` (module docstring).

    Parameters
    ----------
    problem : ProblemSpec
        Supplies the normalisation, the admissible lower bounds and the PSD blocks.
    max_rationality : float
        Cap :math:`\\beta_{max}` of the rationality.
    factor_blocks : bool
        Give the PSD blocks factor coordinates (admissible by construction); with False they
        are ordinary entries (only the lower bounds are in the box), the linear coordinates
        of the first phase of :func:`maximise_admissible`.

    Attributes
    ----------
    problem : ProblemSpec
    max_rationality : float
    lower, upper : ndarray, shape (n_y,)
        Bounds of ``y``.

    Raises
    ------
    UnsupportedProblemError
        If the admissible set has no box form in these coordinates.
    """

    def __init__(self, problem: ProblemSpec, max_rationality: float, factor_blocks: bool = True):
        self.problem, self.max_rationality = problem, float(max_rationality)
        theta0, E, j = normalised_parametrisation(problem)
        kept = np.delete(np.arange(problem.n_params), j)
        self._blocks = _block_positions(problem, kept) if factor_blocks else []
        index = {name: i for i, name in enumerate(problem.param_names)}
        position = {int(k): pos for pos, k in enumerate(kept)}
        diagonals = [position[index[row[a]]] for _, matrix in problem.psd_blocks for a, row in enumerate(matrix)
                     if index[row[a]] in position]
        self._diagonal = np.isin(np.arange(len(kept)), diagonals)
        ell = problem.lower_bounds()[kept]
        in_block = np.zeros(len(kept), dtype=bool)
        for pos in self._blocks:
            in_block[pos.ravel()] = True
        self._bounded = np.isfinite(ell)
        self._ell_f = np.where(self._bounded, ell, 0.0)
        self._free = np.flatnonzero(~in_block)
        self._theta0, self._E = theta0, E
        # omega = A y + 1/2 y^T C y (free weights), then w = E omega + beta theta0
        factors = [np.tril_indices(len(pos)) for pos in self._blocks]
        n_y = len(self._free) + sum(len(rows) for rows, _ in factors) + 1
        A, C = np.zeros((len(kept), n_y)), np.zeros((len(kept), n_y, n_y))
        A[self._free, np.arange(len(self._free))] = 1.0
        A[self._free, -1] = self._ell_f[self._free]
        self._factor_slices, offset = [], len(self._free)
        for pos, (rows, cols) in zip(self._blocks, factors):
            entry = {(a, b): offset + k for k, (a, b) in enumerate(zip(rows, cols))}
            for a, b in zip(rows, cols):          # (M M^T)_ab = sum_{c <= b} M_ac M_bc, a >= b
                for c in range(b + 1):
                    C[pos[a, b], entry[a, c], entry[b, c]] += 1.0
                    C[pos[a, b], entry[b, c], entry[a, c]] += 1.0
            self._factor_slices.append((slice(offset, offset + len(rows)), rows, cols))
            offset += len(rows)
        self._T = E @ A
        self._T[:, -1] += theta0
        self._B = np.einsum("pk,kij->pij", E, C)
        on_factor_diagonal = np.zeros(n_y, dtype=bool)
        for sl, rows, cols in self._factor_slices:
            on_factor_diagonal[sl] = rows == cols
        self.lower = np.full(n_y, -np.inf)
        self.lower[: len(self._free)] = np.where(self._bounded[self._free], 0.0, -np.inf)
        self.lower[on_factor_diagonal] = 0.0
        self.lower[-1] = 0.0
        self.upper = np.full(n_y, np.inf)
        self.upper[-1] = self.max_rationality

    def weights(self, y: np.ndarray) -> np.ndarray:
        """Unnormalised reward weights :math:`w(y)` (spec order)."""
        return self._T @ y + 0.5 * np.einsum("pij,i,j->p", self._B, y, y)

    def theta(self, y: np.ndarray) -> np.ndarray:
        """The normalised parameter vector :math:`\\theta = w / \\beta` (spec order)."""
        return self.weights(y) / y[-1]

    def rationality(self, y: np.ndarray) -> float:
        return float(y[-1])

    def coordinates(self, theta: np.ndarray, beta: float) -> np.ndarray:
        """``y`` for a normalised admissible ``theta`` and rationality ``beta``."""
        omega = beta * np.linalg.lstsq(self._E, np.asarray(theta, dtype=float) - self._theta0, rcond=None)[0]
        y = np.zeros(len(self.lower))
        y[: len(self._free)] = omega[self._free] - beta * self._ell_f[self._free]
        for pos, (sl, rows, cols) in zip(self._blocks, self._factor_slices):
            y[sl] = lower_factor(omega[pos])[rows, cols]
        y[-1] = beta
        return y

    def initial_theta(self, rng: np.random.Generator) -> np.ndarray:
        """A random admissible normalised theta: bounded entries and PSD-block diagonals
        ``lower + U(0.5, 1.5)``, the others 0 (so the blocks are positive definite)."""
        draw = rng.uniform(0.5, 1.5, len(self._ell_f))
        eta = self._ell_f + np.where(self._bounded | self._diagonal, draw, 0.0)
        return self._theta0 + self._E @ eta

    def lowest_theta(self) -> np.ndarray:
        """The normalised theta with every bounded entry at its lower bound, the others 0, and the
        PSD blocks at ``1e-6`` times the identity (positive definite, off the saddle at 0)."""
        eta = np.where(self._diagonal, 1e-6, self._ell_f)
        return self._theta0 + self._E @ eta

    def chain(self, y: np.ndarray, value: float, grad_w: np.ndarray, hess_w: np.ndarray):
        """Objective, gradient and Hessian in ``y`` from those in ``w`` at ``y``."""
        J = self._T + self._B @ y
        return value, J.T @ grad_w, J.T @ hess_w @ J + np.tensordot(grad_w, self._B, 1)


def blocks_psd(problem: ProblemSpec, w: np.ndarray, tol: float = 1e-8) -> bool:
    """Whether every PSD block of ``w`` (any positive scale) is PSD to ``tol`` relative to its largest entry."""
    slack = tol * max(float(np.abs(w).max()), 1e-300)
    return all(np.linalg.eigvalsh(M).min() >= -slack for M in problem.psd_matrices(w).values())


def maximise_admissible(objective: Callable, theta: np.ndarray, beta: float, scale: RewardScale,
                        **options) -> tuple[RewardScale, AscentResult | None]:
    """Maximise a log-likelihood over the admissible reward weights, from ``beta * theta``.

    Phase 1 ascends in the linear coordinates (``factor_blocks=False``: lower bounds only).
    If its end point has PSD blocks — in particular whenever the maximiser without the
    blocks' constraint is admissible — that is the answer, unchanged by the constraint.
    Otherwise phase 2 ascends in the factor coordinates of ``scale`` from the last admissible
    point on the segment from the start to the phase-1 end (0.1 % short of it, off the
    saddle of the factor coordinates at a singular block), or from the start itself if that
    point is outside the likelihood's domain; for a concave likelihood the maximiser is then
    on the boundary of the PSD cone, which the factor coordinates reach with a zero diagonal
    entry.  (The PSD projection of the phase-1 end is no good start: far from the
    constrained maximiser when the block is very indefinite, and the factor coordinates
    converge slowly there.)  Without PSD blocks there is one phase.

    Parameters
    ----------
    objective : callable
        ``objective(w) -> (value, gradient, hessian)`` in the reward weights, or ``None``
        outside the likelihood's domain.
    theta, beta : ndarray, float
        Admissible normalised start and its rationality.
    scale : RewardScale
        The factor coordinates of the problem (phase 2).
    **options
        Passed to :func:`methods.projected_newton.maximise`.

    Returns
    -------
    scale : RewardScale
        The coordinates of the result (for :func:`fitted_result`).
    result : AscentResult or None
        ``None`` if the start is outside the likelihood's domain.
    """
    problem = scale.problem

    def ascend(coords: RewardScale, start: np.ndarray, rationality: float):
        def in_coords(y):
            out = objective(coords.weights(y))
            return None if out is None else coords.chain(y, *out)

        return maximise(in_coords, coords.coordinates(start, rationality), coords.lower, coords.upper, **options)

    if not problem.psd_blocks:
        return scale, ascend(scale, theta, beta)
    linear = RewardScale(problem, scale.max_rationality, factor_blocks=False)
    result = ascend(linear, theta, beta)
    if result is None or blocks_psd(problem, linear.weights(result.y)):
        return linear, result
    # the last admissible point on the segment from the start to the phase-1 maximiser: the feasible set
    # is convex and the likelihood concave, so it is at least as likely as the start (bisection)
    start, end = beta * np.asarray(theta, dtype=float), linear.weights(result.y)
    inside, outside = 0.0, 1.0
    for _ in range(50):
        middle = 0.5 * (inside + outside)
        inside, outside = (middle, outside) if blocks_psd(problem, start + middle * (end - start), 0.0) \
            else (inside, middle)
    w = start + 0.999 * inside * (end - start)             # just inside: off the saddle at a singular block
    c, v = problem.normalization.coefficients(problem.param_names), problem.normalization.value
    boundary = ascend(scale, w * v / (c @ w), (c @ w) / v)
    return scale, ascend(scale, theta, beta) if boundary is None else boundary


class MaxEntEstimator(NormalisedEstimator):
    """A maximum-entropy baseline: supported where :class:`RewardScale` has a box form of the
    admissible set, so that ``supports()`` is False (with the reason) where ``fit`` would fail."""

    @classmethod
    def check_problem(cls, problem: ProblemSpec) -> None:
        RewardScale(problem, 1.0)


def sampled_log_likelihood(w: np.ndarray, phi_demo: np.ndarray, phi_samples: np.ndarray,
                           log_weights: np.ndarray, prior_weight: float = 0.0):
    """The sampled maximum-entropy log-likelihood (10)/(11), its gradient and Hessian in ``w``.

    Parameters
    ----------
    w : ndarray, shape (p,)
        Unnormalised reward weights (reward :math:`-w^T\\phi`).
    phi_demo : ndarray, shape (D, p)
    phi_samples : ndarray, shape (D, K, p)
    log_weights : ndarray, shape (D, K)
        :math:`a_{dk}`: 0 for (10), log importance weight minus :math:`\\log K` for (11).
    prior_weight : float
        :math:`\\lambda` of the Gauss prior.

    Returns
    -------
    value, grad, hess, ess
        ``ess`` (D,) is the effective sample size :math:`1/\\sum_k\\pi_{dk}^2` per demonstration.
    """
    logits = log_weights - phi_samples @ w                     # (D, K)
    top = logits.max(axis=1, keepdims=True)
    expo = np.exp(logits - top)
    total = expo.sum(axis=1, keepdims=True)
    pi = expo / total
    log_z = (top + np.log(total)).ravel()
    mean = np.einsum("dk,dkp->dp", pi, phi_samples)
    centred = phi_samples - mean[:, None, :]
    cov = np.einsum("dk,dkp,dkq->pq", pi, centred, centred)
    prior = np.broadcast_to(np.asarray(prior_weight, dtype=float), w.shape)
    value = float(-(phi_demo @ w).sum() - log_z.sum() - 0.5 * w @ (prior * w))
    grad = (mean - phi_demo).sum(axis=0) - prior * w
    hess = -cov - np.diag(prior)
    return value, grad, hess, 1.0 / (pi ** 2).sum(axis=1)


def fitted_result(method: str, problem: ProblemSpec, scale: RewardScale, result: AscentResult | None,
                  diagnostics: dict) -> FittedResult:
    """The fitted result of a likelihood maximisation in the coordinates of ``scale``.

    Status ``"optimal"`` if the ascent converged, ``"optimal_inaccurate"`` at its iteration
    cap, and ``"failed"`` (no theta) if it had no admissible start (``result is None``) or
    ended at rationality 0, where the normalised theta does not exist: the likelihood then
    prefers zero weight on the parameter(s) the normalisation fixes.
    """
    if result is None:
        diagnostics.setdefault("error", "no admissible starting parameters inside the likelihood's domain")
        return FittedResult(method, problem, {}, FAILED, diagnostics=diagnostics)
    beta = scale.rationality(result.y)
    diagnostics.update({"iterations": result.iterations, "rejected_steps": result.rejected,
                        "newton_decrement": float(result.decrement), "log_likelihood": result.value,
                        "rationality": beta, "rationality_capped": bool(beta >= scale.max_rationality * (1 - 1e-12))})
    if not beta > 0:
        fixed = [name for name, _ in problem.normalization.weights]
        found = "is maximal" if result.converged else "ascent stopped, not converged,"
        diagnostics["error"] = (f"the likelihood {found} at zero weight on {fixed}, which the normalisation "
                                "fixes: no normalised theta explains the data (are constraints the spec does not "
                                "state active, or do the samples and the prior not resolve that weight?)")
        return FittedResult(method, problem, {}, FAILED, diagnostics=diagnostics)
    return FittedResult(method, problem, {"theta": scale.theta(result.y)},
                        OPTIMAL if result.converged else INACCURATE, diagnostics=diagnostics)
