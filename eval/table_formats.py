"""The output formats and statistics of comparison tables (:mod:`eval.tables`).

A module of its own so that the ``ioc-bench`` command lists them in ``--help`` without
importing the table code (numpy, scipy, the metrics).
"""

__all__ = ["FORMATS", "STATS"]

#: ``ioc-bench table --format``: Markdown, CSV (long, numbers only) or a LaTeX tabular
FORMATS = ("md", "csv", "latex")
#: ``ioc-bench table --stat``: median [IQR] or mean ± 95 % CI (Student t) over seeds
STATS = ("median", "mean")
