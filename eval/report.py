"""The leaderboard report: one self-contained HTML file plus a Markdown version.

``build(store, out)`` writes ``out/report.html`` (inline CSS, plots as base64 PNG, no
network access needed) and ``out/report.md`` (plots as ``out/figures/*.png``):

* **Aggregate across tasks** — over all tasks and, where the tasks come from several
  environments, per suite (environment): the methods with a score on every task of the set,
  ranked by the interquartile mean (IQM) of their runs' *normalised ranks* per task
  (:func:`eval.stats.normalised_ranks`: raw scores of different tasks are not comparable,
  so they are normalised per task before aggregating, as rliable does), with a 95 %
  stratified-bootstrap CI (runs resampled within each task) and the probability of
  improvement over a reference method (rliable's conventions, see :mod:`eval.stats`).
  Methods with scores on only some tasks of the set are listed apart (partial coverage),
  with the tasks they cover and their probability of improvement on the tasks they share
  with the reference.
* **Per task** — methods ranked by the IQM of their raw scores with the CI, the median of
  every other metric of the task, the runs that succeeded, failures by status, median fit
  time and data used (per run, on this task only), and the sweeps the numbers come from.
* **Compute to error** — where the store holds budget series, the P2-19 error against env
  steps and CPU seconds per task (:mod:`eval.budget_curves`).
* **Failed runs** — status and error text of every failed run (first ones).
* **Provenance** — for every sweep the numbers come from: package version, git revision,
  machine, Python, date, command and the sweep file; cells cite their sweeps by number.

Failed runs score ``inf`` (the worst value), as in :mod:`eval.tables`.  The ranking metric is
lower-is-better (:func:`eval.evaluate.ranking_metrics`); higher-is-better metrics (constraint
precision and recall) appear as per-task median columns, failed runs as ``-inf``.  Every
string that comes from a config or the store is escaped (:mod:`eval.report_page`, which also
holds the layout and the sortable tables; the plots are in :mod:`eval.report_plots`).
"""

from __future__ import annotations

import dataclasses
import json
import math
import pathlib
from collections import Counter
from collections.abc import Mapping, Sequence

import numpy as np

from eval import budget_curves
from eval import report_plots as plots
from eval.evaluate import metric_label, ranking_metrics
from eval.provenance import provenance
from eval.report_page import Num, Page, interval, num
from eval.stats import DEFAULT_REPS, bootstrap_ci, median_iqr, normalised_ranks, probability_of_improvement
from eval.store import RunRecord, Store
from eval.tables import DATA_KEYS, Cell, cells, data_keys, default_metric, scores, select
from ioc_envs import ConfigError

__all__ = ["build", "Leaderboard", "Aggregate", "MAX_FAILURES_LISTED"]

MAX_FAILURES_LISTED = 200


@dataclasses.dataclass
class _Row:
    label: str
    estimate: float
    low: float
    high: float
    cells: list[Cell]


@dataclasses.dataclass
class Aggregate:
    """The ranking of the methods that ran on every task of a task set (normalised scores).

    Attributes
    ----------
    name : str
        "all tasks" or the suite (environment id).
    tasks : list of str
    rows : list of _Row
        Methods with a score on every task, ranked by the IQM of their normalised ranks
        (:func:`eval.stats.normalised_ranks`; the pool of each task is these methods' runs).
    improvement : dict of str to (estimate, low, high)
        P(better than the reference) over the tasks of the set (methods in ``rows``), or over
        the tasks a partial method shares with the reference.
    partial : dict of str to list of str
        Methods with scores on only some tasks of the set: the tasks they cover.
    reference : str or None
        The reference of ``improvement`` (None if it has no runs on these tasks).
    """

    name: str
    tasks: list[str]
    rows: list[_Row]
    improvement: dict[str, tuple[float, float, float]]
    partial: dict[str, list[str]]
    reference: str | None


def _check_ranking_metric(metric: str) -> None:
    if metric not in ranking_metrics():
        raise ConfigError(f"cannot rank by {metric!r}: the leaderboard ranks by a lower-is-better metric, one of "
                          f"{ranking_metrics()} (higher-is-better ones are in tables and the per-task columns)")


