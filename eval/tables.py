"""Comparison tables from a results store: methods x tasks, in Markdown, CSV or LaTeX.

A cell summarises one metric over the seeds of a (method, task) pair as ``median [q25, q75]``
(``stat="median"``) or ``mean ± 95 % CI`` (``stat="mean"``, Student t).  Runs that failed
(any status but optimal/optimal_inaccurate: errors, timeouts, infeasible fits, ...) score
the worst value — ``inf``, or ``-inf`` for the higher-is-better metrics (constraint
precision and recall) — so a method cannot look better by failing; the ``ok`` column
counts the successful runs.  Where no successful run of a pair has the metric at all
(``param_error`` of a policy-only method) the cell reads ``n/a``.  Extra columns: median
fit time and the data used per run (demonstrations, transitions, ratings, env steps:
whatever the runs used) — the median on each task, shown as one number where the method's
tasks agree and as the range over its tasks where they differ (tasks of different sizes are
never pooled into one median).

A task's recipe changes only with its version, so runs of different versions of a task are
never pooled: tables show one version per task, the latest stored unless another is asked
for, and the caption says which (:func:`select`).

Markdown and LaTeX are wide (one column per task); CSV is long (one row per pair, numbers
only) for scripts.
"""

from __future__ import annotations

import csv
import dataclasses
import html
import io
import math
import pathlib
import re
from collections.abc import Mapping, Sequence

import numpy as np

from eval.evaluate import TIMINGS, higher_is_better, known_metrics, metric_label
from eval.paths import write_text
from eval.stats import iqm, mean_ci, median_iqr
from eval.store import RunRecord, Store
from eval.table_formats import FORMATS, STATS
from ioc_envs import ConfigError, DataError

__all__ = ["scores", "Cell", "cells", "render", "default_metric", "fmt", "latex_escape", "md_escape",
           "splice", "select", "Selection", "data_keys", "DATA_KEYS", "FORMATS", "STATS"]

#: display order and labels of the ``data_used`` entries (others follow, sorted)
DATA_KEYS = {"demonstrations": "demos", "transitions": "transitions", "ratings": "ratings",
             "rated_samples": "rated samples", "driving_logs": "driving logs", "env_steps": "env steps"}


def data_keys(records: Sequence[RunRecord]) -> list[str]:
    """The ``data_used`` entries of ``records``, in display order (the known ones first)."""
    present = {k for r in records for k in r.data_used}
    return [k for k in DATA_KEYS if k in present] + sorted(present - set(DATA_KEYS))


@dataclasses.dataclass(frozen=True)
class Selection:
    """Runs of a store restricted to one version per task (:func:`select`).

    Attributes
    ----------
    records : list of RunRecord
    versions : dict of str to int
        The version shown per task.
    hidden : int
        Runs of the same tasks under other versions, not shown.
    latest : bool
        Whether every task shows its latest stored version.
    data_kinds : dict of str to str
        Data kind per task (from the stored task definitions).
    """

    records: list[RunRecord]
    versions: dict[str, int]
    hidden: int
    latest: bool
    data_kinds: dict[str, str]

    def note(self) -> str:
        """One sentence naming the task versions (and data kinds) the numbers come from."""
        which = "the latest stored" if self.latest else "as selected"
        text = f"task versions ({which}): " + ", ".join(f"{t} v{v}" for t, v in sorted(self.versions.items()))
        if self.hidden:
            text += f"; {self.hidden} runs of other versions not shown (select with --task-version TASK=V)"
        kinds = sorted(set(self.data_kinds.values()))
        return text + (f"; data: {', '.join(kinds)}" if kinds else "")


