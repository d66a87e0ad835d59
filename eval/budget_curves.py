"""Compute-to-error curves: the P2-19 input error of every method against its compute.

The thesis' claim for the KKT methods (P2 §6) is accuracy from one demonstration in
milliseconds, where imitation and adversarial IRL learn from environment interaction.  This
module measures the comparison instead of asserting it.  For each task of a results store:

* a **budget series** (:func:`eval.sweep_config.budget_entries`: one method and
  configuration at several values of its budget key — env steps of GAIL/AIRL, DAgger rounds,
  BC epochs, samples or iterations of the sampled/guided methods) is a **curve** with one
  point per budget value;
* every other method is a single point;
* a point sits at the median over seeds of the env steps a fit took
  (``data_used["env_steps"]``, 0 for methods without interaction) and of its CPU seconds
  (``details["fit_cpu_seconds"]``), and shows the median and interquartile range over seeds
  of the error; failed runs count as ``inf``, as in :mod:`eval.tables`.

The **reference error** is the lowest finite median error among the reference methods (default
the KKT methods ``kkt-ml`` and ``kkt-relaxed``, P2-11/P2-16).  A curve **reaches** it at its
first budget (in increasing order) whose median error is at most the reference error; the
compute ratio there is its median CPU seconds over the reference method's.  A curve that
never does is "not reached within the budget", with its best median error.

:func:`add_section` writes the figure (error against env steps, error against CPU seconds,
every method on the same axes) and the table of each task into a report
(:func:`eval.report.build` calls it when the store holds budget series).
"""

from __future__ import annotations

import dataclasses
import io
import math
from collections.abc import Sequence

import numpy as np
from matplotlib.figure import Figure

from eval.evaluate import metric_label
from eval.stats import median_iqr
from eval.store import RunRecord
from eval.sweep_config import budget_point
from eval.tables import fmt, scores

__all__ = ["Curve", "Point", "REFERENCE_METHODS", "TaskCurves", "add_section", "figure", "task_curves"]

#: registry names of the methods whose error the baselines are to reach
REFERENCE_METHODS = ("kkt-ml", "kkt-relaxed")
_LOG_FLOOR = 1e-16


@dataclasses.dataclass(frozen=True)
class Point:
    """One method entry on one task: medians over its runs (seeds).

    Attributes
    ----------
    label : str
        The entry's label.
    budget : str or None
        Its budget value (as labelled), None outside a budget series.
    env_steps, cpu_seconds : float
        Median env steps and fit CPU seconds (NaN where no run recorded them).
    median, low, high : float
        Median and interquartile range of the error (inf for failed runs).
    runs, ok : int
        Runs and successful runs.
    """

    label: str
    budget: str | None
    env_steps: float
    cpu_seconds: float
    median: float
    low: float
    high: float
    runs: int
    ok: int


@dataclasses.dataclass(frozen=True)
class Curve:
    """A method's points in increasing budget (one point for a method outside a budget series).

    Attributes
    ----------
    label : str
        The series label (the entry label for a single point).
    key : str or None
        The budget key of a series.
    method : str
        Registry name of the method.
    points : tuple of Point
    """

    label: str
    key: str | None
    method: str
    points: tuple[Point, ...]

    def reached(self, error: float) -> Point | None:
        """The first point whose median error is at most ``error``, or None."""
        return next((p for p in self.points if p.median <= error), None)

    def best(self) -> Point:
        """The point with the lowest median error."""
        return min(self.points, key=lambda p: p.median)


@dataclasses.dataclass(frozen=True)
class TaskCurves:
    """The curves of one task and its reference.

    Attributes
    ----------
    task : str
    curves : tuple of Curve
        Budget series first, then single points, each group by label.
    reference : Curve or None
        The reference method with the lowest median error (None without one).
    """

    task: str
    curves: tuple[Curve, ...]
    reference: Curve | None

    @property
    def reference_error(self) -> float | None:
        return None if self.reference is None else self.reference.points[0].median


def _median(values: list[float]) -> float:
    return float(np.median(values)) if values else math.nan