class Leaderboard:
    """The numbers of a report, computed from the runs of a store.

    Per task, methods are ranked by the IQM of their raw scores.  Across tasks, raw scores
    are not comparable (an input error of 1e-14 on one task, 0.3 on another), so every run is
    first normalised on its task (:func:`eval.stats.normalised_ranks`), and only methods
    with a score on every task of the set are ranked; those that ran on fewer tasks are
    listed apart with the tasks they cover.  The sets are all tasks and, where the tasks come
    from more than one suite (environment), each suite.

    Parameters
    ----------
    records : list of RunRecord
    metric : str
        The ranking metric, one of :func:`eval.evaluate.ranking_metrics` (lower is better).
    reference : str, optional
        Label of the reference method for the probability of improvement.
    reps, seed : int
        Bootstrap replicates and seed.
    suites : mapping of str to str, optional
        Task -> suite (default: one suite).

    Raises
    ------
    ConfigError
        Unknown or higher-is-better ranking metric, unknown reference method.
    """

    def __init__(self, records: Sequence[RunRecord], metric: str, reference: str | None = None,
                 reps: int = DEFAULT_REPS, seed: int = 0, suites: Mapping[str, str] | None = None):
        _check_ranking_metric(metric)
        self.records, self.metric, self.reps, self.seed = list(records), metric, reps, seed
        self.cells = cells(self.records, metric)
        self.tasks = sorted({t for _, t in self.cells})
        self.labels = sorted({m for m, _ in self.cells})
        if reference is not None and reference not in self.labels:
            raise ConfigError(f"reference method {reference!r} has no runs; methods: {self.labels}")
        self.reference = reference or ("kkt-relaxed" if "kkt-relaxed" in self.labels else self.labels[0])
        self.per_task = {t: self._rank([(m, [c]) for (m, tt), c in self.cells.items() if tt == t]) for t in self.tasks}
        scored = [t for t in self.tasks if any(self._scores(m, t) is not None for m in self.labels)]
        by_suite: dict[str, list[str]] = {}
        for t in scored:
            by_suite.setdefault((suites or {}).get(t, ""), []).append(t)
        self.aggregates = [self._aggregate("all tasks", scored)]
        if len(by_suite) > 1:
            self.aggregates += [self._aggregate(name, tasks) for name, tasks in sorted(by_suite.items())]

    def _scores(self, label: str, task: str):
        cell = self.cells.get((label, task))
        return None if cell is None else cell.scores

    def _aggregate(self, name: str, tasks: list[str]) -> Aggregate:
        covered = {m: [t for t in tasks if self._scores(m, t) is not None] for m in self.labels}
        full = [m for m in self.labels if tasks and len(covered[m]) == len(tasks)]
        partial = {m: ts for m, ts in covered.items() if ts and m not in full}
        normalised = {m: [] for m in full}
        for t in tasks:    # (rliable) per-task normalisation before aggregating: ranks among the full methods
            for m, ranks in zip(full, normalised_ranks([self._scores(m, t) for m in full])):
                normalised[m].append(ranks)
        rows = []
        for m in full:
            est, low, high = bootstrap_ci(normalised[m], reps=self.reps, seed=self.seed)
            rows.append(_Row(m, est, low, high, [self.cells[(m, t)] for t in tasks]))
        rows.sort(key=lambda r: (r.estimate, r.high, r.label))
        reference = self.reference if covered.get(self.reference) else None
        improvement = {}
        if reference is not None:
            for m in [*full, *partial]:
                common = [t for t in covered[m] if t in covered[reference]]
                if m != reference and common:
                    improvement[m] = probability_of_improvement(
                        [self._scores(m, t) for t in common], [self._scores(reference, t) for t in common],
                        reps=self.reps, seed=self.seed)
        return Aggregate(name, tasks, rows, improvement, partial, reference)

    def _rank(self, groups: list[tuple[str, list[Cell]]]) -> list[_Row]:
        rows = []
        for label, group in groups:
            strata = [c.scores for c in group if c.scores is not None]
            if not strata:
                continue
            est, low, high = bootstrap_ci(strata, reps=self.reps, seed=self.seed)
            rows.append(_Row(label, est, low, high, group))
        return sorted(rows, key=lambda r: (r.estimate, r.high, r.label))


# ---------------------------------------------------------------------- sections
def _sweeps(cells_: Sequence[Cell]) -> str:
    ids = sorted({i for c in cells_ for i in c.sweeps})
    return ", ".join(f"S{i}" for i in ids)


def _median(values: list[float]) -> float | None:
    return float(np.median(values)) if values else None