def select(store: Store, *, tasks: Sequence[str] | None = None, labels: Sequence[str] | None = None,
           keys: Sequence[str] | None = None, versions: Mapping[str, int] | None = None) -> Selection:
    """The stored runs of one version per task: the latest, or the one ``versions`` names.

    A task's recipe changes only with its version, so runs of different versions are never
    pooled (they need not measure the same thing).

    Raises
    ------
    ConfigError
        A requested version that the store does not hold for that task.
    DataError
        No runs match.
    """
    records = store.records(tasks=tasks, labels=labels, keys=keys)
    if not records:
        raise DataError(f"no runs in {store.path}" + (f" for tasks {list(tasks)}" if tasks else ""))
    stored: dict[str, set[int]] = {}
    for r in records:
        stored.setdefault(r.task, set()).add(r.task_version)
    chosen = {task: max(v) for task, v in stored.items()}
    for task, version in (versions or {}).items():
        if version not in stored.get(task, ()):
            raise ConfigError(f"no runs of task {task} version {version} in {store.path}; stored versions: "
                              f"{sorted(stored.get(task, ()))}")
        chosen[task] = version
    shown = [r for r in records if r.task_version == chosen[r.task]]
    definitions = store.task_definitions()
    kinds = {t: definitions.get((t, v), {}).get("data_kind", "demonstrations") for t, v in chosen.items()}
    latest = all(chosen[t] == max(v) for t, v in stored.items())
    return Selection(shown, chosen, len(records) - len(shown), latest, kinds)


def scores(records: Sequence[RunRecord], metric: str) -> np.ndarray | None:
    """Scores of ``metric`` over runs, the worst value for failed runs; None if it does not apply.

    The worst value is ``inf``, or ``-inf`` for a higher-is-better metric.
    """
    timing, worst = metric in TIMINGS, -math.inf if higher_is_better(metric) else math.inf
    values = [r.value(metric) if (r.ok or timing) else None for r in records]
    if not any(r.ok for r in records) or timing:
        return np.array([worst if v is None else v for v in values])
    if all(v is None for v, r in zip(values, records) if r.ok):
        return None
    return np.array([v if (r.ok and v is not None) else worst for v, r in zip(values, records)])


class Cell:
    """One (method, task) pair: its runs and their scores of a metric."""

    def __init__(self, records: Sequence[RunRecord], metric: str):
        self.records = list(records)
        self.scores = scores(self.records, metric)
        self.n = len(self.records)
        self.n_ok = sum(r.ok for r in self.records)

    @property
    def sweeps(self) -> list[int]:
        return sorted({r.sweep_id for r in self.records if r.sweep_id is not None})

    def summary(self) -> dict[str, float]:
        """median, q25, q75, mean, ci95 (Student t half-width) and iqm of the scores ({} if n/a)."""
        if self.scores is None:
            return {}
        med, q25, q75 = median_iqr(self.scores)
        mean, ci = mean_ci(self.scores)
        return {"median": med, "q25": q25, "q75": q75, "mean": mean, "ci95": ci, "iqm": iqm(self.scores)}


def cells(records: Sequence[RunRecord], metric: str) -> dict[tuple[str, str], Cell]:
    """(label, task) -> :class:`Cell` of the runs of each pair."""
    groups: dict[tuple[str, str], list[RunRecord]] = {}
    for r in records:
        groups.setdefault((r.label, r.task), []).append(r)
    return {k: Cell(v, metric) for k, v in sorted(groups.items())}


def default_metric(store: Store, tasks: Sequence[str] | None = None) -> str:
    """The primary metric of the first stored task (of ``tasks``; its latest version), else ``input_error``."""
    for (name, _), definition in sorted(store.task_definitions().items(), key=lambda kv: (kv[0][0], -kv[0][1])):
        if tasks is None or name in tasks:
            return definition["metrics"][0]
    return "input_error"


def fmt(x: float, latex: bool = False) -> str:
    """Three significant digits; ``±inf`` (failures) as ``inf`` / ``$\\infty$``, ``-inf`` / ``$-\\infty$``."""
    if math.isinf(x):
        sign = "-" if x < 0 else ""
        return f"${sign}\\infty$" if latex else f"{sign}inf"
    return "0" if x == 0 else f"{x:.3g}"


