"""Comparison tables (Markdown, CSV, LaTeX) and the HTML/Markdown leaderboard."""

import csv
import html.parser
import io
import math

import numpy as np
import pytest

from eval.evaluate import higher_is_better, known_metrics, ranking_metrics
from eval.report import build
from eval.report_page import SCRIPT
from eval.store import RunRecord, Store
from eval.tables import latex_escape, render, scores
from eval.tasks import Task
from ioc_envs import ConfigError, DataError

EVIL = "<script>alert(1)</script> $x"  # markup, and mathtext for matplotlib


def _store(path) -> Store:
    """Three methods on two tasks; 'bad' fails half its runs, 'policy' has no parameter error."""
    store = Store(path)
    sweep = store.begin_sweep("sweeps/x.yaml", f"name: x  # {EVIL}\n", {"git_revision": "abc", "date": "today"})
    rng = np.random.default_rng(0)
    for task, offset in (("task-a", 0.0), ("task_b", 1.0)):
        for seed in range(4):
            for label, scale, status in (("good", 0.1, "optimal"), (EVIL, 1.0, "optimal"),
                                         ("bad", 0.5, "optimal" if seed % 2 else "infeasible"),
                                         ("policy", 0.3, "optimal")):
                ok = status == "optimal"
                metrics = {"input_error": scale * (1 + offset) * (1 + rng.uniform()), "plan_failures": 0}
                if label != "policy":
                    metrics["param_error"] = scale
                store.add(RunRecord(key=f"{task}-{label}-{seed}", task=task, task_version=1, method=label,
                                    label=label, config={}, seed=seed, status=status,
                                    error="" if ok else "solver: infeasible", metrics=metrics if ok else {},
                                    data_used={"demonstrations": 1, "transitions": 11, "env_steps": 0},
                                    fit_seconds=0.001 * scale, sweep_id=sweep))
    return store


def test_markdown_table(tmp_path):
    with _store(tmp_path / "s.sqlite") as store:
        text = render(store)
    lines = text.splitlines()
    assert "median [IQR]" in lines[0] and lines[2].startswith("| method | task-a | task_b | fit time")
    rows = {line.split(" | ")[0][2:]: line for line in lines[4:]}
    assert set(rows) == {"bad", "good", "policy", "&lt;script&gt;alert(1)&lt;/script&gt; $x"}
    assert "inf" in rows["bad"] and "4/8" in rows["bad"] and "8/8" in rows["good"]
    with _store(tmp_path / "t.sqlite") as store:
        policy = next(line for line in render(store, metric="param_error").splitlines() if line.startswith("| policy"))
        assert "n/a" in policy
        assert "±" in render(store, stat="mean", tasks=["task-a"])
        with pytest.raises(ConfigError, match="unknown metric"):
            render(store, metric="accuracy")
        with pytest.raises(DataError, match="no runs"):
            render(store, tasks=["nope"])


def test_csv_and_latex(tmp_path):
    with _store(tmp_path / "s.sqlite") as store:
        rows = list(csv.DictReader(io.StringIO(render(store, fmt_name="csv"))))
        latex = render(store, fmt_name="latex")
    assert len(rows) == 8
    bad_a = next(r for r in rows if r["method"] == "bad" and r["task"] == "task-a")
    assert bad_a["runs"] == "4" and bad_a["ok"] == "2" and float(bad_a["q75"]) == math.inf
    good_a = next(r for r in rows if r["method"] == "good" and r["task"] == "task-a")
    with Store(tmp_path / "s.sqlite") as store:
        stored = [r.metrics["input_error"] for r in store.records(tasks=["task-a"], labels=["good"])]
    assert len(stored) == 4 and float(good_a["median"]) == pytest.approx(np.median(stored))
    assert float(good_a["q25"]) == pytest.approx(np.percentile(stored, 25))
    assert r"\begin{tabular}" in latex and r"task\_b" in latex and r"\textless{}script\textgreater{}" in latex
    assert "$\\infty$" in latex
    assert latex_escape(r"a_b & 50% #1 $x$ {y} ~ ^ \ ") == (
        r"a\_b \& 50\% \#1 \$x\$ \{y\} \textasciitilde{} \textasciicircum{} \textbackslash{} ")


