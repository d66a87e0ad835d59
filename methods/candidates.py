"""Candidate constraint sets built from data (P1 §2.2, chapter III addendum, Table III-1).

Optimal data satisfy their constraints, (P1-9d), so every constraint of the demonstrator
contains the observed stage points :math:`z_i = [x_i; u_i]`.  P1 therefore proposes to take
sets that are *tight* around the data as candidates :math:`\\bar C(x, u) \\le 0` and let the
multipliers of the KKT conditions decide which candidates are constraints (P1-11):

* ``"input-bounds"`` — :math:`u \\le g_u`, :math:`-u \\le g_l` with the extreme observed inputs
  (P1-13), the pendulum's candidates;
* ``"box"`` — the same bounds on every component of :math:`[x; u]` (addendum, remedy ii);
* ``"convex-hull"`` — the facets :math:`P[x; u] \\le p` of the convex hull of the points
  (P1 §2.2, computed with Qhull [17]);
* ``"ellipsoid"`` — the minimum-volume ellipsoid :math:`\\|A z + b\\|_2^2 \\le 1` around the
  points (addendum, remedy iii), a convex program (maximise :math:`\\log\\det A`);
* ``"none"`` — no candidates (learning without constraints, P1 §3.2).

Points that span a lower-dimensional affine subspace (e.g. a segment with constant input)
get the hull or ellipsoid of that subspace plus both half-spaces of every direction
orthogonal to it, which are tight as well.  By construction every candidate is active at
some data point (Remark 3); only the multipliers say which ones matter.
"""

from __future__ import annotations

import dataclasses

import cvxpy as cp
import numpy as np
from scipy.spatial import ConvexHull, QhullError

from ioc_envs import ConfigError, DataError, SolveError
from ioc_envs.core.constraints import EllipsoidConstraint, LinearConstraint, StageConstraint
from methods.numerics import null_space, range_basis

__all__ = ["KINDS", "CandidateSet", "build_candidates"]

KINDS = ("input-bounds", "box", "convex-hull", "ellipsoid", "none")


@dataclasses.dataclass(frozen=True)
class CandidateSet:
    """Candidate stage constraints :math:`\\bar C_j(x, u) \\le 0` on :math:`z = [x; u]`.

    Linear rows :math:`P_j z - p_j \\le 0` come first, then (kind ``"ellipsoid"``) one row
    :math:`\\|A z + b\\|^2 - 1 \\le 0`.

    Attributes
    ----------
    kind : str
    labels : tuple of str
        One readable label per row, e.g. ``"u0 <= 5"``.
    P, p : ndarray, shapes (n_lin, n_x+n_u), (n_lin,)
    A, b : ndarray or None
        The ellipsoid, if any.
    tolerance : ndarray, shape (n_rows,)
        A row counts as active at a point where its value is at least ``-tolerance``.
    """

    kind: str
    labels: tuple[str, ...]
    P: np.ndarray
    p: np.ndarray
    A: np.ndarray | None = None
    b: np.ndarray | None = None
    tolerance: np.ndarray = dataclasses.field(default_factory=lambda: np.zeros(0))

    @property
    def n_rows(self) -> int:
        return len(self.labels)

    def values(self, Z: np.ndarray) -> np.ndarray:
        """:math:`\\bar C_j(z_i)` for points ``Z`` (e, n_x+n_u): shape (e, n_rows)."""
        out = [Z @ self.P.T - self.p]
        if self.A is not None:
            r = Z @ self.A.T + self.b
            out.append((r * r).sum(axis=1, keepdims=True) - 1.0)
        return np.hstack(out)

    def gradients(self, Z: np.ndarray) -> np.ndarray:
        """:math:`\\nabla_z \\bar C_j(z_i)`: shape (e, n_rows, n_x+n_u)."""
        out = [np.broadcast_to(self.P, (len(Z),) + self.P.shape)]
        if self.A is not None:
            out.append((2.0 * (Z @ self.A.T + self.b) @ self.A)[:, None, :])
        return np.concatenate(out, axis=1)

    def constraints(self) -> tuple[StageConstraint, ...]:
        """The rows as labelled stage constraints: half-spaces :math:`P_j z \\le p_j`, then the ellipsoid."""
        out: list[StageConstraint] = [LinearConstraint(label, tuple(map(float, row)), float(rhs))
                                      for label, row, rhs in zip(self.labels[: len(self.p)], self.P, self.p)]
        if self.A is not None:
            out.append(EllipsoidConstraint(self.labels[len(self.p)], tuple(tuple(map(float, r)) for r in self.A),
                                           tuple(map(float, self.b))))
        return tuple(out)

    def padded(self, n_x: int, n_extra: int) -> CandidateSet:
        """The same rows on :math:`[x; a; u]`: ``n_extra`` zero columns inserted after the ``n_x`` states.

        Candidates built on the original (x, u) of a problem, as rows on the lifted state
        :math:`(x, a)` of its stage form (:class:`ioc_envs.StageForm`), labels unchanged.
        """
        if n_extra == 0:
            return self

        def pad(M):
            return None if M is None else np.insert(M, [n_x] * n_extra, 0.0, axis=1)

        return dataclasses.replace(self, P=pad(self.P), A=pad(self.A))

    def select(self, rows) -> CandidateSet:
        """The candidate set of the given row indices."""
        rows = np.asarray(rows, dtype=int)
        n_lin = len(self.p)
        lin = rows[rows < n_lin]
        keep_ellipsoid = self.A is not None and (rows == n_lin).any()
        return CandidateSet(self.kind, tuple(self.labels[j] for j in rows), self.P[lin], self.p[lin],
                            self.A if keep_ellipsoid else None, self.b if keep_ellipsoid else None,
                            self.tolerance[rows])


