"""Sufficient statistics of Variants II and III: the sample covariances of u, v, w, e (P4 §8).

.. math::

    \\hat U_T = \\frac1T\\sum_{k=1}^T u_ku_k^T,\\quad \\hat V_T,\\ \\hat W_T,\\ \\hat E_T \\text{ likewise},

updated recursively in constant memory (Variant III, Table P4-1: :math:`O(3n_y^2 + n_u^2)`),

.. math::

    \\hat U_T = \\frac1T u_Tu_T^T + \\frac{T-1}{T}\\hat U_{T-1},

one step at a time (:meth:`SampleCovariances.update`) or a block of m steps at once
(:meth:`SampleCovariances.merge`, the same recursion unrolled:
:math:`\\hat U_T = \\frac mT\\hat U^{\\text{block}}_m + \\frac{T-m}{T}\\hat U_{T-m}`), e.g. a drive
when it ends.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from ioc_envs.errors import DataError

__all__ = ["SampleCovariances"]


@dataclasses.dataclass
class SampleCovariances:
    """:math:`\\hat U_T, \\hat V_T, \\hat W_T, \\hat E_T` and the count T."""

    U: np.ndarray
    V: np.ndarray
    W: np.ndarray
    E: np.ndarray
    count: int = 0

    @classmethod
    def empty(cls, n_u: int, n_y: int) -> SampleCovariances:
        return cls(np.zeros((n_u, n_u)), np.zeros((n_y, n_y)), np.zeros((n_y, n_y)), np.zeros((n_y, n_y)), 0)

    @classmethod
    def batch(cls, u: np.ndarray, v: np.ndarray, w: np.ndarray, e: np.ndarray) -> SampleCovariances:
        """The sample covariances of rows u (T, n_u), v, w, e (T, n_y) at once."""
        T = len(u)
        if T == 0 or not (len(v) == len(w) == len(e) == T):
            raise DataError(f"sample covariances need T >= 1 rows of u, v, w, e, got {len(u)}, {len(v)}, {len(w)}, "
                            f"{len(e)}")
        return cls(u.T @ u / T, v.T @ v / T, w.T @ w / T, e.T @ e / T, T)

    def update(self, u: np.ndarray, v: np.ndarray, w: np.ndarray, e: np.ndarray) -> None:
        """Add one step: :math:`\\hat X_T = \\frac1T x_Tx_T^T + \\frac{T-1}{T}\\hat X_{T-1}` for each statistic."""
        self.count += 1
        a, b = 1.0 / self.count, (self.count - 1.0) / self.count
        self.U = a * np.outer(u, u) + b * self.U
        self.V = a * np.outer(v, v) + b * self.V
        self.W = a * np.outer(w, w) + b * self.W
        self.E = a * np.outer(e, e) + b * self.E

    def merge(self, block: SampleCovariances) -> None:
        """Add the m steps of ``block``: :math:`\\hat X_T = \\frac mT\\hat X^{\\text{block}} + \\frac{T-m}{T}\\hat X_{T-m}`."""
        self.count += block.count
        a, b = block.count / self.count, 1.0 - block.count / self.count
        for name in ("U", "V", "W", "E"):
            setattr(self, name, a * getattr(block, name) + b * getattr(self, name))

    @property
    def stored_numbers(self) -> int:
        """Numbers held: :math:`n_u^2 + 3n_y^2` (+ the count), independent of T (Table P4-1)."""
        return self.U.size + self.V.size + self.W.size + self.E.size + 1
