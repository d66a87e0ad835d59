"""The ``ioc-bench`` command.

Subcommands::

    ioc-bench envs [--json]                     built-in environments
    ioc-bench methods [--json]                  registered estimators
    ioc-bench tasks [--json]                    registered benchmark tasks
    ioc-bench sweep CONFIG.yaml --store FILE    run a sweep (resumes; only missing runs computed)
    ioc-bench table --store FILE                comparison table (Markdown, CSV or LaTeX)
    ioc-bench report --store FILE --out DIR     leaderboard (self-contained HTML + Markdown)
    ioc-bench reproduce NAME                    regenerate a figure/table of the thesis
    ioc-bench quick                             all tasks x all estimators, table + report, minutes

Every subcommand has ``--help``.
"""

from __future__ import annotations

import argparse
import json
import pathlib
import sys
from collections.abc import Sequence

import eval.tasks as task_registry
import ioc_envs
import methods
from eval import reproduce
from eval.evaluate import known_metrics, ranking_metrics
from eval.runner import run_sweep
from eval.store import Store
from eval.sweep_config import load_sweep
from eval.tables import FORMATS, STATS, render, splice
from ioc_envs import IOCError

__all__ = ["main", "build_parser"]


def _print_table(columns: Sequence[str], rows: Sequence[dict]) -> None:
    cells = [[str(r.get(c, "")) for c in columns] for r in rows]
    widths = [max([len(c)] + [len(row[i]) for row in cells]) for i, c in enumerate(columns)]
    print("| " + " | ".join(c.ljust(w) for c, w in zip(columns, widths)) + " |")
    print("|" + "|".join("-" * (w + 2) for w in widths) + "|")
    for row in cells:
        print("| " + " | ".join(v.ljust(w) for v, w in zip(row, widths)) + " |")


def _emit(args, rows: list[dict], columns: Sequence[str]) -> int:
    if args.json:
        print(json.dumps(rows, indent=2))
    else:
        _print_table(columns, rows)
    return 0


def _cmd_envs(args) -> int:
    rows = []
    for env_id in ioc_envs.env_ids():
        spec = ioc_envs.spec(env_id)
        rows.append({"id": env_id, "n_x": spec.n_x, "n_u": spec.n_u, "horizon": spec.horizon,
                     "params": list(spec.param_names), "properties": sorted(spec.properties),
                     "description": spec.description})
    return _emit(args, rows, ["id", "n_x", "n_u", "horizon", "description"])


def _cmd_methods(args) -> int:
    rows = []
    for name in methods.names():
        try:
            cls = methods.get(name)
        except (ImportError, IOCError) as exc:  # a broken plugin is listed, not fatal
            rows.append({"name": name, "data": "", "requires": [], "interactive": False,
                         "summary": f"unavailable: {exc}"})
            continue
        doc = (cls.__doc__ or "").strip().splitlines()
        rows.append({"name": name, "data": cls.data_kind, "requires": sorted(cls.requires),
                     "interactive": bool(cls.interactive), "summary": doc[0] if doc else ""})
    return _emit(args, rows, ["name", "data", "summary"])


def _cmd_tasks(args) -> int:
    rows = [{**t.definition(), "demonstrator": t.demonstrator} for t in task_registry.all_tasks()]
    if not args.json:
        for row in rows:
            row["env_kwargs"] = json.dumps(row["env_kwargs"])
            row["noise"] = f"{row['sigma_u']:g}/{row['sigma_x0']:g}"
    return _emit(args, rows, ["name", "version", "env_id", "env_kwargs", "data_kind", "n_demos", "noise",
                              "demonstrator", "heldout", "description"])


def _cmd_sweep(args) -> int:
    sweep = load_sweep(args.config)
    summary = run_sweep(sweep, args.store, backend=args.backend, workers=args.workers, address=args.address,
                        progress=not args.no_progress, retry_failed=args.retry_failed, time_limit=args.time_limit)
    for task, label, reason in summary.skipped:
        print(f"skipped {label} on {task}: {reason}", file=sys.stderr)
    print(summary)
    return 0