class _Collector(html.parser.HTMLParser):
    VOID = {"meta", "img", "br", "hr", "link", "input"}

    def __init__(self):
        super().__init__()
        self.stack, self.text, self.tags, self.srcs, self.errors = [], [], [], [], []

    def handle_starttag(self, tag, attrs):
        self.tags.append(tag)
        self.srcs += [v for k, v in attrs if k in ("src", "href")]
        if tag not in self.VOID:
            self.stack.append(tag)

    def handle_endtag(self, tag):
        if not self.stack or self.stack.pop() != tag:
            self.errors.append(tag)

    def handle_data(self, data):
        self.text.append(data)


def test_html_report_parses_escapes_and_is_self_contained(tmp_path):
    with _store(tmp_path / "s.sqlite") as store:
        html_path, md_path = build(store, tmp_path / "report", reps=300)
    page = html_path.read_text()
    parser = _Collector()
    parser.feed(page)
    parser.close()
    assert not parser.errors and not parser.stack  # every element closed in order
    assert parser.tags.count("script") == 1 and page.count("<script>") == 1   # the page's own, only
    assert f"<script>{SCRIPT}</script>" in page and "&lt;script&gt;alert(1)&lt;/script&gt;" in page
    text = "".join(parser.text).replace(SCRIPT, "")
    for name in ("good", "bad", "policy", EVIL, "task-a", "task_b"):
        assert name in text
    assert parser.srcs and all(s.startswith("data:image/png;base64,") for s in parser.srcs)
    assert "http://" not in page and "https://" not in page
    assert "Provenance" in text and "abc" in text and "2 infeasible" in text
    md = md_path.read_text()
    outside_code = "".join(md.split("```")[::2])  # fenced sweep files are shown verbatim, never rendered
    assert "## Aggregate across tasks" in md and "&lt;script&gt;" in md and "<script>" not in outside_code
    assert len(list((tmp_path / "report" / "figures").glob("*.png"))) >= 4


def _first_table(md: str) -> list[str]:
    """The lines of the first Markdown table in ``md`` (header, rule, rows)."""
    lines = md.splitlines()
    start = next(i for i, line in enumerate(lines) if line.startswith("| "))
    end = next((i for i in range(start, len(lines)) if not lines[i].startswith("|")), len(lines))
    return lines[start:end]


def test_report_ranks_by_iqm(tmp_path):
    with _store(tmp_path / "s.sqlite") as store:
        build(store, tmp_path / "r", reps=200, reference="good")
        with pytest.raises(ConfigError, match="reference"):
            build(store, tmp_path / "r", reference="nobody")
    md = (tmp_path / "r" / "report.md").read_text()
    aggregate = _first_table(md.split("## Aggregate across tasks")[1])[2:]
    order = [row.split(" | ")[1] for row in aggregate]
    assert order[0] == "good" and order[-1] == "bad"  # half its runs failed: IQM takes inf into account
    assert "reference" in aggregate[0]
    with _store(tmp_path / "s.sqlite") as store:
        _, md_path = build(store, tmp_path / "p", reps=100, metric="param_error")
    assert "does not apply to: policy" in md_path.read_text()


# ---------------------------------------------------------------------- higher-is-better metrics
def _precision_store(path) -> Store:
    """Constraint precision on one task: 'sharp' 1, 'loose' 0.5, 'broken' 1 but fails every other run."""
    store = Store(path)
    store.register_tasks([Task(name="t-pr", env_id="ioc_envs/LQR-v0",
                               metrics=("input_error", "constraint_precision", "constraint_recall"))])
    sweep = store.begin_sweep("sweeps/pr.yaml", "name: pr\n", {"git_revision": "abc", "date": "today"})
    for seed in range(4):
        for label, precision, ok in (("sharp", 1.0, True), ("loose", 0.5, True), ("broken", 1.0, seed % 2 == 1)):
            metrics = {"input_error": 0.1 * (2 - precision), "constraint_precision": precision,
                       "constraint_recall": 1.0, "plan_failures": 0}
            store.add(RunRecord(key=f"pr-{label}-{seed}", task="t-pr", task_version=1, method=label, label=label,
                                config={}, seed=seed, status="optimal" if ok else "failed",
                                error="" if ok else "gave up", metrics=metrics if ok else {},
                                data_used={"demonstrations": 2}, fit_seconds=0.01, sweep_id=sweep))
    return store


