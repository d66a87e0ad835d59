"""The leaderboard report: one self-contained HTML file plus a Markdown version.

``build(store, out)`` writes ``out/report.html`` (inline CSS, plots as base64 PNG, no
network access needed) and ``out/report.md`` (plots as ``out/figures/*.png``):

* **Aggregate across tasks** — per method the interquartile mean (IQM) of the ranking metric
  over all its runs on all tasks, with a 95 % stratified-bootstrap CI (runs resampled within
  each task), and the probability of improvement over a reference method (rliable's
  conventions, see :mod:`eval.stats`); methods are ranked by IQM.
* **Per task** — methods ranked by IQM with the CI, the median of every metric of the task,
  the runs that succeeded, failures by status, median fit time and data used, and the sweeps
  the numbers come from.
* **Compute to error** — where the store holds budget series, the P2-19 error against env
  steps and CPU seconds per task (:mod:`eval.budget_curves`).
* **Failed runs** — status and error text of every failed run (first ones).
* **Provenance** — for every sweep the numbers come from: package version, git revision,
  machine, Python, date, command and the sweep file; cells cite their sweeps by number.

Failed runs score ``inf`` (the worst value), as in :mod:`eval.tables`.  The ranking metric is
lower-is-better (:func:`eval.evaluate.ranking_metrics`); higher-is-better metrics (constraint
precision and recall) appear as per-task median columns, failed runs as ``-inf``.  Every
string that comes from a config or the store is escaped (``html.escape``; Markdown cells also
escape ``|``).
"""

from __future__ import annotations

import base64
import dataclasses
import html
import io
import json
import math
import pathlib
from collections import Counter
from collections.abc import Mapping, Sequence

import numpy as np
from matplotlib.figure import Figure  # the Agg canvas, no pyplot state, no display

from eval import budget_curves
from eval.evaluate import metric_label, ranking_metrics
from eval.provenance import provenance
from eval.stats import DEFAULT_REPS, bootstrap_ci, median_iqr, probability_of_improvement
from eval.store import RunRecord, Store
from eval.tables import DATA_KEYS, Cell, cells, data_keys, default_metric, fmt, md_escape, scores, select
from ioc_envs import ConfigError

__all__ = ["build", "Leaderboard", "MAX_FAILURES_LISTED"]

MAX_FAILURES_LISTED = 200
_LOG_FLOOR = 1e-16

_CSS = """
body{font-family:system-ui,-apple-system,"Segoe UI",sans-serif;margin:2em auto;max-width:72em;color:#222;
line-height:1.45;padding:0 1em}
h1{font-size:1.6em}h2{border-bottom:1px solid #ccc;padding-bottom:.2em;margin-top:2em}
table{border-collapse:collapse;margin:.8em 0;font-size:.9em}
th,td{border:1px solid #ddd;padding:.3em .6em;text-align:right}th{background:#f3f3f3}
td:first-child,th:first-child,td.text{text-align:left}
tr:nth-child(even){background:#fafafa}.meta{color:#555;font-size:.9em}
img{max-width:100%;height:auto;display:block;margin:.5em 0}
pre{background:#f6f6f6;padding:.6em;overflow-x:auto;font-size:.85em}
details{margin:.4em 0}code{background:#f3f3f3;padding:0 .2em}
"""


@dataclasses.dataclass
class _Row:
    label: str
    estimate: float
    low: float
    high: float
    cells: list[Cell]


def _check_ranking_metric(metric: str) -> None:
    if metric not in ranking_metrics():
        raise ConfigError(f"cannot rank by {metric!r}: the leaderboard ranks by a lower-is-better metric, one of "
                          f"{ranking_metrics()} (higher-is-better ones are in tables and the per-task columns)")


