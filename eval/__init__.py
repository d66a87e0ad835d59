"""eval — metrics, benchmark tasks, the sweep runner and results store, tables, reports, the ``ioc-bench`` command.

Modules: :mod:`eval.metrics` (P2-19, parameter error), :mod:`eval.evaluate` (one evaluation of
a fitted result on a task), :mod:`eval.tasks` (task registry), :mod:`eval.sweep_config`,
:mod:`eval.runs`, :mod:`eval.runner`, :mod:`eval.backends`, :mod:`eval.store`,
:mod:`eval.stats`, :mod:`eval.tables`, :mod:`eval.report`, :mod:`eval.quick`,
:mod:`eval.reproduce`, :mod:`eval.cli`.

Importing the package imports none of them (the ``ioc-bench`` command starts without numpy
or the solvers); the metric functions below load :mod:`eval.metrics` on first access.
"""

import importlib

__all__ = ["input_error", "normalized_input_errors", "parameter_error"]


def __getattr__(name: str):
    if name in __all__:
        return getattr(importlib.import_module("eval.metrics"), name)
    raise AttributeError(f"module 'eval' has no attribute {name!r}")
