"""Plain-Python kernels of small CasADi SX functions, for the environments' step path.

A call of a compiled CasADi ``Function`` costs some 30 µs of argument conversion, however
small the expression: for a pendulum step, a dozen floating-point operations, that is most of
the step of an environment.  An SX function is a straight-line program: its *algorithm* is a
list of instructions (load an input entry, a constant, apply a unary or binary operation,
store an output entry) on a work vector.  :func:`python_kernel` translates that list
instruction by instruction into Python source and compiles it, once, in one of two flavours:

``scalar``
    the arguments are Python floats (one state) and the operations are Python's float
    arithmetic and :mod:`math`: the same IEEE double operations in the same order as
    CasADi's virtual machine, so the results are the ones CasADi computes.  Where Python
    would raise instead of returning inf or NaN (division by zero, ``math.log(-1)``,
    overflow), the kernel raises ``ArithmeticError`` or ``ValueError``; callers fall back to
    the CasADi function for that call.
``vector``
    every argument is a numpy array (N,) of one entry over N copies, and the operations are
    numpy ufuncs (IEEE results, NaN/inf instead of exceptions); numpy's vectorised
    transcendental functions may differ from the C library's in the last bit.

Only elementwise SX operations are translated; a function with another one (a call of an
embedded function, a matrix operation of MX) raises :class:`UnsupportedOperation`, and the
caller keeps the CasADi function.
"""

from __future__ import annotations

import math
from collections.abc import Callable

import casadi as ca
import numpy as np

__all__ = ["UnsupportedOperation", "python_kernel"]


class UnsupportedOperation(Exception):
    """The function holds an operation the translation does not cover (callers keep CasADi)."""


def _scalar_sign(a):
    return 1.0 if a > 0 else -1.0 if a < 0 else a


def _scalar_pow(a, b):
    return math.pow(a, b)   # raises ValueError where CasADi gives NaN (negative base, fractional b)


def _scalar_fmin(a, b):
    return float(np.fmin(a, b))


def _scalar_fmax(a, b):
    return float(np.fmax(a, b))


#: CasADi operation code -> (template of the expression, number of operands); ``{0}``, ``{1}``
#: are the operands, names are looked up in the flavour's namespace below
_OPERATIONS: dict[int, tuple[str, int]] = {
    ca.OP_ASSIGN: ("{0}", 1),
    ca.OP_ADD: ("{0} + {1}", 2),
    ca.OP_SUB: ("{0} - {1}", 2),
    ca.OP_MUL: ("{0} * {1}", 2),
    ca.OP_DIV: ("{0} / {1}", 2),
    ca.OP_NEG: ("-{0}", 1),
    ca.OP_SQ: ("{0} * {0}", 1),
    ca.OP_TWICE: ("{0} + {0}", 1),
    ca.OP_INV: ("1.0 / {0}", 1),
    ca.OP_POW: ("pow_({0}, {1})", 2),
    ca.OP_CONSTPOW: ("pow_({0}, {1})", 2),
    ca.OP_EXP: ("exp({0})", 1),
    ca.OP_LOG: ("log({0})", 1),
    ca.OP_SQRT: ("sqrt({0})", 1),
    ca.OP_SIN: ("sin({0})", 1),
    ca.OP_COS: ("cos({0})", 1),
    ca.OP_TAN: ("tan({0})", 1),
    ca.OP_ASIN: ("asin({0})", 1),
    ca.OP_ACOS: ("acos({0})", 1),
    ca.OP_ATAN: ("atan({0})", 1),
    ca.OP_ATAN2: ("atan2({0}, {1})", 2),
    ca.OP_SINH: ("sinh({0})", 1),
    ca.OP_COSH: ("cosh({0})", 1),
    ca.OP_TANH: ("tanh({0})", 1),
    ca.OP_FABS: ("fabs({0})", 1),
    ca.OP_SIGN: ("sign({0})", 1),
    ca.OP_FMIN: ("fmin({0}, {1})", 2),
    ca.OP_FMAX: ("fmax({0}, {1})", 2),
}

_SCALAR = {"pow_": _scalar_pow, "sign": _scalar_sign, "fmin": _scalar_fmin, "fmax": _scalar_fmax,
           **{name: getattr(math, name) for name in ("exp", "log", "sqrt", "sin", "cos", "tan", "asin", "acos",
                                                     "atan", "atan2", "sinh", "cosh", "tanh", "fabs")}}
