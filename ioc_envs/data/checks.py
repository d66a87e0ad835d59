"""Checks the data containers share: names of columns and ids, read-only arrays, columns by name."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from ioc_envs.errors import DataError

__all__ = ["names", "frozen", "column"]


def names(values, n: int | None, what: str, *, distinct: bool = False) -> tuple[str, ...]:
    """``values`` as a tuple of non-empty strings (``n`` of them, if given; all different if ``distinct``).

    Raises
    ------
    DataError
        ``what`` is not such a sequence (a message that starts with ``what``).
    """
    if isinstance(values, str) or not isinstance(values, Sequence) or (n is not None and len(values) != n):
        raise DataError(f"{what} must be a sequence of {'some' if n is None else n} names, got {values!r:.80}")
    out = tuple(values)
    if not all(isinstance(v, str) and v for v in out) or (distinct and len(set(out)) != len(out)):
        kind = "distinct non-empty strings" if distinct else "non-empty strings"
        raise DataError(f"{what} must be {kind}, got {out!r:.80}")
    return out


def frozen(array) -> np.ndarray:
    """A read-only copy: a container owns its arrays."""
    out = np.array(array)
    out.setflags(write=False)
    return out


def column(values: np.ndarray, labels: tuple[str, ...], name: str, what: str) -> np.ndarray:
    """The column of ``values`` (N, len(labels)) labelled ``name``.

    Raises
    ------
    DataError
        For a label that is not there.
    """
    if name not in labels:
        raise DataError(f"{what}: no {name!r}; it has {labels}")
    return values[:, labels.index(name)]