def _fit_seconds(cells_: Sequence[Cell]) -> Num:
    return Num(_median([r.fit_seconds for c in cells_ for r in c.records if r.fit_seconds is not None]))


def _ok_runs(cells_: Sequence[Cell]) -> Num:
    runs = [r for c in cells_ for r in c.records]
    ok = sum(r.ok for r in runs)
    return Num(ok / len(runs) if runs else 0.0, f"{ok}/{len(runs)}")


def _improvement_cells(agg: Aggregate, label: str) -> list[str | Num]:
    if label == agg.reference:
        return ["reference", ""]
    poi = agg.improvement.get(label)
    return ["–", ""] if poi is None else [Num(-poi[0], num(poi[0], 2)), interval(poi[1], poi[2])]


def _aggregate_section(page: Page, agg: Aggregate, board: Leaderboard, what: str, level: int) -> None:
    n = len(agg.tasks)
    ref = agg.reference or board.reference
    if agg.rows:
        page.table(["rank", "method", "IQM normalised rank", "95% CI", f"P(better than {ref})", "95% CI of P",
                    "ok runs", "median fit [s]", "sweeps"],
                   [[str(i), row.label, Num(row.estimate, num(row.estimate, 2)), interval(row.low, row.high),
                     *_improvement_cells(agg, row.label), _ok_runs(row.cells), _fit_seconds(row.cells),
                     _sweeps(row.cells)] for i, row in enumerate(agg.rows, 1)], text_cols=2)
    else:
        page.para(f"No method has a {what} score on all {n} tasks of this set; see the methods below and the "
                  "per-task rankings.")
    if agg.partial:
        page.heading(level, f"Partial coverage ({agg.name})")
        page.para(f"These methods ran on fewer than the {n} tasks, so they are not ranked above (their normalised "
                  f"ranks would come from other tasks). P(better than {ref}) is over the tasks they share with it.")
        rows = []
        for label, tasks in sorted(agg.partial.items()):
            cells_ = [board.cells[(label, t)] for t in tasks]
            rows.append([label, f"{len(tasks)}/{n}: {', '.join(tasks)}", *_improvement_cells(agg, label),
                         _ok_runs(cells_), _fit_seconds(cells_), _sweeps(cells_)])
        page.table(["method", "tasks with a score", f"P(better than {ref})", "95% CI", "ok runs", "median fit [s]",
                    "sweeps"], rows, text_cols=2)


def _aggregate_figures(page: Page, agg: Aggregate, board: Leaderboard, what: str) -> None:
    rows = agg.rows
    if not rows:
        return
    where = f"{len(agg.tasks)} tasks" if agg.name == "all tasks" else f"{agg.name}, {len(agg.tasks)} tasks"
    page.figure(plots.interval_plot([r.label for r in rows], [r.estimate for r in rows], [r.low for r in rows],
                                    [r.high for r in rows], f"IQM normalised rank on {what} ({where}; 95% CI)",
                                    "IQM of the runs' normalised ranks per task (0: best run, 1: worst)"),
                f"IQM normalised rank ({where})")
    poi = [(label, agg.improvement[label]) for label in [r.label for r in rows] if label in agg.improvement]
    if poi:
        page.figure(plots.improvement_plot([label for label, _ in poi], *zip(*[p for _, p in poi]),
                                           reference=agg.reference, what=what,
                                           title=f"Probability of improvement over {agg.reference} ({where}; 95% CI)"),
                    f"probability of improvement over {agg.reference} ({where})")
    timed = [(r.label, _fit_seconds(r.cells).value, r.estimate) for r in rows]
    timed = [t for t in timed if math.isfinite(t[1]) and t[1] > 0 and math.isfinite(t[2])]
    if timed:
        page.figure(plots.cost_plot([t[0] for t in timed], [t[1] for t in timed], [t[2] for t in timed],
                                    f"IQM normalised rank on {what}", f"Accuracy vs fit time ({where})"),
                    f"accuracy vs fit time ({where})")


