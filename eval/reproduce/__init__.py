"""Recipes that regenerate the thesis' figures and tables (``ioc-bench reproduce NAME``).

A recipe is a function::

    def run(out: pathlib.Path, *, trials: int | None = None, store: pathlib.Path | None = None,
            workers: int = 1) -> list[pathlib.Path]

that writes its PNG/CSV/Markdown files into ``out`` and returns their paths.  ``trials=None``
means the recipe's default size (a few minutes on 2 cores); recipes built on sweeps keep
their runs in ``store`` so an interrupted reproduction resumes.  Register a recipe in
:data:`RECIPES` as ``name -> "module:function"``; it is imported only when run.
"""

from __future__ import annotations

import csv
import importlib
import pathlib
from collections.abc import Callable, Sequence

__all__ = ["RECIPES", "names", "get", "write_csv"]

RECIPES: dict[str, str] = {
    "p2": "eval.reproduce.p2:run",
    "p1-pendulum": "eval.reproduce.p1_pendulum:run",
    "p1-manipulation": "eval.reproduce.p1_manipulation:run",
    "p3": "eval.reproduce.p3:run",
    "p4": "eval.reproduce.p4:run",
}


def names() -> list[str]:
    """Names of the available recipes."""
    return sorted(RECIPES)


def get(name: str) -> Callable:
    """The recipe function registered as ``name``."""
    from ioc_envs import UnknownNameError  # here, so that ``names()`` (the CLI's help) stays light

    if name not in RECIPES:
        raise UnknownNameError(f"unknown recipe {name!r}; available: {names()}")
    module, attr = RECIPES[name].split(":")
    return getattr(importlib.import_module(module), attr)


def write_csv(path: pathlib.Path, rows: Sequence[dict]) -> pathlib.Path:
    """Write the plotted numbers ``rows`` (dicts with the same keys) as CSV; an empty file if none."""
    path = pathlib.Path(path)
    with path.open("w", newline="") as fh:
        if rows:
            writer = csv.DictWriter(fh, fieldnames=list(rows[0]))
            writer.writeheader()
            writer.writerows(rows)
    return path
