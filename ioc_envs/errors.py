"""Typed exceptions of ioc-bench.

Every error the suite raises on purpose derives from :class:`IOCError`, so callers can catch
the whole family with one ``except`` clause.  The layers above (``methods``, ``baselines``,
``eval``) import these classes from here; ``ioc_envs`` is the bottom layer and owns them.
"""

from __future__ import annotations

__all__ = [
    "IOCError",
    "SpecError",
    "DataError",
    "ConfigError",
    "UnknownNameError",
    "UnsupportedProblemError",
    "SolveError",
    "MissingDependencyError",
]


class IOCError(Exception):
    """Base class of every error raised by ioc-bench."""


class SpecError(IOCError, ValueError):
    """A problem specification is malformed (shapes, bounds, normalisation, symbols)."""


class DataError(IOCError, ValueError):
    """Data handed to an estimator or a spec helper is malformed or from another problem."""


class ConfigError(IOCError, TypeError):
    """An unknown or ill-typed keyword was passed to an env, a task or an estimator."""


class UnknownNameError(IOCError, KeyError):
    """A registry lookup (env id, method name, task name) failed."""

    def __str__(self) -> str:  # KeyError quotes its message; keep it readable
        return str(self.args[0]) if self.args else ""


class UnsupportedProblemError(IOCError, ValueError):
    """An estimator was asked to fit a problem class or data kind it does not support."""


class SolveError(IOCError, RuntimeError):
    """A numerical solve failed (infeasible, unbounded, not converged).

    Parameters
    ----------
    message : str
        Human-readable description.
    status : str
        Machine-readable solver status, e.g. ``"infeasible"`` or ``"max_iter"``.
    """

    def __init__(self, message: str, status: str = "failed"):
        super().__init__(message)
        self.status = status


class MissingDependencyError(IOCError, ImportError):
    """Code that needs an optional extra of the package (e.g. ``ioc-bench[deep]``) ran without it.

    Parameters
    ----------
    message : str
        Human-readable description naming the extra and the command that installs it.
    extra : str
        Name of the extra, e.g. ``"deep"``.
    """

    def __init__(self, message: str, extra: str):
        super().__init__(message)
        self.extra = extra
