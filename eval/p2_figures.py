"""Figures P2-2 and P2-3 and Table P2-1 of paper P2, from run records.

The P2 study (§6.2) fits Methods 1–3 (``kkt-relaxed``, ``kkt-ml``, ``kkt-ml-x0``) on one
demonstration of the linear (P2-18a) and the nonlinear (P2-18b) system of
``ConstrainedLQ-v0`` for every pair (σ_u, σ_0) of :data:`SIGMA_GRID` and many trials, and
evaluates each fit by the input error (P2-19).  The functions here are pure: they take a
list of run records — dicts with the keys

``system``        ``"linear"`` or ``"nonlinear"``
``method``        registry name of the estimator
``sigma_u``       input noise of the data (P2-3b)
``sigma_x0``      initial-state noise of the data (P2-3a)
``trial``         trial index
``error``         P2-19 error of the fit; ``None`` or NaN if the fit failed
``fit_seconds``   wall time of the fit

— and write PNG (matplotlib, no pyplot state) and Markdown/CSV files.  A failed fit counts
as an infinite error in medians and percentiles (a method that fails must not look better)
and is counted in the tables; means and standard deviations use the successful fits.  Figure
P2-3 draws the successful fits only, with the number of failed ones beside each box.
"""

from __future__ import annotations

import math
import pathlib
from collections import defaultdict
from collections.abc import Iterable, Sequence

import numpy as np
from matplotlib.colors import LinearSegmentedColormap
from matplotlib.figure import Figure
from matplotlib.patches import Rectangle

from eval.reproduce import write_csv
from ioc_envs import DataError

__all__ = ["SIGMA_GRID", "METHODS", "SYSTEMS", "THESIS_SECONDS", "median_grid", "failure_rates", "figure_p2_2",
           "figure_p2_3", "table_p2_1", "write_all"]

#: σ_u and σ_0 of P2 §6.1, as listed there (logarithmic, 10^(-4 + k/3))
SIGMA_GRID: tuple[float, ...] = (0.0001, 0.000215, 0.000464, 0.001, 0.00215, 0.00464, 0.01, 0.0215, 0.0464,
                                 0.1, 0.215, 0.464, 1.0)
#: the three methods of P2 in their order, with the paper's names
METHODS: dict[str, str] = {"kkt-relaxed": "Method 1", "kkt-ml": "Method 2", "kkt-ml-x0": "Method 3"}
SYSTEMS: dict[str, str] = {"linear": "linear (P2-18a)", "nonlinear": "nonlinear (P2-18b)"}
#: Table P2-1: median MATLAB fit times of the thesis (3.1 GHz Intel Core i7), seconds
THESIS_SECONDS: dict[tuple[str, str], float] = {
    ("linear", "kkt-relaxed"): 0.148, ("linear", "kkt-ml"): 1.19, ("linear", "kkt-ml-x0"): 3.07,
    ("nonlinear", "kkt-relaxed"): 0.142, ("nonlinear", "kkt-ml"): 0.584, ("nonlinear", "kkt-ml-x0"): 1.44,
}
_KEYS = ("system", "method", "sigma_u", "sigma_x0", "trial", "error", "fit_seconds")
_ERROR_RANGE = (0.0, 0.6)  # colour range of Figure P2-2 (white to black)


# ------------------------------------------------------------------ records
def _grid_index(value, what: str) -> int:
    try:
        value = float(value)
    except (TypeError, ValueError):
        raise DataError(f"{what} must be a number, got {value!r}") from None
    hits = np.flatnonzero(np.isclose(SIGMA_GRID, value, rtol=1e-6, atol=0.0))
    if len(hits) != 1:
        raise DataError(f"{what}={value:g} is not on the sigma grid of P2 §6.1: {SIGMA_GRID}")
    return int(hits[0])


def _error(value) -> float:
    """P2-19 error of a record; inf for a failed fit."""
    if value is None:
        return math.inf
    value = float(value)
    return math.inf if math.isnan(value) else value


def _check(records: Iterable[dict]) -> list[dict]:
    records = list(records)
    if not records:
        raise DataError("no run records")
    for i, r in enumerate(records):
        missing = [k for k in _KEYS if k not in r]
        if missing:
            raise DataError(f"run record {i} lacks {missing}: {r}")
        if r["system"] not in SYSTEMS:
            raise DataError(f"run record {i}: unknown system {r['system']!r}; expected one of {list(SYSTEMS)}")
    return records


def _groups(records, key) -> dict:
    out = defaultdict(list)
    for r in records:
        out[key(r)].append(r)
    return out


def _methods(records) -> list[str]:
    present = {r["method"] for r in records}
    return [m for m in METHODS if m in present] + sorted(present - set(METHODS))


