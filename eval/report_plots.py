"""The plots of the leaderboard (:mod:`eval.report`), as PNG bytes.

Every plot has a title, axis labels that say what is drawn, and a log axis where positive
values span more than two decades.  Labels of scattered points are placed so that they do
not overlap (:func:`place_labels`), with a leader line where a label had to move away from
its point.  Matplotlib's object API on the Agg canvas only: no pyplot state, no display.
"""

from __future__ import annotations

import io
import math
from collections.abc import Sequence

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from matplotlib.transforms import Bbox

__all__ = ["interval_plot", "task_plot", "cost_plot", "improvement_plot", "place_labels"]

LOG_FLOOR = 1e-16
_DPI = 110


def _mpl(text: str) -> str:
    """Text for matplotlib, which would read ``$...$`` in a label as math."""
    return str(text).replace("$", r"\$")


def _axes(height: float, width: float = 6.4) -> tuple[Figure, object]:
    fig = Figure(figsize=(width, height), dpi=_DPI)
    FigureCanvasAgg(fig)  # a renderer for measuring text (place_labels)
    return fig, fig.subplots()


def _png(fig: Figure) -> bytes:
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=_DPI, bbox_inches="tight")
    return buf.getvalue()


def _scale(ax, values: np.ndarray, axis: str = "x") -> np.ndarray:
    """Log axis when positive values span > 2 decades (values <= 0 drawn at 1e-16)."""
    finite = values[np.isfinite(values)]
    pos = finite[finite > 0]
    if len(pos) and (pos.max() / max(pos.min(), LOG_FLOOR) > 100 or (finite <= 0).any() and pos.max() > 0):
        (ax.set_xscale if axis == "x" else ax.set_yscale)("log")
        return np.where(np.isfinite(values), np.maximum(values, LOG_FLOOR), values)
    return values


def _intervals(ax, labels: Sequence[str], est, low, high, color: str) -> None:
    """One horizontal bar [low, high] with a tick at the estimate per label, top to bottom."""
    y = np.arange(len(labels))[::-1]
    for yi, e, lo, hi in zip(y, est, low, high):
        ax.plot([lo, hi], [yi, yi], color=color, lw=6, alpha=0.5, solid_capstyle="butt")
        ax.plot([e], [yi], "|", color="k", ms=14, mew=2)
    ax.set_yticks(y, [_mpl(label) for label in labels])
    ax.set_ylim(-0.6, len(labels) - 0.4)
    ax.grid(axis="x", alpha=0.3)


def interval_plot(labels: Sequence[str], est, low, high, title: str, xlabel: str) -> bytes:
    """Point estimates with their confidence intervals, one row per label (the first on top)."""
    fig, ax = _axes(0.4 * len(labels) + 1.3)
    _intervals(ax, labels, est, low, high, "C0")
    ax.set_xlabel(_mpl(xlabel))
    ax.set_title(_mpl(title), fontsize=10)
    return _png(fig)


def improvement_plot(labels: Sequence[str], est, low, high, reference: str, what: str, title: str) -> bytes:
    """P(method better than the reference) with its CI per method, 0.5 marked."""
    fig, ax = _axes(0.4 * len(labels) + 1.3)
    _intervals(ax, labels, est, low, high, "C2")
    ax.axvline(0.5, color="gray", ls="--", lw=1)
    ax.set_xlim(0, 1)
    ax.set_xlabel(_mpl(f"P(method better than {reference}) on {what}; 0.5: as good"))
    ax.set_title(_mpl(title), fontsize=10)
    return _png(fig)


