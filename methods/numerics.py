"""Rank decisions shared by the estimators: numerical rank, null spaces, identifiability.

Every estimator that asks whether its data determine its unknowns — the identifiability
checks of ``kkt-relaxed`` (P2-6a), ``kkt-ml`` (P2-7), ``shortest-path`` (P1-12) and
``riccati-convex`` (14), the second-order condition of the lower level of (P2-7), the affine
hull of candidate constraints (P1 §2.2), the exact least-squares solvers — decides which
singular values are zero by one rule.

The rule
--------
A singular value :math:`\\sigma_i` of a matrix :math:`M` counts as zero when

.. math::

    \\sigma_i \\le \\tau\\, \\sigma_{\\text{ref}}, \\qquad
    \\sigma_{\\text{ref}} = \\sigma_{\\max}(M) \\text{ unless a reference is given},

with :math:`\\tau` = :data:`RANK_RTOL` unless the estimator's ``rank_tol`` says otherwise.
The reference is the largest singular value of the system :math:`M` is a part of when
:math:`M` is a restriction or a projection of it (e.g. :math:`JZ` for :math:`J` on a subspace
spanned by an orthonormal :math:`Z`, or the part of a system that the other unknowns cannot
compensate): a part that is small relative to the whole is zero even where it is not small
relative to itself.  A matrix of zeros has rank 0 and its whole domain as null space.  The
rule is invariant to the scale of :math:`M`; it is the standard rank decision (NumPy's
``matrix_rank`` uses it with :math:`\\tau = \\epsilon \\max(m, n)`) with a tolerance that
admits the round-off of assembled KKT systems, whose entries are themselves computed.

Identifiability of shared unknowns
----------------------------------
A linear system :math:`M_s d + M_o w = 0` in *shared* unknowns :math:`d` (the parameters)
and *own* unknowns :math:`w` (multipliers, costates, a Riccati matrix) leaves :math:`d`
undetermined along the directions :math:`d` that some :math:`w` compensates:

.. math::

    \\mathcal N_s = \\{ d : M_s d \\in \\operatorname{range}(M_o) \\}
        = \\operatorname{null}\\big((I - Q Q^T) M_s\\big),
    \\qquad Q \\text{ an orthonormal basis of } \\operatorname{range}(M_o),

(:func:`shared_null_directions`).  Columns are scaled to unit norm first, so that the
decision does not depend on the units of the unknowns, and every rank decision is taken
relative to the largest singular value of the whole scaled system :math:`[M_s, M_o]`.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

__all__ = ["RANK_RTOL", "min_norm_solve", "null_space", "numerical_rank", "positive_definite_on", "range_basis",
           "shared_null_directions"]

#: relative singular-value threshold τ of the rank rule (see the module docstring)
RANK_RTOL = 1e-9


def _threshold(s: np.ndarray, rtol: float, reference: float | None) -> float:
    """τ σ_ref for the singular values ``s`` of a matrix (σ_ref = max(s) without a reference)."""
    return rtol * (float(s.max(initial=0.0)) if reference is None else float(reference))


def numerical_rank(M: np.ndarray, *, rtol: float = RANK_RTOL, reference: float | None = None) -> int:
    """Number of singular values of ``M`` above :math:`\\tau\\sigma_{\\text{ref}}`.

    Parameters
    ----------
    M : ndarray, shape (m, n)
    rtol : float
        :math:`\\tau`, relative to the largest singular value of ``M`` or to ``reference``.
    reference : float, optional
        :math:`\\sigma_{\\text{ref}}`, the largest singular value of the system ``M`` belongs to.
    """
    M = np.atleast_2d(np.asarray(M, dtype=float))
    if M.size == 0:
        return 0
    s = np.linalg.svd(M, compute_uv=False)
    return int((s > _threshold(s, rtol, reference)).sum())


def null_space(M: np.ndarray, *, rtol: float = RANK_RTOL, reference: float | None = None) -> np.ndarray:
    """Orthonormal basis (n, n - rank) of the numerical null space of ``M`` (m, n).

    The right singular vectors whose singular values count as zero (also those beyond m).
    """
    M = np.atleast_2d(np.asarray(M, dtype=float))
    n = M.shape[1]
    if M.shape[0] == 0 or n == 0:
        return np.eye(n)
    # the left singular vectors are not needed: a full U of a tall matrix would cost O(m^2)
    _, s, vt = np.linalg.svd(M, full_matrices=M.shape[0] < n)
    return vt[int((s > _threshold(s, rtol, reference)).sum()):].T


def range_basis(M: np.ndarray, *, rtol: float = RANK_RTOL, reference: float | None = None) -> np.ndarray:
    """Orthonormal basis (m, rank) of the numerical range (column space) of ``M`` (m, n)."""
    M = np.atleast_2d(np.asarray(M, dtype=float))
    if M.size == 0:
        return np.zeros((M.shape[0], 0))
    u, s, _ = np.linalg.svd(M, full_matrices=False)
    return u[:, s > _threshold(s, rtol, reference)]


def min_norm_solve(M: np.ndarray, b: np.ndarray, *, rtol: float = RANK_RTOL,
                   reference: float | None = None) -> np.ndarray:
    """Minimum-norm least-squares solution of :math:`Mx \\approx b`, singular values cut by the rule.

    :math:`x = V_r\\Sigma_r^{-1}U_r^Tb` over the singular values that do not count as zero.
    """
    M, b = np.atleast_2d(np.asarray(M, dtype=float)), np.asarray(b, dtype=float)
    if M.size == 0:
        return np.zeros((M.shape[1],) + b.shape[1:])
    u, s, vt = np.linalg.svd(M, full_matrices=False)
    keep = s > _threshold(s, rtol, reference)
    return vt[keep].T @ ((u[:, keep].T @ b) / (s[keep] if b.ndim == 1 else s[keep, None]))


def shared_null_directions(blocks: Sequence[tuple[np.ndarray, np.ndarray]], *, rtol: float = RANK_RTOL
                           ) -> tuple[np.ndarray, list[np.ndarray]]:
    """Directions of the shared unknowns that the data do not determine (see the module docstring).

    Parameters
    ----------
    blocks : sequence of (M_s, M_o)
        Row blocks of the system: the columns ``M_s`` (m_b, q) of the unknowns all blocks
        share and the columns ``M_o`` (m_b, r_b) of the block's own unknowns, i.e. the system
        :math:`[M_{s,1}, M_{o,1}, 0, ...; M_{s,2}, 0, M_{o,2}, ...]` with a block-diagonal
        own part.
    rtol : float
        :math:`\\tau` of the rank rule.

    Returns
    -------
    directions : ndarray, shape (q, k)
        Orthonormal basis of :math:`\\mathcal N_s` (k = 0 if the shared unknowns are identified).
    own_moves : list of ndarray, shapes (r_b, k)
        How each block's own unknowns move along ``directions`` (least squares,
        :math:`M_s d + M_o w = 0` to the rule's precision).
    """
    shared = np.vstack([np.asarray(s, dtype=float) for s, _ in blocks])
    q = shared.shape[1]
    scale_s = _column_norms(shared)
    scaled = [(np.asarray(s, dtype=float) / scale_s, np.asarray(o, dtype=float)) for s, o in blocks]
    scaled = [(s, o / _column_norms(o)) for s, o in scaled]
    reference = np.linalg.norm(_block_system(scaled), 2) if shared.size else 0.0
    residual, bases = [], []
    for s, o in scaled:          # the part of M_s that the block's own unknowns cannot compensate
        basis = range_basis(o, rtol=rtol, reference=reference)
        bases.append(basis)
        residual.append(s - basis @ (basis.T @ s))
    free = null_space(np.vstack(residual), rtol=rtol, reference=reference)   # scaled shared coordinates
    if free.shape[1] == 0:
        return np.zeros((q, 0)), [np.zeros((o.shape[1], 0)) for _, o in blocks]
    directions, triangle = np.linalg.qr(free / scale_s[:, None])             # back to the original units
    free = free @ np.linalg.inv(triangle)                                    # scaled coordinates of directions
    moves = []
    for (s, o), (_, o_raw) in zip(scaled, blocks):
        w = -min_norm_solve(o, s @ free, rtol=rtol, reference=reference)
        moves.append(w / _column_norms(np.asarray(o_raw, dtype=float))[:, None])
    return directions, moves


def positive_definite_on(H: np.ndarray, Z: np.ndarray | None = None, *, rtol: float = RANK_RTOL) -> bool:
    """Whether the symmetric ``H`` is positive definite on the range of the orthonormal ``Z``.

    The rank rule on :math:`Z^THZ` with the reference :math:`\\|H\\|_2`: its smallest
    eigenvalue must be positive and not count as zero, :math:`\\lambda_{\\min} > \\tau\\|H\\|_2`.
    True on a trivial subspace (``Z`` with no columns).
    """
    H = np.asarray(H, dtype=float)
    reduced = H if Z is None else Z.T @ H @ Z
    if reduced.size == 0:
        return True
    return bool(np.linalg.eigvalsh(reduced).min() > rtol * np.abs(np.linalg.eigvalsh(H)).max())


def _column_norms(M: np.ndarray) -> np.ndarray:
    """Euclidean column norms, 1 for zero columns (scaling them would divide by zero)."""
    norms = np.linalg.norm(M, axis=0)
    return np.where(norms > 0, norms, 1.0)


def _block_system(blocks: Sequence[tuple[np.ndarray, np.ndarray]]) -> np.ndarray:
    """The full matrix :math:`[M_s \\,|\\, \\operatorname{blockdiag}(M_o)]` of ``blocks``."""
    rows = sum(len(s) for s, _ in blocks)
    widths = [o.shape[1] for _, o in blocks]
    q = blocks[0][0].shape[1]
    M = np.zeros((rows, q + sum(widths)))
    row, col = 0, q
    for (s, o), w in zip(blocks, widths):
        M[row: row + len(s), :q] = s
        M[row: row + len(s), col: col + w] = o
        row, col = row + len(s), col + w
    return M