def _task_section(page: Page, board: Leaderboard, task: str, definition: dict, what: str, index: int) -> None:
    page.heading(3, task, f"task-{index}")
    if definition:
        page.para(f"{definition.get('description', '')} — env {definition.get('env_id')} "
                  f"{json.dumps(definition.get('env_kwargs'))}, {definition.get('n_demos')} demonstration(s), "
                  f"sigma_u = {definition.get('sigma_u')}, sigma_x0 = {definition.get('sigma_x0')}, "
                  f"{definition.get('demonstrator', 'exact')} demonstrator, "
                  f"{definition.get('heldout')} held-out states (seed {definition.get('heldout_seed')}), "
                  f"data: {definition.get('data_kind', 'demonstrations')}, version {definition.get('version')}.")
    task_metrics = [m for m in definition.get("metrics", [board.metric]) if m != board.metric]
    ranked = board.per_task[task]
    runs = [r for row in ranked for r in row.cells[0].records]
    used = [k for k in data_keys(runs) if any(r.data_used.get(k) for r in runs)]   # all-zero columns say nothing
    rows = []
    for rank, row in enumerate(ranked, 1):
        cell = row.cells[0]
        others = []
        for m in task_metrics:  # medians with failures as inf, like the ranking metric
            values = scores(cell.records, m)
            others.append("n/a" if values is None else Num(median_iqr(values)[0]))
        failures = Counter(r.status for r in cell.records if not r.ok)
        data = [Num(_median([r.data_used[k] for r in cell.records if k in r.data_used])) for k in used]
        rows.append([str(rank), row.label, Num(row.estimate), interval(row.low, row.high), *others, _ok_runs([cell]),
                     ", ".join(f"{n} {s}" for s, n in sorted(failures.items())) or "–", _fit_seconds([cell]),
                     *data, _sweeps([cell])])
    page.table(["rank", "method", f"IQM {what}", "95% CI", *(f"median {metric_label(m)}" for m in task_metrics), "ok runs", "failures", "median fit [s]",
                *(DATA_KEYS.get(k, k) for k in used), "sweeps"], rows, text_cols=2)
    missing = sorted({m for (m, t), c in board.cells.items() if t == task and c.scores is None})
    if missing:
        page.para(f"{what} does not apply to: {', '.join(missing)}.")
    if ranked:
        page.figure(plots.task_plot([r.label for r in ranked], [r.cells[0].scores for r in ranked],
                                    [r.estimate for r in ranked], task, what), f"runs on {task}")


