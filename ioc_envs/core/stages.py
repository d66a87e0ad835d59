"""Per-stage derivatives of a stage-cost problem along a trajectory, and their condensation.

For problems of the form :math:`\\sum_i \\theta^T\\phi(x_i, u_i)`, :math:`x_{i+1} = f(x_i, u_i)`
(P1-2, P1-3) every optimality condition is assembled from the same stage quantities, evaluated
at the recorded :math:`(x_i, u_i)`, :math:`i = 0..e-1` — for any segment length :math:`e`, with
one vectorised CasADi call (exact derivatives):

* dynamics Jacobians :math:`A_i = \\partial f/\\partial x`, :math:`B_i = \\partial f/\\partial u`;
* the smooth part of the features, :math:`\\phi = h + D|c|` (:mod:`ioc_envs.core.nonsmooth`):
  :math:`\\partial h/\\partial(x, u)`, and the kink arguments :math:`c` with their Jacobians;
* the spec's stage constraints :math:`g(x_i, u_i) \\le 0` with their Jacobians.

**Condensation.**  With costates :math:`p_i`, the gradient of a Lagrangian
:math:`\\sum_i \\ell_i(x_i, u_i) + \\nu^T x_e` in the inputs, with the states eliminated
(P1-6, P1-8), is the backward recursion

.. math::

    \\nabla_{u_i} = \\partial_u \\ell_i + B_i^T p_{i+1}, \\qquad
    p_i = \\partial_x \\ell_i + A_i^T p_{i+1}, \\qquad p_e = \\nu ,

which :func:`condense` runs for many right-hand sides at once (the columns of a linear map
from unknowns — parameters, multipliers, subgradients — to the stationarity residual).
"""

from __future__ import annotations

import dataclasses
import functools
from typing import TYPE_CHECKING

import casadi as ca
import numpy as np

from ioc_envs.core.condensed import _call, _column
from ioc_envs.core.nonsmooth import AbsSplit
from ioc_envs.errors import UnsupportedProblemError

if TYPE_CHECKING:
    from ioc_envs.core.problem import ProblemSpec

__all__ = ["StageTerms", "StageFunctions", "stage_functions", "condense", "sign_at", "find_kinks",
           "bound_rows", "bound_values"]