# ------------------------------------------------------------------ Figure P2-2
def median_grid(records: Sequence[dict], system: str, method: str) -> tuple[np.ndarray, np.ndarray]:
    """Median P2-19 error over trials on the 13 x 13 grid (rows σ_0, columns σ_u).

    Returns
    -------
    median : ndarray, shape (13, 13)
        NaN where the grid cell has no records; inf where most fits failed.
    counts : ndarray, shape (13, 13, 2)
        Number of runs and of failed fits per cell.
    """
    median = np.full((len(SIGMA_GRID), len(SIGMA_GRID)), np.nan)
    counts = np.zeros((len(SIGMA_GRID), len(SIGMA_GRID), 2), dtype=int)
    cells = _groups((r for r in records if r["system"] == system and r["method"] == method),
                    lambda r: (_grid_index(r["sigma_x0"], "sigma_x0"), _grid_index(r["sigma_u"], "sigma_u")))
    for (i, j), rs in cells.items():
        errors = np.array([_error(r["error"]) for r in rs])
        median[i, j] = np.median(errors)
        counts[i, j] = len(errors), int(np.isinf(errors).sum())
    return median, counts


def figure_p2_2(records: Sequence[dict], out: pathlib.Path) -> list[pathlib.Path]:
    """Figure P2-2: median P2-19 error per method and system as 13 x 13 heatmaps over (σ_u, σ_0).

    Writes ``figure_p2_2.png`` and ``figure_p2_2.csv`` (one row per cell) into ``out``.
    """
    records, out = _check(records), pathlib.Path(out)
    out.mkdir(parents=True, exist_ok=True)
    methods = _methods(records)
    systems = [s for s in SYSTEMS if any(r["system"] == s for r in records)]
    fig = Figure(figsize=(3.4 * len(methods) + 1.0, 3.2 * len(systems)), constrained_layout=True)
    axes = fig.subplots(len(systems), len(methods), squeeze=False)
    cmap = LinearSegmentedColormap.from_list("white_black", ["white", "black"]).with_extremes(bad="#d9d9d9")
    labels = [f"{s:g}" for s in SIGMA_GRID]  # cells without runs are grey
    rows = []
    image = None
    for a, system in enumerate(systems):
        for b, method in enumerate(methods):
            median, counts = median_grid(records, system, method)
            ax = axes[a, b]
            image = ax.imshow(np.where(np.isinf(median), _ERROR_RANGE[1], median), origin="lower", cmap=cmap,
                              vmin=_ERROR_RANGE[0], vmax=_ERROR_RANGE[1], aspect="equal")
            ax.set_xticks(range(len(SIGMA_GRID)), labels, rotation=90, fontsize=6)
            ax.set_yticks(range(len(SIGMA_GRID)), labels, fontsize=6)
            ax.set_xlabel(r"$\sigma_u$", fontsize=8)
            ax.set_ylabel(r"$\sigma_0$", fontsize=8)
            ax.set_title(f"{METHODS.get(method, method)} ({method}), {system}", fontsize=8)
            for i, j in zip(*np.nonzero(counts[:, :, 0])):
                rows.append({"system": system, "method": method, "sigma_u": SIGMA_GRID[j], "sigma_x0": SIGMA_GRID[i],
                             "median_error": float(median[i, j]), "runs": int(counts[i, j, 0]),
                             "failed": int(counts[i, j, 1])})
    fig.colorbar(image, ax=axes, shrink=0.8, label="median error (P2-19)")
    png = out / "figure_p2_2.png"
    fig.savefig(png, dpi=150)
    return [png, write_csv(out / "figure_p2_2.csv", rows)]


# ------------------------------------------------------------------ Figure P2-3
def _distribution(errors: np.ndarray) -> dict[str, float]:
    """Statistics of the successful fits of one group and the number of failed ones."""
    finite = errors[np.isfinite(errors)]
    stats = {"runs": len(errors), "failed": int(len(errors) - len(finite))}
    if not len(finite):
        return {**stats, **dict.fromkeys(("median", "q25", "q75", "mean", "std"), math.nan)}
    q25, q75 = np.percentile(finite, [25, 75])
    return {**stats, "median": float(np.median(finite)), "q25": float(q25), "q75": float(q75),
            "mean": float(finite.mean()), "std": float(finite.std(ddof=1)) if len(finite) > 1 else math.nan}


def _log_range(stats: Sequence[dict]) -> tuple[float, float]:
    """Limits of Figure P2-3's log axis: the boxes, medians and means of the successful fits."""
    values = [v for st in stats for v in (st["q25"], st["median"], st["q75"], st["mean"])
              if np.isfinite(v) and v > 0]
    values += [st["mean"] + st["std"] for st in stats if np.isfinite(st["mean"]) and np.isfinite(st["std"])]
    if not values:
        return 1e-3, 1.0
    return min(values) / 3.0, max(values) * 30.0      # room on the right for the failure counts