class Leaderboard:
    """The numbers of a report, computed from the runs of a store.

    Parameters
    ----------
    records : list of RunRecord
    metric : str
        The ranking metric, one of :func:`eval.evaluate.ranking_metrics` (lower is better).
    reference : str, optional
        Label of the reference method for the probability of improvement.
    reps, seed : int
        Bootstrap replicates and seed.

    Raises
    ------
    ConfigError
        Unknown or higher-is-better ranking metric, unknown reference method.
    """

    def __init__(self, records: Sequence[RunRecord], metric: str, reference: str | None = None,
                 reps: int = DEFAULT_REPS, seed: int = 0):
        _check_ranking_metric(metric)
        self.records, self.metric, self.reps, self.seed = list(records), metric, reps, seed
        self.cells = cells(self.records, metric)
        self.tasks = sorted({t for _, t in self.cells})
        self.labels = sorted({m for m, _ in self.cells})
        if reference is not None and reference not in self.labels:
            raise ConfigError(f"reference method {reference!r} has no runs; methods: {self.labels}")
        self.reference = reference or ("kkt-relaxed" if "kkt-relaxed" in self.labels else self.labels[0])
        self.per_task = {t: self._rank([(m, [c]) for (m, tt), c in self.cells.items() if tt == t]) for t in self.tasks}
        self.aggregate = self._rank([(m, [c for (mm, _), c in self.cells.items() if mm == m]) for m in self.labels])
        self.improvement = {row.label: self._improvement(row.label) for row in self.aggregate}

    def _rank(self, groups: list[tuple[str, list[Cell]]]) -> list[_Row]:
        rows = []
        for label, group in groups:
            strata = [c.scores for c in group if c.scores is not None]
            if not strata:
                continue
            est, low, high = bootstrap_ci(strata, reps=self.reps, seed=self.seed)
            rows.append(_Row(label, est, low, high, group))
        return sorted(rows, key=lambda r: (r.estimate, r.high, r.label))

    def _improvement(self, label: str) -> tuple[float, float, float] | None:
        if label == self.reference:
            return None
        common = [t for t in self.tasks if (label, t) in self.cells and (self.reference, t) in self.cells
                  and self.cells[(label, t)].scores is not None and self.cells[(self.reference, t)].scores is not None]
        if not common:
            return None
        return probability_of_improvement([self.cells[(label, t)].scores for t in common],
                                          [self.cells[(self.reference, t)].scores for t in common],
                                          reps=self.reps, seed=self.seed)

    def failures(self) -> list[RunRecord]:
        return [r for r in self.records if not r.ok]


# ---------------------------------------------------------------------- plots
def _mpl(text: str) -> str:
    """Text for matplotlib, which would read ``$...$`` in a label as math."""
    return str(text).replace("$", r"\$")


def _axes(height: float) -> tuple[Figure, object]:
    fig = Figure(figsize=(6.4, height))
    return fig, fig.subplots()


def _png(fig: Figure) -> bytes:
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=110, bbox_inches="tight")
    return buf.getvalue()


def _scale(ax, values: np.ndarray, axis: str = "x") -> np.ndarray:
    """Log axis when positive values span > 2 decades (values <= 0 drawn at 1e-16)."""
    finite = values[np.isfinite(values)]
    pos = finite[finite > 0]
    if len(pos) and (pos.max() / max(pos.min(), _LOG_FLOOR) > 100 or (finite <= 0).any() and pos.max() > 0):
        (ax.set_xscale if axis == "x" else ax.set_yscale)("log")
        return np.where(np.isfinite(values), np.maximum(values, _LOG_FLOOR), values)
    return values


def _interval_plot(rows: list[_Row], title: str, xlabel: str) -> bytes:
    fig, ax = _axes(0.45 * len(rows) + 1.2)
    est = np.array([r.estimate for r in rows])
    low, high = np.array([r.low for r in rows]), np.array([r.high for r in rows])
    shown = _scale(ax, np.concatenate([est, low, high]))
    est, low, high = np.split(shown, 3)
    finite_hi = high[np.isfinite(high)]
    edge = (finite_hi.max() if len(finite_hi) else 1.0) * (3 if ax.get_xscale() == "log" else 1.1)
    y = np.arange(len(rows))[::-1]
    for yi, e, lo, hi in zip(y, est, low, high):
        if math.isinf(e):
            ax.plot([edge], [yi], "x", color="C3")
            continue
        ax.plot([lo, min(hi, edge)], [yi, yi], color="C0", lw=6, alpha=0.45, solid_capstyle="butt")
        ax.plot([e], [yi], "|", color="k", ms=14, mew=2)
    ax.set_yticks(y, [_mpl(r.label) for r in rows])
    ax.set_xlabel(xlabel)
    ax.set_title(title, fontsize=10)
    ax.grid(axis="x", alpha=0.3)
    return _png(fig)


