"""Files and directories the ``ioc-bench`` command writes, checked before any work is done.

A path that cannot be used becomes one :class:`ioc_envs.ConfigError` naming the path, what
it was for and why (a parent that is a regular file, a read-only or pseudo file system such
as ``/proc``, a missing file to update), which the command prints as one line — never an
``OSError`` traceback after minutes of computing.

A results store in a directory that does not exist yet is created together with that
directory, and the command says so on stderr (a mistyped path is visible, and a fresh clone
needs no ``mkdir results`` first).
"""

from __future__ import annotations

import os
import pathlib
from collections.abc import Callable

from ioc_envs.errors import ConfigError

__all__ = ["output_dir", "write_text", "store_file"]


def _file_ancestor(path: pathlib.Path) -> pathlib.Path | None:
    """The nearest existing ancestor of ``path`` (itself included) that is not a directory."""
    for candidate in (path, *path.parents):
        if candidate.exists():
            return None if candidate.is_dir() else candidate
    return None


def _reason(exc: OSError) -> str:
    return exc.strerror or type(exc).__name__


def output_dir(path, what: str) -> pathlib.Path:
    """Create directory ``path`` (and its parents) for ``what``; returns it.

    Raises
    ------
    ConfigError
        If ``path`` or one of its ancestors is a regular file, or the directory cannot be
        created or written.
    """
    path = pathlib.Path(path)
    blocker = _file_ancestor(path)
    if blocker is not None:
        raise ConfigError(f"cannot use {path} as the {what}: {blocker} is a file, not a directory")
    try:
        path.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise ConfigError(f"cannot create the {what} {path}: {_reason(exc)}") from None
    if not os.access(path, os.W_OK | os.X_OK):
        raise ConfigError(f"cannot write into the {what} {path}: permission denied")
    return path


def write_text(path, text: str, what: str) -> pathlib.Path:
    """Write ``text`` to the file ``path`` (``what`` names it in the error); returns the path.

    Raises
    ------
    ConfigError
        If an ancestor is a regular file, the parent directory does not exist, or the file
        cannot be written.
    """
    path = pathlib.Path(path)
    blocker = _file_ancestor(path.parent)
    if blocker is not None:
        raise ConfigError(f"cannot write the {what} {path}: {blocker} is a file, not a directory")
    if not path.parent.is_dir():
        raise ConfigError(f"cannot write the {what} {path}: directory {path.parent} does not exist")
    if path.is_dir():
        raise ConfigError(f"cannot write the {what} {path}: it is a directory")
    try:
        path.write_text(text, encoding="utf-8")
    except OSError as exc:
        raise ConfigError(f"cannot write the {what} {path}: {_reason(exc)}") from None
    return path


def store_file(path, notify: Callable[[str], None]) -> pathlib.Path:
    """A results-store path for writing: its directory exists (created with a ``notify`` message).

    Raises
    ------
    ConfigError
        If the path is a directory, an ancestor is a regular file, or the directory cannot
        be created or written.
    """
    path = pathlib.Path(path)
    if path.is_dir():
        raise ConfigError(f"cannot use {path} as the results store: it is a directory (give a file, e.g. "
                          f"{path / 'results.sqlite'})")
    existed = path.parent.is_dir()
    output_dir(path.parent, "directory of the results store")
    if not existed:
        notify(f"created directory {path.parent} for the results store {path.name}")
    return path