def _point(records: Sequence[RunRecord], label: str, budget: str | None, metric: str) -> Point | None:
    values = scores(records, metric)
    if values is None:
        return None
    med, low, high = median_iqr(values)
    steps = [float(r.data_used["env_steps"]) if "env_steps" in r.data_used else 0.0 for r in records if r.ok]
    cpu = [float(r.details["fit_cpu_seconds"]) for r in records if r.ok and "fit_cpu_seconds" in r.details]
    return Point(label, budget, _median(steps), _median(cpu), med, low, high, len(records), sum(r.ok for r in records))


def _budget_order(value: str) -> tuple[float, str]:
    try:
        return float(value), value
    except ValueError:
        return math.inf, value


def task_curves(records: Sequence[RunRecord], metric: str = "input_error",
                reference_methods: Sequence[str] = REFERENCE_METHODS) -> list[TaskCurves]:
    """The curves of every task of ``records`` (one task version each, as :func:`eval.tables.select` gives).

    Parameters
    ----------
    records : sequence of RunRecord
    metric : str
        The error (default the P2-19 input error).
    reference_methods : sequence of str
        Registry names of the methods whose error the others are to reach.

    Returns
    -------
    list of TaskCurves
        By task name; methods the metric does not apply to are left out.
    """
    out = []
    for task in sorted({r.task for r in records}):
        groups: dict[tuple, list[RunRecord]] = {}
        for r in records:
            if r.task == task:
                groups.setdefault((r.method, r.label), []).append(r)
        series: dict[tuple, list[Point]] = {}
        singles: list[Curve] = []
        for (method, label), runs in sorted(groups.items()):
            parsed = budget_point(label)
            point = _point(runs, label, None if parsed is None else parsed[2], metric)
            if point is None:
                continue
            if parsed is None:
                singles.append(Curve(label, None, method, (point,)))
            else:
                series.setdefault((parsed[0], parsed[1], method), []).append(point)
        curves = [Curve(label, key, method, tuple(sorted(points, key=lambda p: _budget_order(p.budget))))
                  for (label, key, method), points in sorted(series.items())]
        references = [c for c in singles if c.method in reference_methods and math.isfinite(c.points[0].median)]
        reference = min(references, key=lambda c: c.points[0].median) if references else None
        out.append(TaskCurves(task, tuple(curves + singles), reference))
    return out


# ---------------------------------------------------------------------- figure
def _text(label: str) -> str:
    """Text for matplotlib, which would read ``$...$`` as math."""
    return label.replace("$", r"\$")


def _floor(values) -> np.ndarray:
    return np.maximum(np.asarray(values, dtype=float), _LOG_FLOOR)


def figure(tc: TaskCurves, metric: str = "input_error") -> bytes:
    """PNG of the task's error against env steps (left) and against fit CPU seconds (right).

    Curves show the median with the interquartile band over seeds; stars mark where a curve
    first reaches the reference error (dashed line).  Methods without env steps are absent
    from the left panel; infinite errors (every run failed) are not drawn.
    """
    fig = Figure(figsize=(11, 4.2))
    axes = fig.subplots(1, 2, sharey=True)
    colours = {c.label: f"C{i % 10}" for i, c in enumerate(tc.curves)}
    for ax, axis in zip(axes, ("env_steps", "cpu_seconds")):
        for curve in tc.curves:
            pts = [p for p in curve.points if math.isfinite(p.median) and getattr(p, axis) > 0]
            if not pts:
                continue
            x = np.array([getattr(p, axis) for p in pts])
            kwargs = {"color": colours[curve.label], "label": _text(curve.label)}
            if curve.key is None:
                ax.plot(x, _floor([p.median for p in pts]), "s", **kwargs)
            else:
                ax.plot(x, _floor([p.median for p in pts]), "o-", **kwargs)
                ax.fill_between(x, _floor([p.low for p in pts]),
                                _floor([p.high if math.isfinite(p.high) else p.median for p in pts]),
                                color=colours[curve.label], alpha=0.2, linewidth=0)
            if tc.reference_error is not None and curve.key is not None:
                hit = curve.reached(tc.reference_error)
                if hit is not None and getattr(hit, axis) > 0:
                    ax.plot([getattr(hit, axis)], _floor([hit.median]), "*", color=colours[curve.label],
                            markersize=14, markeredgecolor="k")
        if tc.reference_error is not None and math.isfinite(tc.reference_error):
            ax.axhline(max(tc.reference_error, _LOG_FLOOR), color="k", linestyle="--", linewidth=1,
                       label=_text(f"{tc.reference.label} median error"))
        ax.set_xscale("log")
        ax.set_yscale("log")
        ax.grid(True, which="both", alpha=0.3)
        ax.set_xlabel("env steps of the fit" if axis == "env_steps" else "CPU seconds of the fit")
    axes[0].set_ylabel(f"{metric_label(metric)} (median, IQR over seeds)")
    axes[1].legend(fontsize=7, loc="best")
    fig.suptitle(_text(f"{tc.task}: compute to error"))
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=110, bbox_inches="tight")
    return buf.getvalue()