_VECTOR = {"pow_": np.power, "sign": np.sign, "fmin": np.fmin, "fmax": np.fmax, "exp": np.exp, "log": np.log,
           "sqrt": np.sqrt, "sin": np.sin, "cos": np.cos, "tan": np.tan, "asin": np.arcsin, "acos": np.arccos,
           "atan": np.arctan, "atan2": np.arctan2, "sinh": np.sinh, "cosh": np.cosh, "tanh": np.tanh,
           "fabs": np.abs}


def _literal(value: float) -> str:
    """Python source of a float constant (inf and NaN included)."""
    value = float(value)
    return repr(value) if math.isfinite(value) else f"float('{value}')"


def _dense_index(sparsity: ca.Sparsity) -> list[int]:
    """Column-major dense position of each structural nonzero."""
    rows, cols = sparsity.get_triplet()
    return [r + c * sparsity.size1() for r, c in zip(rows, cols)]


def _source(fn: ca.Function) -> str:
    """Python source of ``kernel(a0, a1, ...) -> tuple`` for the SX function ``fn``: the
    arguments are the dense entries of its inputs (concatenated, column-major), the result the
    dense entries of its outputs."""
    if not fn.is_a("SXFunction"):
        raise UnsupportedOperation(f"{fn.name()} is not an SX function")
    offsets_in = np.cumsum([0] + [fn.numel_in(i) for i in range(fn.n_in())])
    offsets_out = np.cumsum([0] + [fn.numel_out(i) for i in range(fn.n_out())])
    dense_in = [_dense_index(fn.sparsity_in(i)) for i in range(fn.n_in())]
    dense_out = [_dense_index(fn.sparsity_out(i)) for i in range(fn.n_out())]
    result = ["0.0"] * int(offsets_out[-1])          # structural zeros stay 0
    lines = []
    for k in range(fn.n_instructions()):
        op, operands, targets = fn.instruction_id(k), fn.instruction_input(k), fn.instruction_output(k)
        if op == ca.OP_INPUT:
            i, nz = operands
            lines.append(f"w{targets[0]} = a{offsets_in[i] + dense_in[i][nz]}")
        elif op == ca.OP_OUTPUT:
            i, nz = targets
            name = f"r{offsets_out[i] + dense_out[i][nz]}"
            lines.append(f"{name} = w{operands[0]}")
            result[offsets_out[i] + dense_out[i][nz]] = name
        elif op == ca.OP_CONST:
            lines.append(f"w{targets[0]} = {_literal(fn.instruction_constant(k))}")
        elif op in _OPERATIONS:
            template, arity = _OPERATIONS[op]
            lines.append(f"w{targets[0]} = " + template.format(*(f"w{j}" for j in operands[:arity])))
        else:
            raise UnsupportedOperation(f"{fn.name()} uses CasADi operation {op}, which has no Python kernel")
    args = ", ".join(f"a{j}" for j in range(int(offsets_in[-1])))
    body = "\n".join(f"    {line}" for line in lines) or "    pass"
    return f"def kernel({args}):\n{body}\n    return ({', '.join(result)},)\n"


def python_kernel(fn: ca.Function, flavour: str = "scalar") -> Callable[..., tuple]:
    """Compile the SX function ``fn`` to a plain-Python function (module docstring).

    Parameters
    ----------
    fn : casadi.Function
        An SX function of elementwise operations.
    flavour : {"scalar", "vector"}
        Python floats and :mod:`math`, or numpy arrays (N,) and ufuncs.

    Returns
    -------
    callable
        ``kernel(*entries) -> tuple``: the dense entries of the inputs (concatenated,
        column-major) in, the dense entries of the outputs out.  In the vector flavour an
        entry that does not depend on the inputs comes back as a float (broadcast it).

    Raises
    ------
    UnsupportedOperation
        If ``fn`` is not an SX function or holds an operation without translation.
    ValueError
        For another flavour.
    """
    namespaces = {"scalar": _SCALAR, "vector": _VECTOR}
    if flavour not in namespaces:
        raise ValueError(f"flavour must be 'scalar' or 'vector', got {flavour!r}")
    namespace = dict(namespaces[flavour])
    exec(compile(_source(fn), f"<kernel of {fn.name()}>", "exec"), namespace)
    return namespace["kernel"]
