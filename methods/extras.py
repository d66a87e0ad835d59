"""Optional extras of the package: which modules each needs, and a clear error when one is missing.

The core install (``pip install ioc-bench``) has the envs, specs, experts, demonstrations, the
thesis estimators and the evaluation; the deep baselines need the extra ``deep``
(``pip install "ioc-bench[deep]"``: torch, stable-baselines3, imitation, which pins gymnasium
0.29).  Whether an extra is installed is decided from the import system's module search
(:func:`importlib.util.find_spec`), so asking never imports torch.
"""

from __future__ import annotations

import importlib.util

from ioc_envs import MissingDependencyError, UnknownNameError

__all__ = ["EXTRAS", "missing", "require"]

#: extra -> the top-level modules it installs
EXTRAS: dict[str, tuple[str, ...]] = {
    "deep": ("torch", "stable_baselines3", "imitation"),
}


def _installed(module: str) -> bool:
    return importlib.util.find_spec(module) is not None


def missing(extra: str, modules: tuple[str, ...] | None = None) -> list[str]:
    """The modules of ``extra`` (or of its subset ``modules``) that are not installed.

    Raises
    ------
    UnknownNameError
        If the package has no such extra, or ``modules`` are not all of it.
    """
    if extra not in EXTRAS:
        raise UnknownNameError(f"unknown extra {extra!r}; the package's extras: {sorted(EXTRAS)}")
    modules = EXTRAS[extra] if modules is None else tuple(modules)
    if not set(modules) <= set(EXTRAS[extra]):
        raise UnknownNameError(f"extra {extra!r} installs {EXTRAS[extra]}, not all of {modules}")
    return [m for m in modules if not _installed(m)]


def require(extra: str, what: str, modules: tuple[str, ...] | None = None) -> None:
    """Raise a :class:`~ioc_envs.MissingDependencyError` naming ``extra`` unless it is installed.

    Parameters
    ----------
    extra : str
        Name of the extra, e.g. ``"deep"``.
    what : str
        What needs it, for the message (e.g. ``"the gail baseline"``).
    modules : tuple of str, optional
        The part of the extra that ``what`` needs (default: all of it), e.g. ``("torch",)``.
    """
    absent = missing(extra, modules)
    if absent:
        raise MissingDependencyError(
            f"{what} needs the optional extra {extra!r} ({', '.join(absent)} not installed): "
            f'pip install "ioc-bench[{extra}]"', extra)