def _names(n_x: int, n_u: int) -> list[str]:
    return [f"x{j}" for j in range(n_x)] + [f"u{j}" for j in range(n_u)]


def _linear_label(row: np.ndarray, rhs: float, names: list[str]) -> str:
    nz = np.flatnonzero(np.abs(row) > 1e-12)
    if len(nz) == 1:  # an axis-aligned bound
        j = nz[0]
        value = rhs / row[j] + 0.0    # no "-0" labels
        return f"{names[j]} <= {value:.6g}" if row[j] > 0 else f"{names[j]} >= {value:.6g}"
    terms = " ".join(f"{row[j]:+.4g}*{names[j]}" for j in nz)
    return f"{terms} <= {rhs:.6g}"


def _bounds(Z: np.ndarray, columns: range, names: list[str]) -> tuple[np.ndarray, np.ndarray, list[str]]:
    """Both bounds of every column in ``columns``: z_j <= max z_j and -z_j <= -min z_j."""
    rows, rhs = [], []
    for j in columns:
        e = np.zeros(Z.shape[1])
        e[j] = 1.0
        rows += [e, -e]
        rhs += [Z[:, j].max(), -Z[:, j].min()]
    P, p = np.array(rows).reshape(-1, Z.shape[1]), np.array(rhs)
    return P, p, [_linear_label(r, q, names) for r, q in zip(P, p)]