def _task_plot(rows: list[_Row], task: str, xlabel: str) -> bytes:
    fig, ax = _axes(0.45 * len(rows) + 1.2)
    allv = np.concatenate([r.cells[0].scores for r in rows])
    _scale(ax, allv)
    finite = allv[np.isfinite(allv)]
    edge = (finite.max() if len(finite) else 1.0) * (3 if ax.get_xscale() == "log" else 1.1)
    rng = np.random.default_rng(0)
    y = np.arange(len(rows))[::-1]
    for yi, row in zip(y, rows):
        s = row.cells[0].scores
        shown = np.maximum(s, _LOG_FLOOR) if ax.get_xscale() == "log" else s
        jitter = yi + rng.uniform(-0.18, 0.18, len(s))
        ok = np.isfinite(shown)
        ax.plot(shown[ok], jitter[ok], "o", ms=4, alpha=0.6, color="C0")
        ax.plot(np.full((~ok).sum(), edge), jitter[~ok], "x", ms=6, color="C3")
        if math.isfinite(row.estimate):
            ax.plot([max(row.estimate, _LOG_FLOOR) if ax.get_xscale() == "log" else row.estimate], [yi],
                    "|", color="k", ms=16, mew=2)
    ax.set_yticks(y, [_mpl(r.label) for r in rows])
    ax.set_ylim(-0.6, len(rows) - 0.4)
    ax.set_xlabel(xlabel + " (dots: runs, bar: IQM, x: failed)")
    ax.set_title(_mpl(task), fontsize=10)
    ax.grid(axis="x", alpha=0.3)
    return _png(fig)


def _cost_plot(board: Leaderboard) -> bytes:
    fig, ax = _axes(4.2)
    xs, ys, names = [], [], []
    for row in board.aggregate:
        times = [r.fit_seconds for c in row.cells for r in c.records if r.fit_seconds is not None]
        if times and math.isfinite(row.estimate):
            xs.append(float(np.median(times)))
            ys.append(row.estimate)
            names.append(row.label)
    if xs:
        ax.set_xscale("log")
        y = _scale(ax, np.array(ys), axis="y")
        ax.scatter(xs, y, color="C0")
        for xi, yi, n in zip(xs, y, names):
            ax.annotate(_mpl(n), (xi, yi), textcoords="offset points", xytext=(4, 3), fontsize=8)
    ax.set_xlabel("median fit time per run [s]")
    ax.set_ylabel(f"IQM {metric_label(board.metric)} (all tasks)")
    ax.set_title("accuracy vs fit time", fontsize=10)
    ax.grid(alpha=0.3)
    return _png(fig)


def _improvement_plot(board: Leaderboard) -> bytes | None:
    rows = [_Row(label, *board.improvement[label], []) for label in board.labels if board.improvement.get(label)]
    if not rows:
        return None
    fig, ax = _axes(0.45 * len(rows) + 1.2)
    y = np.arange(len(rows))[::-1]
    for yi, r in zip(y, rows):
        ax.plot([r.low, r.high], [yi, yi], color="C2", lw=6, alpha=0.5, solid_capstyle="butt")
        ax.plot([r.estimate], [yi], "|", color="k", ms=14, mew=2)
    ax.axvline(0.5, color="gray", ls="--", lw=1)
    ax.set_xlim(0, 1)
    ax.set_yticks(y, [_mpl(r.label) for r in rows])
    ax.set_xlabel(_mpl(f"P(method better than {board.reference}) on {metric_label(board.metric)}"))
    ax.grid(axis="x", alpha=0.3)
    return _png(fig)