def _ranking_groups(store: Store, tasks, definitions: Mapping[str, dict],
                    metric: str | None) -> list[tuple[str, list[str]]]:
    """(ranking metric, its tasks) pairs, the largest set first: ``metric`` for all tasks, else
    each task's primary metric (the first of its stored definition's metrics)."""
    fallback = metric or default_metric(store, tasks)
    groups: dict[str, list[str]] = {}
    for name, definition in sorted(definitions.items()):
        groups.setdefault(metric or (definition.get("metrics") or [fallback])[0], []).append(name)
    for m in groups:
        _check_ranking_metric(m)
    return sorted(groups.items(), key=lambda group: -len(group[1])) or [(fallback, [])]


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
        Ranking metric of every task (default: each task's primary metric; tasks whose primary
        metrics differ are ranked and aggregated apart).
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
    selection = select(store, tasks=tasks, labels=labels, keys=keys, versions=versions)
    records = selection.records
    stored = store.task_definitions()
    definitions = {name: stored.get((name, version), {}) for name, version in selection.versions.items()}
    suites = {name: d["env_id"] for name, d in definitions.items() if d.get("env_id")}
    boards = [Leaderboard([r for r in records if r.task in group], m,
                          reference if any(r.label == reference for r in records if r.task in group) else None,
                          reps=reps, seed=seed, suites=suites)
              for m, group in _ranking_groups(store, tasks, definitions, metric)]
    if reference is not None and not any(reference in b.labels for b in boards):
        raise ConfigError(f"reference method {reference!r} has no runs; methods: "
                          f"{sorted({r.label for r in records})}")
    out = pathlib.Path(out)
    fig_dir = out / "figures"
    fig_dir.mkdir(parents=True, exist_ok=True)
    for old in fig_dir.glob("figure-*.png"):
        old.unlink()
    page = Page(fig_dir)
    here = provenance()
    ranking = "; ".join(f"{metric_label(b.metric)} ({b.metric})" + (f" on {', '.join(b.tasks)}" if len(boards) > 1
                                                                     else "") for b in boards)
    methods_ = {label for b in boards for label in b.labels}

    page.heading(1, title)
    page.para(f"Ranking metric{'s' if len(boards) > 1 else ''} (each task by its primary one): {ranking}; lower is "
              f"better. {len(records)} runs of {len(methods_)} methods on {len(selection.versions)} tasks from "
              f"{store.path.name}. "
              f"IQM = interquartile mean over runs; 95% CI = stratified-bootstrap confidence interval "
              f"({reps} replicates, seed {seed}); failed runs score inf (worst). Generated {here['date']} by "
              f"ioc-bench {here['package_version']} (git {here['git_revision']}). Numbers of one version per "
              f"task, never pooled across versions: {selection.note()}. Click a column header to sort a table; "
              "type into the box above it to filter its rows.", cls="meta")
    for note in notes:
        page.para(note)

    page.heading(2, "Aggregate across tasks", "aggregate")
    page.para("Raw scores of different tasks live on different scales, so they are normalised per task before "
              "aggregating (as rliable does): every run of the ranked methods gets its normalised rank among all "
              "their runs on its task — the fraction of the other runs that score better, ties counting one half "
              "(0: best run, 1: worst; failed runs tie for last). A method is ranked by the IQM of its normalised "
              "ranks over all runs of the task set, with a bootstrap that resamples runs within each task. Only "
              "methods with a score on every task of the set are ranked; the others are listed apart. "
              "P(better than the reference) is the Mann-Whitney probability that a run beats a reference run on "
              "the same task, averaged over tasks (raw scores). Tasks whose primary metrics differ are "
              "aggregated apart.", cls="meta")
    top = 3 if len(boards) > 1 else 2       # one heading level more where several ranking metrics have sets
    for g, board in enumerate(boards):
        what = metric_label(board.metric)
        if len(boards) > 1:
            page.heading(3, f"Ranked by {what} ({len(board.tasks)} tasks)", f"metric-{g}")
        for i, agg in enumerate(board.aggregates):
            if i:
                page.heading(top + 1, f"Suite {agg.name} ({len(agg.tasks)} tasks)", f"suite-{g}-{i}")
            else:
                page.para(f"All {len(agg.tasks)} tasks: {', '.join(agg.tasks)}.")
            _aggregate_section(page, agg, board, what, top + 2 if i else top + 1)
            if not i:   # the plots of the whole set (a suite's tables hold its numbers)
                _aggregate_figures(page, agg, board, what)
        if not board.tasks or not any(a.rows or a.partial for a in board.aggregates):
            page.para(f"{what} applies to none of the methods.")

    page.heading(2, "Per task", "tasks")
    index = 0
    for board in boards:
        for task in board.tasks:
            _task_section(page, board, task, definitions.get(task, {}), metric_label(board.metric), index)
            index += 1

    budget_curves.add_section(page, records)   # compute-to-error curves, where the store has budget series

    failures = [r for r in records if not r.ok]
    page.heading(2, "Failed runs", "failures")
    if failures:
        page.para(f"{len(failures)} of {len(records)} runs failed" + (
            f"; the first {MAX_FAILURES_LISTED} are listed" if len(failures) > MAX_FAILURES_LISTED else "") + ".")
        page.table(["task", "method", "seed", "status", "sweep", "error (last line)"],
                   [[r.task, r.label, Num(r.seed, str(r.seed)), r.status, f"S{r.sweep_id}",
                     (r.error.strip().splitlines() or [""])[-1][:300]] for r in failures[:MAX_FAILURES_LISTED]],
                   text_cols=2, wrap_last=True)
    else:
        page.para("None.")

    page.heading(2, "Provenance", "provenance")
    page.para("Every number above aggregates stored runs; the sweeps column of each row names the sweep "
              "invocations that computed them.")
    used = {r.sweep_id for r in records}
    sweeps = [s for s in store.sweeps() if s["id"] in used]
    page.table(["sweep", "source", "runs", "package", "git revision", "machine", "python", "date", "command"],
               [[f"S{s['id']}", s["source"], Num(sum(r.sweep_id == s["id"] for r in records)),
                 s["provenance"].get("package_version", ""), s["provenance"].get("git_revision", ""),
                 s["provenance"].get("machine", ""), s["provenance"].get("python", ""),
                 s["provenance"].get("date", ""), s["provenance"].get("command", "")] for s in sweeps],
               text_cols=2, wrap_last=True)
    for s in sweeps:
        if s["text"]:
            page.pre(f"S{s['id']} sweep file {s['source']}", s["text"])

    html_path, md_path = out / "report.html", out / "report.md"
    html_path.write_text(page.render_html(title), encoding="utf-8")
    md_path.write_text("\n".join(page.md), encoding="utf-8")
    return html_path, md_path