_LATEX = {"\\": r"\textbackslash{}", "&": r"\&", "%": r"\%", "$": r"\$", "#": r"\#", "_": r"\_",
          "{": r"\{", "}": r"\}", "~": r"\textasciitilde{}", "^": r"\textasciicircum{}",
          "<": r"\textless{}", ">": r"\textgreater{}"}
_LATEX_RE = re.compile("|".join(re.escape(c) for c in _LATEX))


def latex_escape(text: str) -> str:
    """Escape LaTeX's special characters."""
    return _LATEX_RE.sub(lambda m: _LATEX[m.group()], str(text))


def md_escape(text: str) -> str:
    """Escape text for a Markdown table cell (HTML specials and the pipe)."""
    return html.escape(str(text), quote=False).replace("|", "\\|")


def _cell_text(cell: Cell | None, stat: str, latex: bool) -> str:
    if cell is None:
        return "" if not latex else "--"
    if cell.scores is None:
        return "n/a"
    s = cell.summary()
    if stat == "median":
        return f"{fmt(s['median'], latex)} [{fmt(s['q25'], latex)}, {fmt(s['q75'], latex)}]"
    pm = "$\\pm$" if latex else "±"
    return f"{fmt(s['mean'], latex)} {pm} {fmt(s['ci95'], latex)}"


def _median_of(records: Sequence[RunRecord], get) -> float | None:
    values = [v for v in (get(r) for r in records) if v is not None]
    return float(np.median(values)) if values else None


def _data_text(per_task: Sequence[Sequence[RunRecord]], key: str, latex: bool, dash: str) -> str:
    """The data a method used per run: the median on each task, never pooled across tasks of
    different sizes — one number where the tasks agree, else ``min–max`` over the tasks."""
    medians = [m for m in (_median_of(runs, lambda r: r.data_used.get(key)) for runs in per_task) if m is not None]
    if not medians:
        return dash
    low, high = min(medians), max(medians)
    return fmt(low, latex) if low == high else f"{fmt(low, latex)}{'--' if latex else '–'}{fmt(high, latex)}"


def render(store: Store, *, tasks: Sequence[str] | None = None, metric: str | None = None,
           stat: str = "median", fmt_name: str = "md", labels: Sequence[str] | None = None,
           keys: Sequence[str] | None = None, versions: Mapping[str, int] | None = None) -> str:
    """The comparison table of a store (one version per task, the latest by default; :func:`select`).

    Parameters
    ----------
    store : Store
    tasks : sequence of str, optional
        Restrict to these tasks (default: all stored).
    metric : str, optional
        Default: the primary metric of the first task.
    stat : {"median", "mean"}
    fmt_name : {"md", "csv", "latex"}
    labels, keys : sequence of str, optional
        Restrict to these method labels / run keys.
    versions : mapping of str to int, optional
        The version to show per task (default: the latest stored of each).

    Raises
    ------
    ConfigError
        Unknown metric, statistic, format or task version.
    DataError
        No runs match.
    """
    if fmt_name not in FORMATS:
        raise ConfigError(f"unknown table format {fmt_name!r}; choose from {FORMATS}")
    if stat not in STATS:
        raise ConfigError(f"unknown statistic {stat!r}; choose from {STATS}")
    metric = metric or default_metric(store, tasks)
    if metric not in known_metrics():
        raise ConfigError(f"unknown metric {metric!r}; available: {known_metrics()}")
    selection = select(store, tasks=tasks, labels=labels, keys=keys, versions=versions)
    records = selection.records
    table = cells(records, metric)
    task_names = sorted({t for _, t in table})
    method_labels = sorted({m for m, _ in table})
    by_method = {m: [r for r in records if r.label == m] for m in method_labels}
    used = data_keys(records)
    if fmt_name == "csv":
        return _csv(table, metric, selection, used)
    latex = fmt_name == "latex"
    esc = latex_escape if latex else md_escape
    what = metric_label(metric)
    stat_text = "median [IQR]" if stat == "median" else "mean ± 95% CI"
    header = ["method", *task_names, "fit time [s]", *(DATA_KEYS.get(k, k) for k in used), "ok runs"]
    rows, dash = [], "--" if latex else "–"
    for m in method_labels:
        runs = by_method[m]
        fit = _median_of(runs, lambda r: r.fit_seconds)
        data = [_data_text([table[(m, t)].records for t in task_names if (m, t) in table], k, latex, dash)
                for k in used]
        rows.append([esc(m), *(_cell_text(table.get((m, t)), stat, latex) for t in task_names),
                     dash if fit is None else fmt(fit, latex), *data, f"{sum(r.ok for r in runs)}/{len(runs)}"])
    direction = "higher is better, failed runs count as -inf" if higher_is_better(metric) else \
        "failed runs count as inf"
    caption = (f"{what} ({metric}), {stat_text} over seeds; {direction}; fit time: median per run; "
               f"data used: median per run of each task, a range where the tasks differ; {selection.note()}")
    if latex:
        head = " & ".join(esc(h) for h in header)
        body = "\n".join(" & ".join(r) + r" \\" for r in rows)
        return (f"% {esc(caption)}\n\\begin{{tabular}}{{l{'r' * (len(header) - 1)}}}\n\\hline\n{head} \\\\\n"
                f"\\hline\n{body}\n\\hline\n\\end{{tabular}}\n")
    lines = [f"{md_escape(caption)}", "", "| " + " | ".join(md_escape(h) for h in header) + " |",
             "|" + "|".join(["---"] + ["---:"] * (len(header) - 1)) + "|"]
    lines += ["| " + " | ".join(r) + " |" for r in rows]
    return "\n".join(lines) + "\n"