def task_plot(labels: Sequence[str], scores: Sequence[np.ndarray], estimates: Sequence[float], task: str,
              xlabel: str) -> bytes:
    """Every run's score (dots; failed runs as x at the right edge) and the IQM (bar) per method."""
    fig, ax = _axes(0.4 * len(labels) + 1.3)
    allv = np.concatenate(scores)
    _scale(ax, allv)
    log = ax.get_xscale() == "log"
    finite = allv[np.isfinite(allv)]
    edge = (finite.max() if len(finite) else 1.0) * (3 if log else 1.1)
    rng = np.random.default_rng(0)
    y = np.arange(len(labels))[::-1]
    for yi, s, estimate in zip(y, scores, estimates):
        shown = np.maximum(s, LOG_FLOOR) if log else s
        jitter = yi + rng.uniform(-0.18, 0.18, len(s))
        ok = np.isfinite(shown)
        ax.plot(shown[ok], jitter[ok], "o", ms=4, alpha=0.6, color="C0")
        ax.plot(np.full((~ok).sum(), edge), jitter[~ok], "x", ms=6, color="C3")
        if math.isfinite(estimate):
            ax.plot([max(estimate, LOG_FLOOR) if log else estimate], [yi], "|", color="k", ms=16, mew=2)
    ax.set_yticks(y, [_mpl(label) for label in labels])
    ax.set_ylim(-0.6, len(labels) - 0.4)
    ax.set_xlabel(_mpl(xlabel + " (dots: runs, bar: IQM, x: failed)"))
    ax.set_title(_mpl(f"runs on {task}"), fontsize=10)
    ax.grid(axis="x", alpha=0.3)
    return _png(fig)


def _overlaps(box, boxes, pad: float) -> bool:
    return any(box.x0 < b.x1 + pad and b.x0 < box.x1 + pad and box.y0 < b.y1 + pad and b.y0 < box.y1 + pad
               for b in boxes)


def place_labels(ax, xs: Sequence[float], ys: Sequence[float], names: Sequence[str], fontsize: float = 8) -> list:
    """Annotate the points with their names so that no two labels (and no label and point) overlap.

    Points are taken bottom to top; each label starts just right of its point, vertically
    centred, and moves up in steps of a third of its height until its box (measured once, in
    pixels) overlaps no label placed before and no point; a thin leader line joins a label
    to its point.  Call after the axes' scales and limits are set.  Returns the annotations.
    """
    fig = ax.figure
    renderer = fig.canvas.get_renderer()
    px_per_pt = fig.dpi / 72
    points = ax.transData.transform(np.column_stack([xs, ys]))
    r = 3.5 * px_per_pt                                          # marker radius in pixels
    placed = [Bbox([[px - r, py - r], [px + r, py + r]]) for px, py in points]
    texts = []
    for i in np.argsort(points[:, 1], kind="stable"):
        probe = ax.text(0, 0, _mpl(names[i]), fontsize=fontsize)
        size = probe.get_window_extent(renderer)
        probe.remove()
        px, py = points[i]
        left, bottom = px + 6 * px_per_pt, py - size.height / 2
        box = Bbox([[left, bottom], [left + size.width, bottom + size.height]])
        for _ in range(1000):
            if not _overlaps(box, placed, 1.0):
                break
            box = Bbox([[box.x0, box.y0 + size.height / 3], [box.x1, box.y1 + size.height / 3]])
        placed.append(box)
        texts.append(ax.annotate(_mpl(names[i]), (xs[i], ys[i]), textcoords="offset points",
                                 xytext=(6, (box.y0 - py) / px_per_pt), ha="left", va="bottom", fontsize=fontsize,
                                 annotation_clip=False, arrowprops={"arrowstyle": "-", "lw": 0.5, "color": "0.55",
                                                                    "shrinkA": 0, "shrinkB": 3}))
    return texts


def cost_plot(labels: Sequence[str], seconds: Sequence[float], scores: Sequence[float], what: str,
              title: str) -> bytes:
    """Aggregate score against median fit time per method (log time axis), labels placed apart."""
    fig, ax = _axes(4.6, 7.2)
    if labels:
        ax.set_xscale("log")
        y = _scale(ax, np.asarray(scores, dtype=float), axis="y")
        ax.scatter(seconds, y, color="C0", s=20, zorder=3)
        lo, hi = np.min(seconds), np.max(seconds)
        ax.set_xlim(lo / 2, hi * 8)                             # room right of the points for the labels
        ax.margins(y=0.15)
        place_labels(ax, list(seconds), list(y), list(labels))
    ax.set_xlabel("median fit time per run [s]")
    ax.set_ylabel(_mpl(what))
    ax.set_title(_mpl(title), fontsize=10)
    ax.grid(alpha=0.3)
    return _png(fig)