# ---------------------------------------------------------------------- documents
class _Doc:
    """Builds the HTML and the Markdown text side by side (every string escaped here)."""

    def __init__(self, fig_dir: pathlib.Path):
        self.html: list[str] = []
        self.md: list[str] = []
        self.fig_dir = fig_dir
        self._n_fig = 0

    def heading(self, level: int, text: str, anchor: str | None = None) -> None:
        ident = f' id="{anchor}"' if anchor else ""
        self.html.append(f"<h{level}{ident}>{html.escape(text)}</h{level}>")
        self.md.append(f"{'#' * level} {md_escape(text)}\n")

    def para(self, text: str, cls: str | None = None) -> None:
        c = f' class="{cls}"' if cls else ""
        self.html.append(f"<p{c}>{html.escape(text)}</p>")
        self.md.append(md_escape(text) + "\n")

    def table(self, header: list[str], rows: list[list[str]], text_cols: int = 1) -> None:
        head = "".join(f"<th>{html.escape(h)}</th>" for h in header)
        cls = ['<td class="text">' if i < text_cols else "<td>" for i in range(len(header))]
        body = "".join("<tr>" + "".join(f"{c}{html.escape(v)}</td>" for c, v in zip(cls, r)) + "</tr>" for r in rows)
        self.html.append(f"<table><thead><tr>{head}</tr></thead><tbody>{body}</tbody></table>")
        self.md.append("| " + " | ".join(md_escape(h) for h in header) + " |")
        self.md.append("|" + "|".join(["---"] * text_cols + ["---:"] * (len(header) - text_cols)) + "|")
        self.md.extend("| " + " | ".join(md_escape(v) for v in r) + " |" for r in rows)
        self.md.append("")

    def figure(self, png: bytes | None, alt: str) -> None:
        if png is None:
            return
        self._n_fig += 1
        name = f"figure-{self._n_fig:02d}.png"
        (self.fig_dir / name).write_bytes(png)
        data = base64.b64encode(png).decode()
        self.html.append(f'<img alt="{html.escape(alt, quote=True)}" src="data:image/png;base64,{data}">')
        self.md.append(f"![{md_escape(alt)}](figures/{name})\n")

    def pre(self, summary: str, text: str) -> None:
        self.html.append(f"<details><summary>{html.escape(summary)}</summary><pre>{html.escape(text)}</pre></details>")
        fence = "````" if "```" in text else "```"
        self.md.append(f"{md_escape(summary)}:\n\n{fence}\n{text}\n{fence}\n")

    def render_html(self, title: str) -> str:
        return ("<!DOCTYPE html>\n<html lang=\"en\"><head><meta charset=\"utf-8\">"
                f"<title>{html.escape(title)}</title><style>{_CSS}</style></head><body>\n"
                + "\n".join(self.html) + "\n</body></html>\n")


def _ci(est: float, low: float, high: float) -> str:
    return f"{fmt(est)} [{fmt(low)}, {fmt(high)}]"


def _sweeps(cells_: Sequence[Cell]) -> str:
    ids = sorted({i for c in cells_ for i in c.sweeps})
    return ", ".join(f"S{i}" for i in ids)


def _median_text(values: list[float]) -> str:
    return fmt(float(np.median(values))) if values else "–"