# ---------------------------------------------------------------------- report section
def _summary(curve: Curve, tc: TaskCurves) -> str:
    ref = tc.reference
    hit = curve.reached(tc.reference_error)
    if hit is None:
        best = curve.best()
        return (f"{curve.label}: {ref.label}'s error {fmt(tc.reference_error)} not reached within the budget "
                f"(best median {fmt(best.median)} at {curve.key}={best.budget}, {fmt(best.env_steps)} env steps, "
                f"{fmt(best.cpu_seconds)} CPU s).")
    ratio = hit.cpu_seconds / ref.points[0].cpu_seconds if ref.points[0].cpu_seconds > 0 else math.inf
    return (f"{curve.label}: reaches {ref.label}'s error {fmt(tc.reference_error)} at {curve.key}={hit.budget} "
            f"({fmt(hit.env_steps)} env steps, {fmt(hit.cpu_seconds)} CPU s, {fmt(ratio)} x the CPU seconds of "
            f"{ref.label}).")


def add_section(doc, records: Sequence[RunRecord], metric: str = "input_error",
                reference_methods: Sequence[str] = REFERENCE_METHODS) -> bool:
    """Add "Compute to error" (figure, table and summary per task) to a report document.

    ``doc`` has the ``heading``, ``para``, ``table`` and ``figure`` methods of the report's
    document.  Tasks without a budget series are left out; nothing is added (and False
    returned) if no task has one.
    """
    tasks = [tc for tc in task_curves(records, metric, reference_methods) if any(c.key for c in tc.curves)]
    if not tasks:
        return False
    what = metric_label(metric)
    doc.heading(2, "Compute to error", "budgets")
    doc.para(f"{what} against the env steps and the CPU seconds of each fit, every method on the same axes: "
             "budget series as curves (median and interquartile range over seeds), other methods as points. "
             f"Reference: the best median error of {', '.join(reference_methods)}; a star marks the first budget "
             "at which a series reaches it.", cls="meta")
    for i, tc in enumerate(tasks):
        doc.heading(3, f"{tc.task}: compute to error", f"budgets-{i}")
        doc.figure(figure(tc, metric), f"compute to error on {tc.task}")
        rows = [[c.label, "–" if p.budget is None else f"{c.key}={p.budget}", fmt(p.env_steps), fmt(p.cpu_seconds),
                 f"{fmt(p.median)} [{fmt(p.low)}, {fmt(p.high)}]", f"{p.ok}/{p.runs}"]
                for c in tc.curves for p in c.points]
        doc.table(["method", "budget", "median env steps", "median CPU s", f"{what} median [IQR]", "ok runs"], rows,
                  text_cols=2)
        if tc.reference is None:
            doc.para(f"No reference method ({', '.join(reference_methods)}) on this task.")
            continue
        for curve in tc.curves:
            if curve.key is not None:
                doc.para(_summary(curve, tc))
    return True