def test_failed_runs_score_minus_inf_on_higher_is_better_metrics(tmp_path):
    assert higher_is_better("constraint_precision") and higher_is_better("constraint_recall")
    assert not higher_is_better("input_error") and not higher_is_better("plan_failures")
    assert {"constraint_precision", "constraint_recall"} <= set(known_metrics())
    assert not {"constraint_precision", "constraint_recall"} & set(ranking_metrics())
    with _precision_store(tmp_path / "s.sqlite") as store:
        broken = [r for r in store.records() if r.label == "broken"]
        assert sorted(scores(broken, "constraint_precision").tolist()) == [-math.inf, -math.inf, 1.0, 1.0]
        assert sorted(scores(broken, "input_error").tolist()) == [0.1, 0.1, math.inf, math.inf]
        text = render(store, metric="constraint_precision")
        latex = render(store, metric="constraint_precision", fmt_name="latex")
    rows = {line.split(" | ")[0][2:]: line for line in text.splitlines()[4:]}
    assert "higher is better, failed runs count as -inf" in text.splitlines()[0]
    assert "| 1 [1, 1] |" in rows["sharp"] and "| 0.5 [0.5, 0.5] |" in rows["loose"]
    assert "-inf [-inf, 1]" in rows["broken"] and "$-\\infty$" in latex


def test_report_does_not_rank_by_higher_is_better_metrics_but_shows_them(tmp_path):
    with _precision_store(tmp_path / "s.sqlite") as store:
        with pytest.raises(ConfigError, match="cannot rank by 'constraint_precision'"):
            build(store, tmp_path / "r", metric="constraint_precision", reps=50)
        _, md_path = build(store, tmp_path / "r", reps=50)
    table = _first_table(md_path.read_text().split("### t-pr")[1])
    header = table[0].split(" | ")
    column = header.index("median P1-11 constraint precision")
    rows = {row.split(" | ")[1]: row.split(" | ") for row in table[2:]}
    assert [row.split(" | ")[1] for row in table[2:]] == ["sharp", "loose", "broken"]   # by input error
    assert rows["sharp"][column] == "1" and rows["loose"][column] == "0.5" and rows["broken"][column] == "-inf"


# ---------------------------------------------------------------------- comparable aggregates
def _coverage_store(path) -> Store:
    """Suite A (tasks a1, a2 on one env) and suite B (b1 on another); 'narrow' runs on b1 only and
    beats everyone there; raw scores of a2 are 1e6 times those of a1 (a pooled IQM would be a2's)."""
    store = Store(path)
    store.register_tasks([Task(name="a1", env_id="ioc_envs/ConstrainedLQ-v0"),
                          Task(name="a2", env_id="ioc_envs/ConstrainedLQ-v0"), Task(name="b1", env_id="ioc_envs/LQR-v0")])
    sweep = store.begin_sweep("sweeps/c.yaml", "name: c\n", {"git_revision": "abc", "date": "today"})
    rng = np.random.default_rng(2)
    for task, scale, size in (("a1", 1e-6, 1), ("a2", 1.0, 5), ("b1", 1e-3, 2)):
        for label, level in (("first", 1.0), ("second", 2.0), ("third", 3.0), ("narrow", 0.1)):
            if label == "narrow" and task != "b1":
                continue
            for seed in range(6):
                store.add(RunRecord(key=f"{task}-{label}-{seed}", task=task, task_version=1, method=label,
                                    label=label, config={}, seed=seed, status="optimal", error="",
                                    metrics={"input_error": scale * level * (1 + 0.5 * rng.uniform()),
                                             "plan_failures": 0},
                                    data_used={"demonstrations": size, "transitions": 10 * size},
                                    fit_seconds=0.01, sweep_id=sweep))
    return store