def figure_p2_3(records: Sequence[dict], out: pathlib.Path) -> list[pathlib.Path]:
    """Figure P2-3: P2-19 error distributions for σ_u = σ_0, per system and method.

    As in the thesis: a diamond for the mean, a vertical line for the median, a box from the
    25th to the 75th percentile and whiskers of one standard deviation around the mean — of
    the *successful* fits; failed fits are not values on the error axis but a count
    ("3 failed") beside the box.  A whisker that would reach below zero on the log axis ends at
    the axis with an arrow head.  Writes ``figure_p2_3.png`` and ``figure_p2_3.csv`` (the same
    statistics, with ``runs`` and ``failed``).
    """
    records, out = _check(records), pathlib.Path(out)
    out.mkdir(parents=True, exist_ok=True)
    diagonal = [r for r in records if _grid_index(r["sigma_u"], "sigma_u") == _grid_index(r["sigma_x0"], "sigma_x0")]
    if not diagonal:
        raise DataError("Figure P2-3 needs runs with sigma_u == sigma_x0")
    methods = _methods(diagonal)
    systems = [s for s in SYSTEMS if any(r["system"] == s for r in diagonal)]
    fig = Figure(figsize=(6.0 * len(systems), 7.0), constrained_layout=True)
    axes = fig.subplots(1, len(systems), squeeze=False)[0]
    colours = ["#1b9e77", "#d95f02", "#7570b3", "#e7298a", "#66a61e"]
    height = 0.8 / len(methods)
    rows = []
    for system in systems:
        groups = _groups((r for r in diagonal if r["system"] == system),
                         lambda r: (r["method"], _grid_index(r["sigma_u"], "sigma_u")))
        for (method, k), rs in sorted(groups.items(), key=lambda t: (methods.index(t[0][0]), t[0][1])):
            rows.append({"system": system, "method": method, "sigma": SIGMA_GRID[k], "_k": k,
                         **_distribution(np.array([_error(r["error"]) for r in rs]))})
    left, right = _log_range(rows)
    for ax, system in zip(axes, systems):
        for st in (r for r in rows if r["system"] == system):
            m = methods.index(st["method"])
            y = st["_k"] + (m - (len(methods) - 1) / 2) * height
            c = colours[m % len(colours)]
            if np.isfinite(st["q25"]):
                ax.add_patch(Rectangle((st["q25"], y - 0.4 * height), st["q75"] - st["q25"], 0.8 * height,
                                       facecolor=c, alpha=0.5, edgecolor=c))
                ax.plot([st["median"]] * 2, [y - 0.4 * height, y + 0.4 * height], color="black", lw=1)
                std = 0.0 if math.isnan(st["std"]) else st["std"]
                low = st["mean"] - std
                ax.plot([max(low, left), st["mean"] + std], [y, y], color=c, lw=0.8)
                if low <= left:
                    ax.plot(left, y, marker="<", color=c, ms=3)
                ax.plot(st["mean"], y, marker="D", color=c, ms=3)
            if st["failed"]:
                end = st["q75"] if np.isfinite(st["q75"]) else left
                end = max(end, st["mean"] + (0.0 if math.isnan(st["std"]) else st["std"])) \
                    if np.isfinite(st["mean"]) else end
                ax.annotate(f"{st['failed']} failed", (end, y), xytext=(4, 0), textcoords="offset points",
                            va="center", fontsize=5, color=c)
        ax.set_xscale("log")
        ax.set_xlim(left, right)
        ax.set_yticks(range(len(SIGMA_GRID)), [f"{s:g}" for s in SIGMA_GRID], fontsize=7)
        ax.set_ylim(-0.6, len(SIGMA_GRID) - 0.4)
        ax.set_xlabel("error (P2-19) of the successful fits; failed fits counted beside the box")
        ax.set_ylabel(r"$\sigma_u = \sigma_0$")
        ax.set_title(SYSTEMS[system], fontsize=9)
        for m, method in enumerate(methods):
            ax.plot([], [], color=colours[m % len(colours)], lw=6, label=f"{METHODS.get(method, method)} ({method})")
        ax.legend(fontsize=7, loc="lower right")
    png = out / "figure_p2_3.png"
    fig.savefig(png, dpi=150)
    return [png, write_csv(out / "figure_p2_3.csv", [{k: v for k, v in r.items() if k != "_k"} for r in rows])]


