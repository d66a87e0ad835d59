"""CasADi functions evaluated into preallocated numpy arrays.

Calling a :class:`casadi.Function` on numpy arguments returns a ``DM`` whose conversion back
to numpy goes through Python lists: for the dense Jacobians of a condensed problem (thousands
of entries) the conversion costs 50–100 times the evaluation itself.  CasADi's
``Function.buffer()`` evaluates into memory that numpy owns instead; this module wraps it for
functions of one vector argument with one dense result.
"""

from __future__ import annotations

import casadi as ca
import numpy as np

__all__ = ["BufferedFunction"]


class BufferedFunction:
    """``f(w) -> flat result`` of a CasADi expression, evaluated without conversions.

    Parameters
    ----------
    name : str
    arg : casadi.SX
        Column vector of symbols, the only argument.
    result : casadi.SX
        Any expression in ``arg``; it is densified and returned flat in column-major
        (CasADi ``vec``) order.

    Notes
    -----
    Each call returns a fresh copy; not thread-safe (one instance per process, as the fits of
    a process pool are).
    """

    def __init__(self, name: str, arg: ca.SX, result: ca.SX):
        self.function = ca.Function(name, [arg], [ca.densify(ca.vec(result))])
        self._arg = np.zeros(arg.numel())
        self._res = np.zeros(result.numel())
        self._buffer, self._evaluate = self.function.buffer()
        self._buffer.set_arg(0, memoryview(self._arg))
        self._buffer.set_res(0, memoryview(self._res))

    def __call__(self, w: np.ndarray) -> np.ndarray:
        self._arg[:] = w
        self._evaluate()
        return self._res.copy()