def test_aggregates_rank_only_full_coverage_on_per_task_normalised_scores(tmp_path):
    from eval.report import Leaderboard
    from eval.stats import iqm

    with _coverage_store(tmp_path / "s.sqlite") as store:
        records = store.records()
        suites = {name: d["env_id"] for (name, _), d in store.task_definitions().items()}
        board = Leaderboard(records, "input_error", reference="first", reps=200, suites=suites)
        _, md_path = build(store, tmp_path / "r", reps=200, reference="first")
    whole, *per_suite = board.aggregates
    assert whole.tasks == ["a1", "a2", "b1"] and [r.label for r in whole.rows] == ["first", "second", "third"]
    assert whole.partial == {"narrow": ["b1"]} and whole.improvement["narrow"][0] == 1.0   # its own task only
    # independent reference: per task, a run's share of the other full-coverage runs that are better
    for row in whole.rows:
        normalised = []
        for task in whole.tasks:
            pool = [r.metrics["input_error"] for r in records if r.task == task and r.label != "narrow"]
            mine = [r.metrics["input_error"] for r in records if r.task == task and r.label == row.label]
            normalised += [sum(p < v for p in pool) / (len(pool) - 1) for v in mine]   # no ties here
        assert row.estimate == pytest.approx(iqm(np.array(normalised)))
    assert [(a.name, a.tasks) for a in per_suite] == [("ioc_envs/ConstrainedLQ-v0", ["a1", "a2"]),
                                                      ("ioc_envs/LQR-v0", ["b1"])]
    assert [r.label for r in per_suite[1].rows] == ["narrow", "first", "second", "third"] and not per_suite[1].partial
    md = md_path.read_text()
    ranked = _first_table(md.split("## Aggregate across tasks")[1])
    assert [line.split(" | ")[1] for line in ranked[2:]] == ["first", "second", "third"]
    partial = _first_table(md.split("#### Partial coverage")[0].split("### Partial coverage (all tasks)")[1])
    assert partial[2].startswith("| narrow | 1/3: b1 | 1 |")


def test_data_used_is_never_pooled_across_tasks_of_different_sizes(tmp_path):
    with _coverage_store(tmp_path / "s.sqlite") as store:
        text = render(store)
        one = render(store, tasks=["a2"])
    header = next(line for line in text.splitlines() if line.startswith("| method"))
    columns = header.split(" | ")
    first = next(line for line in text.splitlines() if line.startswith("| first")).split(" | ")
    narrow = next(line for line in text.splitlines() if line.startswith("| narrow")).split(" | ")
    assert first[columns.index("demos")] == "1–5" and first[columns.index("transitions")] == "10–50"
    assert narrow[columns.index("demos")] == "2"             # one task: its median
    assert "| 5 | 50 |" in next(line for line in one.splitlines() if line.startswith("| first"))


def test_scatter_labels_do_not_overlap():
    from eval.report_plots import _axes, place_labels

    fig, ax = _axes(4.6, 7.2)
    ax.set_xscale("log")
    xs = [0.08, 0.085, 0.09, 0.1, 0.1, 0.11, 1.0]          # crowded like kkt-ml, kkt-ml-x0, riccati-*
    ys = [0.16, 0.17, 0.165, 0.4, 0.41, 0.405, 0.5]
    names = ["kkt-ml", "kkt-ml-x0", "kkt-relaxed", "riccati-convex", "riccati-ml", "shortest-path", "bc"]
    ax.scatter(xs, ys)
    ax.set_xlim(0.04, 8)
    ax.set_ylim(0, 1)
    texts = place_labels(ax, xs, ys, names)
    from matplotlib.text import Text

    fig.canvas.draw()                                        # lays the annotations out at their offsets
    renderer = fig.canvas.get_renderer()
    boxes = [Text.get_window_extent(t, renderer) for t in texts]     # the text, not its leader line
    assert sorted(t.get_text() for t in texts) == sorted(names)
    for i, a in enumerate(boxes):
        for b in boxes[i + 1:]:
            assert a.x1 <= b.x0 or b.x1 <= a.x0 or a.y1 <= b.y0 or b.y1 <= a.y0, (a, b)