def _cmd_table(args) -> int:
    with Store(args.store, create=False) as store:
        text = render(store, tasks=args.task, labels=args.method, metric=args.metric, stat=args.stat,
                      fmt_name=args.format, versions=dict(args.task_version or ()))
    if args.into:
        splice(args.into, args.block, text)
        print(f"updated the {args.block!r} block of {args.into}")
    elif args.out:
        pathlib.Path(args.out).write_text(text)
    else:
        print(text, end="")
    return 0


def _cmd_report(args) -> int:
    from eval.report import build  # matplotlib loads only for the commands that plot

    with Store(args.store, create=False) as store:
        html_path, md_path = build(store, args.out, metric=args.metric, reference=args.reference,
                                   tasks=args.task, labels=args.method, reps=args.reps,
                                   versions=dict(args.task_version or ()))
    print(f"wrote {html_path} and {md_path}")
    return 0


def _cmd_reproduce(args) -> int:
    recipe = reproduce.get(args.name)
    out = pathlib.Path(args.out or f"reports/{args.name}")
    store = pathlib.Path(args.store or f"results/{args.name}.sqlite")
    out.mkdir(parents=True, exist_ok=True)
    for path in recipe(out, trials=args.trials, store=store, workers=args.workers):
        print(f"wrote {path}")
    return 0


def _cmd_quick(args) -> int:
    from eval.quick import quick  # matplotlib loads only for the commands that plot

    result = quick(args.store, args.out, workers=args.workers, seeds=args.seeds,
                   max_run_seconds=args.max_run_seconds, budget=args.budget, progress=not args.no_progress)
    if not result.included:
        return 1
    print()
    print(result.table)
    print(f"leaderboard: {result.html} (Markdown: {result.md}); {result.seconds:.0f} s in total")
    return 0


def _positive_int(text: str) -> int:
    value = int(text)
    if value < 1:
        raise argparse.ArgumentTypeError(f"expected a positive integer, got {text}")
    return value


def _positive_float(text: str) -> float:
    value = float(text)
    if not value > 0:
        raise argparse.ArgumentTypeError(f"expected a positive number, got {text}")
    return value


