"""Stage features with absolute values, split into a smooth part and kinks.

A stage cost such as the pendulum's :math:`x^TQx + r|u| + u^2` (P1 §3) is not differentiable
where :math:`u = 0`.  Every feature map written with ``ca.fabs`` is split here into

.. math::

    \\phi(x, u) = h(x, u) + D\\,|c(x, u)| ,

with a smooth :math:`h` (p entries), the *kink arguments* :math:`c` (one per ``ca.fabs`` node,
:math:`n_k` entries) and a constant matrix :math:`D \\in \\mathbb{R}^{p \\times n_k}`.  The
subdifferential of :math:`\\theta^T\\phi` in :math:`(x, u)` is then

.. math::

    \\nabla h^T\\theta + \\sum_m \\beta_m\\, s_m \\nabla c_m , \\qquad
    \\beta = D^T\\theta, \\quad s_m = \\operatorname{sign} c_m \\text{ if } c_m \\ne 0, \\;
    s_m \\in [-1, 1] \\text{ if } c_m = 0 ,

which is what the KKT-based estimators put into the stationarity condition (a subgradient
variable :math:`w_m = \\beta_m s_m`, :math:`|w_m| \\le \\beta_m`, at every kink), and what the
forward solver of :mod:`ioc_envs.core.shooting` makes smooth with epigraph variables
:math:`a_m \\ge |c_m|`.

The split replays the compiled CasADi algorithm of the feature map instruction by instruction
and replaces the result of every ``fabs`` by a fresh symbol :math:`a_m`; the features must be
affine in those symbols with constant coefficients (checked).  Other nonsmooth operations
(``fmin``, ``fmax``, ``sign``, ...) are left to their CasADi derivatives.
"""

from __future__ import annotations

import dataclasses

import casadi as ca
import numpy as np

from ioc_envs.core.condensed import _column
from ioc_envs.errors import SpecError

__all__ = ["AbsSplit", "split_abs"]


@dataclasses.dataclass(frozen=True)
class AbsSplit:
    """:math:`\\phi(x,u) = h(x,u) + D|c(x,u)|` for one stage feature map.

    Attributes
    ----------
    smooth : casadi.Function
        ``h(x, u)`` (p entries).
    kinks : casadi.Function
        ``c(x, u)`` (n_k entries; empty when the features have no ``fabs``).
    D : ndarray, shape (p, n_k)
        Constant coefficients of :math:`|c|` in the features.
    """

    smooth: ca.Function
    kinks: ca.Function
    D: np.ndarray

    @property
    def n_kinks(self) -> int:
        return self.D.shape[1]


def _replay(fn: ca.Function, args: list, what: str) -> tuple[ca.SX, list[ca.SX], list[ca.SX]]:
    """Re-evaluate the algorithm of ``fn`` on ``args``, replacing every ``fabs`` by a symbol.

    Returns the rebuilt output column, the kink arguments c_m and their symbols a_m.
    """
    work: dict[int, ca.SX] = {}
    out = [ca.SX(0)] * fn.nnz_out(0)
    kink_args: list[ca.SX] = []
    symbols: list[ca.SX] = []
    for k in range(fn.n_instructions()):
        op, i, o = fn.instruction_id(k), fn.instruction_input(k), fn.instruction_output(k)
        if op == ca.OP_INPUT:
            work[o[0]] = args[i[0]][i[1]]
        elif op == ca.OP_OUTPUT:
            out[o[1]] = work[i[0]]
        elif op == ca.OP_CONST:
            work[o[0]] = ca.SX(fn.instruction_constant(k))
        elif op == ca.OP_FABS:
            arg = work[i[0]]
            m = next((j for j, c in enumerate(kink_args) if ca.is_equal(c, arg, 32)), None)
            if m is None:
                kink_args.append(arg)
                symbols.append(ca.SX.sym(f"abs{len(symbols)}"))
                m = len(symbols) - 1
            work[o[0]] = symbols[m]
        elif len(i) == 1:
            work[o[0]] = ca.SX.unary(op, work[i[0]])
        elif len(i) == 2:
            work[o[0]] = ca.SX.binary(op, work[i[0]], work[i[1]])
        else:
            raise SpecError(f"{what}: unsupported CasADi operation {op} (function calls inside "
                            "features cannot be split into a smooth part and kinks)")
    return ca.vertcat(*out), kink_args, symbols


def split_abs(features, n_x: int, n_u: int, what: str = "stage_features") -> AbsSplit:
    """Split a stage feature map ``phi(x, u)`` into :math:`h + D|c|` (see the module docstring).

    Parameters
    ----------
    features : callable
        ``phi(x, u)`` on CasADi column vectors, as given to :class:`~ioc_envs.ProblemSpec`.
    n_x, n_u : int
        State and input dimension.
    what : str
        Name used in error messages.

    Raises
    ------
    SpecError
        If the features are not affine in their absolute values with constant coefficients,
        or the split does not reproduce them.
    """
    x, u = ca.SX.sym("x", n_x), ca.SX.sym("u", n_u)
    phi = ca.densify(_column(features(x, u), what))
    fn = ca.Function("phi", [x, u], [phi])
    rebuilt, kink_args, symbols = _replay(fn, [x, u], what)
    a = ca.vertcat(*symbols) if symbols else ca.SX(0, 1)
    c = ca.vertcat(*kink_args) if kink_args else ca.SX(0, 1)
    jac_a = ca.jacobian(rebuilt, a)
    if ca.depends_on(jac_a, ca.vertcat(x, u, a)):
        raise SpecError(f"{what}: absolute values must enter the features linearly with constant "
                        "coefficients, e.g. r * fabs(u) (found a coefficient that depends on x, u "
                        "or another absolute value)")
    D = np.asarray(ca.evalf(jac_a)).reshape(phi.numel(), len(symbols))
    smooth = ca.substitute(rebuilt, a, ca.DM.zeros(a.numel()))
    split = AbsSplit(ca.Function("h", [x, u], [smooth]), ca.Function("c", [x, u], [c]), D)
    _check_split(fn, split, n_x, n_u, what)
    return split


def _check_split(fn: ca.Function, split: AbsSplit, n_x: int, n_u: int, what: str) -> None:
    """h + D|c| must equal phi at random points (guards the instruction replay)."""
    rng = np.random.default_rng(0)
    for _ in range(3):
        x, u = rng.standard_normal(n_x), rng.standard_normal(n_u)
        phi = np.asarray(fn(x, u)).ravel()
        rebuilt = np.asarray(split.smooth(x, u)).ravel() + split.D @ np.abs(np.asarray(split.kinks(x, u)).ravel())
        if not np.allclose(phi, rebuilt, rtol=1e-10, atol=1e-10):
            raise SpecError(f"{what}: could not split the features into smooth part and kinks")