def _affine_frame(Z: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Centre, orthonormal basis of the affine hull (d, r) and of its complement (d, d - r).

    The rank rule of :mod:`methods.numerics` on the centred points, relative to the points
    themselves (:math:`\\|Z\\|_2`): centring leaves round-off of the size of the data, not of
    their spread.
    """
    centre = Z.mean(axis=0)
    reference = np.linalg.norm(Z, 2)
    return (centre, range_basis((Z - centre).T, reference=reference),
            null_space(Z - centre, reference=reference))


def _flat_rows(Z: np.ndarray, centre, complement) -> tuple[list, list]:
    """Both half-spaces of each direction orthogonal to the affine hull of the points."""
    rows, rhs = [], []
    for v in complement.T:
        level = float(v @ centre)
        rows += [v, -v]
        rhs += [level, -level]
    return rows, rhs


def _convex_hull(Z: np.ndarray, names: list[str], max_rows: int) -> CandidateSet:
    centre, basis, complement = _affine_frame(Z)
    rows, rhs = _flat_rows(Z, centre, complement)
    if basis.shape[1] == 1:
        t = (Z - centre) @ basis[:, 0]
        rows += [basis[:, 0], -basis[:, 0]]
        rhs += [t.max() + basis[:, 0] @ centre, -t.min() - basis[:, 0] @ centre]
    elif basis.shape[1] >= 2:
        try:
            hull = ConvexHull((Z - centre) @ basis)
        except QhullError as exc:
            raise DataError(f"convex hull of the data points failed: {exc}") from None
        eq = np.unique(np.round(hull.equations, 12), axis=0)   # merge coplanar simplices
        for normal, offset in zip(eq[:, :-1], eq[:, -1]):
            row = basis @ normal
            rows.append(row)
            rhs.append(-offset + row @ centre)
    if len(rows) > max_rows:
        raise ConfigError(f"the convex hull of the data has {len(rows)} facets (> max_candidates="
                          f"{max_rows}); use candidates='box' or 'ellipsoid' (chapter III addendum) or "
                          "raise max_candidates")
    P, p = np.array(rows).reshape(-1, Z.shape[1]), np.array(rhs)
    return CandidateSet("convex-hull", tuple(_linear_label(r, q, names) for r, q in zip(P, p)), P, p,
                        tolerance=np.full(len(p), 1e-9))


def _ellipsoid(Z: np.ndarray, names: list[str]) -> CandidateSet:
    """Minimum-volume ellipsoid {z : ||A z + b|| <= 1} in the affine hull (log-det program)."""
    centre, basis, complement = _affine_frame(Z)
    rows, rhs = _flat_rows(Z, centre, complement)
    r = basis.shape[1]
    Y = (Z - centre) @ basis
    if r == 0:
        raise DataError("all data points coincide; an ellipsoid candidate needs spread data")
    A = cp.Variable((r, r), PSD=True)
    b = cp.Variable(r)
    prob = cp.Problem(cp.Maximize(cp.log_det(A)), [cp.norm(Y @ A + np.ones((len(Y), 1)) @ cp.reshape(b, (1, r), order="F"),
                                                            2, axis=1) <= 1])
    prob.solve(solver=cp.CLARABEL)
    if prob.status not in ("optimal", "optimal_inaccurate"):
        raise SolveError(f"minimum-volume ellipsoid: {prob.status}", prob.status)
    A_r, b_r = A.value, b.value
    scale = np.linalg.norm(Y @ A_r.T + b_r, axis=1).max()     # make the outermost point tight
    A_full = (A_r / scale) @ basis.T
    b_full = b_r / scale - A_full @ centre
    P, p = np.array(rows).reshape(-1, Z.shape[1]), np.array(rhs)
    labels = tuple(_linear_label(row, q, names) for row, q in zip(P, p)) + ("ellipsoid(x, u) <= 1",)
    tol = np.r_[np.full(len(p), 1e-9), 1e-6]   # the ellipsoid touches the data to solver accuracy
    return CandidateSet("ellipsoid", labels, P, p, A_full, b_full, tol)


def _grouped(kind: str, Z: np.ndarray, names: list[str], groups, max_rows: int) -> CandidateSet:
    """Linear candidates of ``kind`` built on each group of columns of ``Z`` and embedded in the
    full stage point (P1 §4.2: angle, velocity and acceleration groups of the shoulder and the elbow)."""
    if kind == "ellipsoid":
        raise ConfigError("grouped candidates are linear (box, convex-hull); a candidate set holds one ellipsoid")
    rows, rhs, labels, tol = [], [], [], []
    for group in groups:
        cols = list(group)
        if kind == "convex-hull":
            part = _convex_hull(Z[:, cols], [names[j] for j in cols], max_rows)
        else:
            P, p, lab = _bounds(Z[:, cols], range(len(cols)), [names[j] for j in cols])
            part = CandidateSet(kind, tuple(lab), P, p, tolerance=np.zeros(len(p)))
        full = np.zeros((len(part.p), Z.shape[1]))
        full[:, cols] = part.P
        rows.append(full)
        rhs.append(part.p)
        labels += part.labels
        tol.append(part.tolerance)
    P, p = np.vstack(rows), np.concatenate(rhs)
    if len(p) > max_rows:
        raise ConfigError(f"the grouped candidates have {len(p)} rows (> max_candidates={max_rows})")
    return CandidateSet(kind, tuple(labels), P, p, tolerance=np.concatenate(tol))


def build_candidates(kind: str, Z: np.ndarray, n_x: int, n_u: int, *, max_rows: int = 500,
                     groups=None) -> CandidateSet:
    """Candidate constraints of ``kind`` tight around the points ``Z`` = rows :math:`[x_i; u_i]`.

    Parameters
    ----------
    kind : {"input-bounds", "box", "convex-hull", "ellipsoid", "none"}
    Z : ndarray, shape (N, n_x + n_u)
    n_x, n_u : int
    max_rows : int
        Largest admissible number of convex-hull facets.
    groups : sequence of sequences of int, optional
        Columns of ``Z`` on which separate ``"box"`` or ``"convex-hull"`` candidates are built
        (e.g. the shoulder angles, the elbow angle, ... of P1 §4.2); columns in no group get
        none (P1 §4.2: the object joints are modelled as unconstrained).  Default: all columns
        together.

    Raises
    ------
    ConfigError
        Unknown kind, a hull with more than ``max_rows`` facets, groups with an ellipsoid, or
        a group column outside ``Z``.
    DataError
        Degenerate data for the requested kind.
    """
    names = _names(n_x, n_u)
    if groups is not None and kind != "none":
        if any(not len(g) or min(g) < 0 or max(g) >= Z.shape[1] for g in groups):
            raise ConfigError(f"candidate groups must be non-empty column sets of the {Z.shape[1]} stage "
                              f"coordinates, got {groups}")
        if kind == "input-bounds":
            groups = [[j for j in g if j >= n_x] for g in groups if any(j >= n_x for j in g)]
        return _grouped(kind, Z, names, groups, max_rows)
    if kind == "none":
        return CandidateSet("none", (), np.zeros((0, n_x + n_u)), np.zeros(0))
    if kind in ("input-bounds", "box"):
        P, p, labels = _bounds(Z, range(n_x, n_x + n_u) if kind == "input-bounds" else range(n_x + n_u), names)
        return CandidateSet(kind, tuple(labels), P, p, tolerance=np.full(len(p), 0.0))
    if kind == "convex-hull":
        return _convex_hull(Z, names, max_rows)
    if kind == "ellipsoid":
        return _ellipsoid(Z, names)
    raise ConfigError(f"unknown candidate set {kind!r}; choose one of {KINDS}")