@dataclasses.dataclass(frozen=True)
class StageTerms:
    """Stage quantities at :math:`(x_i, u_i)`, :math:`i = 0..e-1` (leading axis ``e``).

    Attributes
    ----------
    A, B : ndarray, shapes (e, n_x, n_x), (e, n_x, n_u)
        Dynamics Jacobians.
    hx, hu : ndarray, shapes (e, p, n_x), (e, p, n_u)
        Jacobians of the smooth part :math:`h` of the features.
    c, cx, cu : ndarray, shapes (e, n_k), (e, n_k, n_x), (e, n_k, n_u)
        Kink arguments and their Jacobians.
    g, gx, gu : ndarray, shapes (e, n_s), (e, n_s, n_x), (e, n_s, n_u)
        The spec's stage constraints ``constraints(x, u) <= 0`` and their Jacobians.
    D : ndarray, shape (p, n_k)
        Coefficients of :math:`|c|` in the features.
    """

    A: np.ndarray
    B: np.ndarray
    hx: np.ndarray
    hu: np.ndarray
    c: np.ndarray
    cx: np.ndarray
    cu: np.ndarray
    g: np.ndarray
    gx: np.ndarray
    gu: np.ndarray
    D: np.ndarray

    @property
    def n_stages(self) -> int:
        return self.A.shape[0]

    def feature_gradients(self, kinks: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Jacobians (e, p, n_x), (e, p, n_u) of :math:`\\phi`, with :math:`s = 0` at ``kinks``.

        Away from kinks :math:`\\nabla\\phi = \\nabla h + D\\,\\mathrm{diag}(\\mathrm{sign}\\,c)\\nabla c`;
        at a kink (``kinks[i, m]`` True) the term of :math:`c_m` is left out, to be supplied by
        a subgradient variable.
        """
        s = sign_at(self.c, kinks)
        weights = self.D[None, :, :] * s[:, None, :]          # (e, p, n_k)
        return self.hx + weights @ self.cx, self.hu + weights @ self.cu


def sign_at(c: np.ndarray, kinks: np.ndarray) -> np.ndarray:
    """:math:`\\mathrm{sign}(c)`, set to 0 where ``kinks`` is True."""
    return np.where(kinks, 0.0, np.sign(c))


def find_kinks(c: np.ndarray, states: np.ndarray, inputs: np.ndarray, tol: float) -> tuple[np.ndarray, np.ndarray]:
    """The kinks :math:`|c_{i,m}| \\le` ``tol`` :math:`\\cdot s_i` and the stage scales :math:`s_i = 1 + \\max|z_i|`.

    :math:`z_i = (x_i, u_i)`, so the tolerance is relative to the size of the stage; the
    scales (shape (e,)) serve the other relative tolerances of the stage, e.g. activity.
    Returns the kink mask, shape (e, n_k) like ``c``, and the scales.
    """
    e = len(inputs)
    scale = 1.0 + np.abs(np.hstack([states[:e], inputs])).max(axis=1)
    return np.abs(c) <= tol * scale[:, None], scale


def bound_rows(bounds) -> list[tuple[int, float]]:
    """``(j, sign)`` of the rows ``v_j - hi_j <= 0`` (+1) then ``lo_j - v_j <= 0`` (-1), finite ones.

    This is the order of :mod:`ioc_envs.core.condensed`; ``sign`` is the row's gradient in ``v_j``.
    """
    if bounds is None:
        return []
    lo, hi = bounds
    rows = []
    for j in range(len(lo)):
        rows += [(j, 1.0)] * bool(np.isfinite(hi[j])) + [(j, -1.0)] * bool(np.isfinite(lo[j]))
    return rows


def bound_values(bounds, values: np.ndarray) -> list[np.ndarray]:
    """Values of the rows of :func:`bound_rows` over the leading axis of ``values``."""
    lo, hi = bounds if bounds is not None else (None, None)
    return [values[:, j] - hi[j] if sign > 0 else lo[j] - values[:, j] for j, sign in bound_rows(bounds)]


def _stacked(out, rows: int, cols: int) -> np.ndarray:
    """Mapped CasADi output of ``vec(M)`` per stage, (rows*cols, e), to an (e, rows, cols) array."""
    arr = np.asarray(out, dtype=float)
    e = arr.shape[1] if arr.ndim == 2 else 0
    return arr.T.reshape(e, cols, rows).transpose(0, 2, 1)


class StageFunctions:
    """Compiled stage derivatives of one spec (build once, evaluate on any segment).

    Parameters
    ----------
    spec : ProblemSpec
        A spec with ``stage_features``.

    Raises
    ------
    UnsupportedProblemError
        If the spec's objective is not a sum of stage costs.
    """

    def __init__(self, spec: ProblemSpec):
        if spec.stage_features is None:
            raise UnsupportedProblemError(f"{spec.name} has trajectory features; stage derivatives need "
                                          "`stage_features` (ProblemSpec.from_stage_cost)")
        self.spec = spec
        n, m = spec.n_x, spec.n_u
        self.split: AbsSplit = spec.abs_split
        x, u = ca.SX.sym("x", n), ca.SX.sym("u", m)
        f = spec.condensed.step(x, u)
        h, c = self.split.smooth(x, u), self.split.kinks(x, u)
        if spec.constraints is not None:
            g = _column(_call(spec.constraints, (x, u), "constraints"), "constraints")
        else:
            g = ca.SX(0, 1)
        self.n_kinks, self.n_stage_constraints = c.numel(), g.numel()
        self._shapes = [(n, n), (n, m), (spec.n_params, n), (spec.n_params, m), (c.numel(), 1),
                        (c.numel(), n), (c.numel(), m), (g.numel(), 1), (g.numel(), n), (g.numel(), m)]
        outs = [ca.jacobian(f, x), ca.jacobian(f, u), ca.jacobian(h, x), ca.jacobian(h, u), c,
                ca.jacobian(c, x), ca.jacobian(c, u), g, ca.jacobian(g, x), ca.jacobian(g, u)]
        self._first = ca.Function("stage_first", [x, u], [ca.vec(ca.densify(o)) for o in outs])
        xu = ca.vertcat(x, u)
        hess = [ca.hessian(h[k], xu)[0] for k in range(spec.n_params)]
        hess_f = [ca.hessian(f[k], xu)[0] for k in range(n)]
        hess_c = [ca.hessian(c[k], xu)[0] for k in range(c.numel())]
        self._second = ca.Function("stage_second", [x, u], [
            ca.vec(ca.densify(ca.vertcat(*[ca.vec(H).T for H in blocks]))) if blocks else ca.SX(0, 1)
            for blocks in (hess, hess_f, hess_c)])
        if spec.terminal_features is not None:
            phi_t = _column(_call(spec.terminal_features, (x,), "terminal_features"), "terminal_features")
            self._terminal = ca.Function("terminal", [x], [
                ca.densify(ca.jacobian(phi_t, x)), ca.densify(phi_t),
                ca.vertcat(*[ca.vec(ca.densify(ca.hessian(phi_t[k], x)[0])).T for k in range(spec.n_params)])])
        else:
            self._terminal = None

    def evaluate(self, states: np.ndarray, inputs: np.ndarray) -> StageTerms:
        """Stage terms at ``states[:e]`` (e or e+1 rows) and ``inputs`` (e rows)."""
        e = len(inputs)
        outs = self._first(np.asarray(states[:e], dtype=float).T, np.asarray(inputs, dtype=float).T)
        arrays = [_stacked(o, r, c) for o, (r, c) in zip(outs, self._shapes)]
        A, B, hx, hu, c, cx, cu, g, gx, gu = arrays
        return StageTerms(A, B, hx, hu, c[:, :, 0], cx, cu, g[:, :, 0], gx, gu, self.split.D)

    def hessians(self, states: np.ndarray, inputs: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Second derivatives in :math:`(x, u)` per stage.

        Returns
        -------
        hh : ndarray, shape (e, p, n_x+n_u, n_x+n_u)
            Hessians of the smooth feature parts.
        hf : ndarray, shape (e, n_x, n_x+n_u, n_x+n_u)
            Hessians of the dynamics components.
        hc : ndarray, shape (e, n_k, n_x+n_u, n_x+n_u)
            Hessians of the kink arguments.
        """
        e, w = len(inputs), self.spec.n_x + self.spec.n_u
        outs = self._second(np.asarray(states[:e], dtype=float).T, np.asarray(inputs, dtype=float).T)
        sizes = (self.spec.n_params, self.spec.n_x, self.n_kinks)
        return tuple(np.asarray(o, dtype=float).reshape(k, w * w, e, order="F").transpose(2, 0, 1)
                     .reshape(e, k, w, w) if k else np.zeros((e, 0, w, w)) for o, k in zip(outs, sizes))

    def terminal_features(self, x_end: np.ndarray) -> np.ndarray:
        """Terminal features (p,) at ``x_end`` (zeros without them)."""
        if self._terminal is None:
            return np.zeros(self.spec.n_params)
        return np.asarray(self._terminal(np.asarray(x_end, dtype=float))[1], dtype=float).ravel()

    def terminal_gradient(self, x_end: np.ndarray) -> np.ndarray:
        """Jacobian (p, n_x) of the terminal features at ``x_end`` (zeros without them)."""
        if self._terminal is None:
            return np.zeros((self.spec.n_params, self.spec.n_x))
        return np.asarray(self._terminal(np.asarray(x_end, dtype=float))[0], dtype=float)

    def terminal_hessians(self, x_end: np.ndarray) -> np.ndarray:
        """Hessians (p, n_x, n_x) of the terminal features at ``x_end`` (zeros without them)."""
        n = self.spec.n_x
        if self._terminal is None:
            return np.zeros((self.spec.n_params, n, n))
        hess = np.asarray(self._terminal(np.asarray(x_end, dtype=float))[2], dtype=float)
        return hess.reshape(-1, n, n)  # symmetric blocks: the vec order does not matter


@functools.lru_cache(maxsize=32)
def stage_functions(spec: ProblemSpec) -> StageFunctions:
    """The compiled :class:`StageFunctions` of ``spec`` (cached per spec object)."""
    return StageFunctions(spec)


def condense(A: np.ndarray, B: np.ndarray, x_cols: np.ndarray, u_cols: np.ndarray,
             end: np.ndarray, *, costates: bool = False):
    """Eliminate the states: the input-gradient map of a Lagrangian linear in some unknowns.

    Parameters
    ----------
    A, B : ndarray, shapes (e, n_x, n_x), (e, n_x, n_u)
        Dynamics Jacobians along the segment.
    x_cols, u_cols : ndarray, shapes (e, n_x, q), (e, n_u, q)
        :math:`\\partial_x\\ell_i` and :math:`\\partial_u\\ell_i` as linear maps of q unknowns
        (a constant term is one more column with a fixed unknown 1).  ``x_cols[0]`` only
        enters the costate :math:`p_0`, which no input gradient uses (x_0 is fixed).
    end : ndarray, shape (n_x, q)
        The end costate :math:`p_e` as a linear map of the unknowns.
    costates : bool
        Also return the costates :math:`p_0..p_e`.

    Returns
    -------
    M : ndarray, shape (e * n_u, q)
        Rows :math:`\\nabla_{u_i}` for i = 0..e-1 (input-major within a stage).
    P : ndarray, shape (e + 1, n_x, q)
        The costates (only with ``costates=True``).
    """
    e = A.shape[0]
    out = np.empty((e,) + u_cols.shape[1:])
    P = np.empty((e + 1,) + end.shape) if costates else None
    p = end
    for i in range(e - 1, -1, -1):
        if costates:
            P[i + 1] = p
        out[i] = u_cols[i] + B[i].T @ p
        p = x_cols[i] + A[i].T @ p
    M = out.reshape(e * u_cols.shape[1], -1)
    if costates:
        P[0] = p
        return M, P
    return M