def build(store: Store, out, *, metric: str | None = None, reference: str | None = None,
          tasks: Sequence[str] | None = None, labels: Sequence[str] | None = None,
          keys: Sequence[str] | None = None, versions: Mapping[str, int] | None = None,
          title: str = "ioc-bench leaderboard", reps: int = DEFAULT_REPS, seed: int = 0,
          notes: Sequence[str] = ()) -> tuple[pathlib.Path, pathlib.Path]:
    """Write ``report.html`` and ``report.md`` (and ``figures/``) into ``out``.

    Parameters
    ----------
    store : Store
    out : path
        Output directory (created).
    metric : str, optional
        Ranking metric (default: the primary metric of the first stored task).
    reference : str, optional
        Reference method label for the probability of improvement (default ``kkt-relaxed``
        if present, else the first label).
    tasks, labels, keys : sequence of str, optional
        Restrict to these tasks / method labels / run keys.
    versions : mapping of str to int, optional
        The version to report per task (default: the latest stored of each; versions are
        never pooled, :func:`eval.tables.select`).
    notes : sequence of str
        Extra paragraphs under the title (e.g. methods left out of a quick run).

    Returns
    -------
    (html_path, md_path)
    """
    metric = metric or default_metric(store, tasks)
    _check_ranking_metric(metric)
    selection = select(store, tasks=tasks, labels=labels, keys=keys, versions=versions)
    records = selection.records
    board = Leaderboard(records, metric, reference, reps=reps, seed=seed)
    out = pathlib.Path(out)
    fig_dir = out / "figures"
    fig_dir.mkdir(parents=True, exist_ok=True)
    for old in fig_dir.glob("figure-*.png"):
        old.unlink()
    stored = store.task_definitions()
    definitions = {name: stored.get((name, version), {}) for name, version in selection.versions.items()}
    doc = _Doc(fig_dir)
    here = provenance()
    what = metric_label(metric)

    doc.heading(1, title)
    doc.para(f"Ranking metric: {what} ({metric}), lower is better. {len(records)} runs of "
             f"{len(board.labels)} methods on {len(board.tasks)} tasks from {store.path.name}. "
             f"IQM = interquartile mean over runs; [low, high] = 95% stratified-bootstrap confidence interval "
             f"({reps} replicates, seed {seed}); failed runs score inf (worst). Generated {here['date']} by "
             f"ioc-bench {here['package_version']} (git {here['git_revision']}). Numbers of one version per "
             f"task, never pooled across versions: {selection.note()}.", cls="meta")
    for note in notes:
        doc.para(note)

    doc.heading(2, "Aggregate across tasks", "aggregate")
    n_tasks = len(board.tasks)
    rows = []
    for rank, row in enumerate(board.aggregate, 1):
        poi = board.improvement.get(row.label)
        runs = [r for c in row.cells for r in c.records]
        rows.append([str(rank), row.label, _ci(row.estimate, row.low, row.high),
                     "reference" if row.label == board.reference else ("–" if poi is None else _ci(*poi)),
                     f"{len([c for c in row.cells if c.scores is not None])}/{n_tasks}",
                     f"{sum(r.ok for r in runs)}/{len(runs)}",
                     _median_text([r.fit_seconds for r in runs if r.fit_seconds is not None]), _sweeps(row.cells)])
    doc.table(["rank", "method", f"IQM {what} [95% CI]", f"P(better than {board.reference}) [95% CI]",
               "tasks", "ok runs", "median fit [s]", "sweeps"], rows, text_cols=2)
    if any(len([c for c in row.cells if c.scores is not None]) < n_tasks for row in board.aggregate):
        doc.para("Methods that ran on fewer tasks are aggregated over their own tasks only; compare them "
                 "per task.")
    if board.aggregate:
        doc.figure(_interval_plot(board.aggregate, "IQM over all runs and tasks (95% CI)", what), "aggregate IQM")
        doc.figure(_improvement_plot(board), "probability of improvement")
        doc.figure(_cost_plot(board), "accuracy vs fit time")
    else:
        doc.para(f"{what} applies to none of the methods.")

    doc.heading(2, "Per task", "tasks")
    for i, task in enumerate(board.tasks):
        definition = definitions.get(task, {})
        doc.heading(3, task, f"task-{i}")
        if definition:
            doc.para(f"{definition.get('description', '')} — env {definition.get('env_id')} "
                     f"{json.dumps(definition.get('env_kwargs'))}, {definition.get('n_demos')} demonstration(s), "
                     f"sigma_u = {definition.get('sigma_u')}, sigma_x0 = {definition.get('sigma_x0')}, "
                     f"{definition.get('demonstrator', 'exact')} demonstrator, "
                     f"{definition.get('heldout')} held-out states (seed {definition.get('heldout_seed')}), "
                     f"data: {definition.get('data_kind', 'demonstrations')}, version {definition.get('version')}.")
        task_metrics = [m for m in definition.get("metrics", [metric]) if m != metric]
        used = data_keys([r for c in board.per_task[task] for r in c.cells[0].records])
        rows = []
        for rank, row in enumerate(board.per_task[task], 1):
            cell = row.cells[0]
            med = median_iqr(cell.scores)
            others = []
            for m in task_metrics:  # medians with failures as inf, like the ranking metric
                values = scores(cell.records, m)
                others.append("n/a" if values is None else fmt(median_iqr(values)[0]))
            failures = Counter(r.status for r in cell.records if not r.ok)
            data = [_median_text([r.data_used[k] for r in cell.records if k in r.data_used]) for k in used]
            rows.append([str(rank), row.label, _ci(row.estimate, row.low, row.high),
                         f"{fmt(med[0])} [{fmt(med[1])}, {fmt(med[2])}]", *others, f"{cell.n_ok}/{cell.n}",
                         ", ".join(f"{n} {s}" for s, n in sorted(failures.items())) or "–",
                         _median_text([r.fit_seconds for r in cell.records if r.fit_seconds is not None]),
                         *data, _sweeps([cell])])
        missing = sorted({m for (m, t), c in board.cells.items() if t == task and c.scores is None})
        doc.table(["rank", "method", f"IQM {what} [95% CI]", "median [IQR]",
                   *(f"median {metric_label(m)}" for m in task_metrics), "ok runs", "failures",
                   "median fit [s]", *(DATA_KEYS.get(k, k) for k in used), "sweeps"], rows, text_cols=2)
        if missing:
            doc.para(f"{what} does not apply to: {', '.join(missing)}.")
        if board.per_task[task]:
            doc.figure(_task_plot(board.per_task[task], task, what), f"runs on {task}")

    budget_curves.add_section(doc, records)   # compute-to-error curves, where the store has budget series

    failures = board.failures()
    doc.heading(2, "Failed runs", "failures")
    if failures:
        doc.para(f"{len(failures)} of {len(records)} runs failed" + (
            f"; the first {MAX_FAILURES_LISTED} are listed" if len(failures) > MAX_FAILURES_LISTED else "") + ".")
        doc.table(["task", "method", "seed", "status", "error (last line)", "sweep"],
                  [[r.task, r.label, str(r.seed), r.status, (r.error.strip().splitlines() or [""])[-1][:300],
                    f"S{r.sweep_id}"] for r in failures[:MAX_FAILURES_LISTED]], text_cols=5)
    else:
        doc.para("None.")

    doc.heading(2, "Provenance", "provenance")
    doc.para("Every number above aggregates stored runs; the sweeps column of each row names the sweep "
             "invocations that computed them.")
    used = {r.sweep_id for r in records}
    sweeps = [s for s in store.sweeps() if s["id"] in used]
    doc.table(["sweep", "source", "runs", "package", "git revision", "machine", "python", "date", "command"],
              [[f"S{s['id']}", s["source"], str(sum(r.sweep_id == s["id"] for r in records)),
                s["provenance"].get("package_version", ""), s["provenance"].get("git_revision", ""),
                s["provenance"].get("machine", ""), s["provenance"].get("python", ""),
                s["provenance"].get("date", ""), s["provenance"].get("command", "")] for s in sweeps], text_cols=9)
    for s in sweeps:
        if s["text"]:
            doc.pre(f"S{s['id']} sweep file {s['source']}", s["text"])

    html_path, md_path = out / "report.html", out / "report.md"
    html_path.write_text(doc.render_html(title), encoding="utf-8")
    md_path.write_text("\n".join(doc.md), encoding="utf-8")
    return html_path, md_path