def _task_version(text: str) -> tuple[str, int]:
    name, sep, version = text.rpartition("=")
    if not sep or not name or not version.isdigit() or int(version) < 1:
        raise argparse.ArgumentTypeError(f"expected TASK=VERSION with a positive integer version, got {text!r}")
    return name, int(version)


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="ioc-bench", description="Benchmark suite for inverse "
                                     "optimal control and inverse reinforcement learning.")
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")

    def add(name: str, fn, help_text: str, description: str | None = None) -> argparse.ArgumentParser:
        p = sub.add_parser(name, help=help_text, description=description or help_text)
        p.set_defaults(fn=fn)
        return p

    for name, fn, help_text in (("envs", _cmd_envs, "list the built-in environments"),
                                ("methods", _cmd_methods, "list the registered estimators"),
                                ("tasks", _cmd_tasks, "list the registered benchmark tasks")):
        add(name, fn, help_text).add_argument("--json", action="store_true", help="machine-readable output")

    def progress(p):
        p.add_argument("--no-progress", action="store_true", help="no progress bar")

    def workers(p, default, help_text="worker processes (default: %(default)s)"):
        p.add_argument("--workers", type=_positive_int, default=default, help=help_text)

    metric_help = f"metric to show, one of {known_metrics()} (default: the task's primary metric)"
    rank_help = f"metric to rank by, one of {ranking_metrics()} (default: the task's primary metric)"
    filters = {"--task": "restrict to this task (repeatable)", "--method": "restrict to this method label (repeatable)"}

    def versions(p):
        p.add_argument("--task-version", action="append", type=_task_version, metavar="TASK=V",
                       help="show version V of TASK (repeatable; default: the latest stored version of every task, "
                            "versions are never pooled)")

    p = add("sweep", _cmd_sweep, "run a sweep of tasks x methods x seeds into a results store",
            "Run every (task, method, seed) of a sweep file that the store does not hold yet. "
            "Each finished run is written in its own transaction, so an interrupted sweep resumes "
            "where it stopped. Runs that fail, return a failed status or exceed the time limit are "
            "recorded with their status.")
    p.add_argument("config", help="sweep file (YAML)")
    p.add_argument("--store", required=True, help="SQLite results store (created if missing)")
    p.add_argument("--backend", choices=("local", "ray"), default="local", help="where runs execute (default: local)")
    workers(p, None, "local worker processes (default: 1) or Ray actors (default: the cluster's CPUs)")
    p.add_argument("--address", help="Ray cluster address (default: start a local one)")
    p.add_argument("--time-limit", type=_positive_float, help="per-run limit in seconds (overrides the file)")
    p.add_argument("--retry-failed", action="store_true", help="compute again stored runs with status "
                   "error, timeout or crashed")
    progress(p)

    p = add("table", _cmd_table, "print a methods x tasks comparison table of a results store")
    p.add_argument("--store", required=True, help="SQLite results store")
    for flag, text in filters.items():
        p.add_argument(flag, action="append", help=text)
    p.add_argument("--metric", help=metric_help)
    versions(p)
    p.add_argument("--stat", choices=STATS, default="median", help="median [IQR] or mean ± 95%% CI (default: median)")
    p.add_argument("--format", choices=FORMATS, default="md", help="output format (default: md)")
    p.add_argument("--out", help="write to this file instead of stdout")
    p.add_argument("--into", metavar="FILE", help="replace the block between '<!-- BLOCK:begin -->' and "
                   "'<!-- BLOCK:end -->' in FILE (e.g. README.md) with the table")
    p.add_argument("--block", default="comparison", help="block name for --into (default: %(default)s)")

    p = add("report", _cmd_report, "write the leaderboard (self-contained HTML + Markdown)",
            "Rank methods per task and across tasks by interquartile mean with 95%% stratified-bootstrap "
            "confidence intervals and the probability of improvement over a reference method, with plots "
            "and the provenance of every number.")
    p.add_argument("--store", required=True, help="SQLite results store")
    p.add_argument("--out", required=True, help="output directory (report.html, report.md, figures/)")
    for flag, text in filters.items():
        p.add_argument(flag, action="append", help=text)
    p.add_argument("--metric", help=rank_help)
    versions(p)
    p.add_argument("--reference", help="reference method label (default: kkt-relaxed if present)")
    p.add_argument("--reps", type=_positive_int, default=2000, help="bootstrap replicates (default: %(default)s)")

    p = add("reproduce", _cmd_reproduce, "regenerate a figure or table of the thesis",
            f"Run a reproduction recipe (available: {', '.join(reproduce.names()) or 'none yet'}); its runs go "
            "to a store, so an interrupted reproduction resumes.")
    p.add_argument("name", help="recipe name")
    p.add_argument("--trials", type=_positive_int, help="trials per configuration (default: the recipe's)")
    p.add_argument("--store", help="results store (default: results/NAME.sqlite)")
    p.add_argument("--out", help="output directory (default: reports/NAME)")
    workers(p, 2)

    p = add("quick", _cmd_quick, "small sweep of every task x every estimator, a table and a report",
            "Probe every registered estimator once, leave out those slower than --max-run-seconds or over "
            "the --budget, run the rest on every task they support, print the comparison table and write "
            "the leaderboard.")
    p.add_argument("--store", default="results/quick.sqlite", help="results store (default: %(default)s)")
    p.add_argument("--out", default="reports/quick", help="report directory (default: %(default)s)")
    workers(p, 2)
    p.add_argument("--seeds", type=_positive_int, default=10, help="seeds per task and method (default: %(default)s)")
    p.add_argument("--max-run-seconds", type=_positive_float, default=5.0,
                   help="leave out estimators whose probe run takes longer (default: %(default)s)")
    p.add_argument("--budget", type=_positive_float, default=100.0,
                   help="wall-time budget of the probes and the sweep in seconds (default: %(default)s)")
    progress(p)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``ioc-bench`` console script."""
    args = build_parser().parse_args(argv)
    try:
        return args.fn(args)
    except IOCError as exc:
        print(f"ioc-bench: error: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