def _csv(table: dict[tuple[str, str], Cell], metric: str, selection: Selection, used: list[str]) -> str:
    out = io.StringIO()
    writer = csv.writer(out, lineterminator="\n")
    stats_cols = ["median", "q25", "q75", "mean", "ci95", "iqm"]
    writer.writerow(["method", "task", "task_version", "data_kind", "metric", "runs", "ok", *stats_cols,
                     "fit_seconds_median", *used])
    for (m, t), cell in table.items():
        s = cell.summary()
        fit = _median_of(cell.records, lambda r: r.fit_seconds)
        data = [_median_of(cell.records, lambda r, k=k: r.data_used.get(k)) for k in used]
        writer.writerow([m, t, selection.versions[t], selection.data_kinds[t], metric, cell.n, cell.n_ok,
                         *(s.get(c, "") for c in stats_cols), "" if fit is None else fit,
                         *("" if d is None else d for d in data)])
    return out.getvalue()


def splice(path: str | pathlib.Path, block: str, text: str) -> None:
    """Replace the lines between ``<!-- block:begin -->`` and ``<!-- block:end -->`` in a file.

    This is how the README's comparison table is regenerated from a store instead of typed.

    Raises
    ------
    ConfigError
        If the file does not exist, cannot be read or written, or lacks exactly one pair of
        markers for ``block``.
    """
    path = pathlib.Path(path)
    begin, end = f"<!-- {block}:begin -->", f"<!-- {block}:end -->"
    if not path.is_file():
        raise ConfigError(f"cannot update {path}: no such file (the block {begin} ... {end} is replaced in "
                          "an existing file)")
    try:
        content = path.read_text(encoding="utf-8")
    except OSError as exc:
        raise ConfigError(f"cannot read {path}: {exc.strerror or type(exc).__name__}") from None
    if content.count(begin) != 1 or content.count(end) != 1 or content.index(begin) > content.index(end):
        raise ConfigError(f"{path} needs exactly one '{begin}' ... '{end}' pair")
    head, rest = content.split(begin, 1)
    _, tail = rest.split(end, 1)
    write_text(path, f"{head}{begin}\n{text.rstrip()}\n{end}{tail}", "file")