# ------------------------------------------------------------------ Table P2-1
def table_p2_1(records: Sequence[dict], out: pathlib.Path) -> list[pathlib.Path]:
    """Table P2-1: median fit time per system and method over all runs, with the ratio to
    Method 1 and the thesis' MATLAB medians, and the failed fits per noise level
    (:func:`failure_rates`).  Writes ``table_p2_1.md``, ``table_p2_1.csv`` and
    ``table_p2_1_failures.csv``."""
    records, out = _check(records), pathlib.Path(out)
    out.mkdir(parents=True, exist_ok=True)
    methods = _methods(records)
    groups = _groups(records, lambda r: (r["system"], r["method"]))
    # runs that never returned (error, timeout, crash) have no fit time: counted, not timed
    timed = {key: [float(r["fit_seconds"]) for r in rs if r["fit_seconds"] is not None] for key, rs in groups.items()}
    medians = {key: float(np.median(t)) if t else math.nan for key, t in timed.items()}
    rows = []
    for system in SYSTEMS:
        base = medians.get((system, "kkt-relaxed"), math.nan)
        for method in methods:
            if (system, method) not in medians:
                continue
            t, rs = medians[(system, method)], groups[(system, method)]
            thesis = THESIS_SECONDS.get((system, method))
            rows.append({"system": system, "method": method, "label": METHODS.get(method, method),
                         "median_seconds": t, "ratio_to_method_1": t / base if base > 0 else math.nan,
                         "runs": len(rs), "failed": sum(math.isinf(_error(r["error"])) for r in rs),
                         "thesis_seconds": thesis if thesis is not None else math.nan,
                         "speedup_vs_thesis": thesis / t if thesis is not None and t > 0 else math.nan})
    md = out / "table_p2_1.md"
    lines = ["| System | Method | Median fit time | Ratio to Method 1 | Thesis (MATLAB) | Runs | Failed |",
             "|---|---|---|---|---|---|---|"]
    for r in rows:
        thesis = f"{r['thesis_seconds']:.3g} s" if not math.isnan(r["thesis_seconds"]) else "–"
        median = f"{1e3 * r['median_seconds']:.3g} ms" if not math.isnan(r["median_seconds"]) else "–"
        lines.append(f"| {SYSTEMS[r['system']]} | {r['label']} (`{r['method']}`) | {median} "
                     f"| {r['ratio_to_method_1']:.3g} | {thesis} | {r['runs']} | {r['failed']} |")
    failures = failure_rates(records)
    lines += ["", "Failed fits (status not optimal, scored inf) per noise level sigma = max(sigma_u, sigma_0) "
              "of a cell: failed / runs", "",
              "| System | Method | " + " | ".join(f"{s:g}" for s in SIGMA_GRID) + " |",
              "|---|---|" + "---|" * len(SIGMA_GRID)]
    for (system, method), cells in failures.items():
        entries = [f"{cells[s][0]}/{cells[s][1]}" if s in cells else "–" for s in SIGMA_GRID]
        lines.append(f"| {SYSTEMS[system]} | {METHODS.get(method, method)} | " + " | ".join(entries) + " |")
    md.write_text("\n".join(lines) + "\n")
    rates = [{"system": system, "method": method, "sigma": s, "failed": f, "runs": n}
             for (system, method), cells in failures.items() for s, (f, n) in sorted(cells.items())]
    return [md, write_csv(out / "table_p2_1.csv", rows), write_csv(out / "table_p2_1_failures.csv", rates)]


def failure_rates(records: Sequence[dict]) -> dict[tuple[str, str], dict[float, tuple[int, int]]]:
    """Failed fits and runs per system, method and noise level :math:`\\max(\\sigma_u, \\sigma_0)` of a cell.

    Returns ``{(system, method): {sigma: (failed, runs)}}`` in the order of :data:`SYSTEMS` and
    the methods.
    """
    records = _check(records)
    out: dict = {}
    for system in SYSTEMS:
        for method in _methods(records):
            rs = [r for r in records if r["system"] == system and r["method"] == method]
            if not rs:
                continue
            cells = defaultdict(lambda: [0, 0])
            for r in rs:
                level = SIGMA_GRID[max(_grid_index(r["sigma_u"], "sigma_u"), _grid_index(r["sigma_x0"], "sigma_x0"))]
                cells[level][0] += math.isinf(_error(r["error"]))
                cells[level][1] += 1
            out[(system, method)] = {s: tuple(v) for s, v in cells.items()}
    return out


# ------------------------------------------------------------------ all of it
def write_all(records: Sequence[dict], out: pathlib.Path) -> list[pathlib.Path]:
    """Figures P2-2 and P2-3 and Table P2-1 into ``out``; returns the written paths."""
    records = _check(records)
    paths = figure_p2_2(records, out) + table_p2_1(records, out)
    if any(_grid_index(r["sigma_u"], "sigma_u") == _grid_index(r["sigma_x0"], "sigma_x0") for r in records):
        paths += figure_p2_3(records, out)
    return paths
