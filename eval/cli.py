"""The ``ioc-bench`` command.

Subcommands::

    ioc-bench envs [--json]                     built-in environments
    ioc-bench methods [--json]                  registered estimators
    ioc-bench tasks [--json]                    registered benchmark tasks
    ioc-bench sweep CONFIG.yaml --store FILE    run a sweep (resumes; only missing runs computed)
    ioc-bench table --store FILE                comparison table (Markdown, CSV or LaTeX)
    ioc-bench report --store FILE --out DIR     leaderboard (self-contained HTML + Markdown)
    ioc-bench reproduce NAME                    regenerate a figure/table of the thesis
    ioc-bench quick                             quick tasks x the cheap estimators, table + report

Every subcommand has ``--help``.
"""

from __future__ import annotations

import argparse
import json
import os
import re
import sys
from collections.abc import Sequence

from eval import reproduce
from eval.table_formats import FORMATS, STATS

# Everything else is imported by the command that needs it, so that ``--help`` and the
# listings start fast and never load torch (the deep baselines) or the solvers' stacks.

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


_CONSTRAINT_TAGS = frozenset({"box-constraints", "linear-constraints"})


def _cmd_envs(args) -> int:
    import ioc_envs

    rows = []
    for env_id in ioc_envs.env_ids():
        info = ioc_envs.env_info(env_id)  # the declared facts of the default spec: no env module, no spec built
        row = {"id": env_id, "n_x": info.n_x, "n_u": info.n_u, "horizon": info.horizon,
               "params": list(info.param_names), "description": info.description}
        if args.json:
            # the spec's constraint tags mean "its constraints, if any, are boxes / affine" (they pick the
            # forward solver); a spec that states no constraint (LQR-v0, and Pendulum-v0, whose torque bound
            # the estimators are to learn) is not listed as box-constrained
            tags = info.properties if info.constraints else info.properties - _CONSTRAINT_TAGS
            row["properties"] = sorted(tags)
            row["constraints"] = list(info.constraints)
        rows.append(row)
    return _emit(args, rows, ["id", "n_x", "n_u", "horizon", "description"])


_REST_ROLE = re.compile(r":(?:class|func|meth|mod|attr|math|data|obj):`~?([^`]*)`")
_REST_LITERAL = re.compile(r"``([^`]*)``")


def plain_text(text: str) -> str:
    """reST markup of a docstring line as plain text: ``x`` and :role:`~a.b.x` become x."""
    text = _REST_ROLE.sub(lambda m: m.group(1).rsplit(".", 1)[-1] if m.group(0).find("~") > 0 else m.group(1), text)
    return _REST_LITERAL.sub(r"\1", text)


def _cmd_methods(args) -> int:
    import methods
    from ioc_envs import IOCError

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
                     "interactive": bool(cls.interactive), "summary": plain_text(doc[0]) if doc else ""})
    return _emit(args, rows, ["name", "data", "summary"])


def _cmd_tasks(args) -> int:
    import eval.tasks as task_registry

    rows = [{**t.definition(), "demonstrator": t.demonstrator} for t in task_registry.all_tasks()]
    if not args.json:
        for row in rows:
            row["env_kwargs"] = json.dumps(row["env_kwargs"])
            row["noise"] = f"{row['sigma_u']:g}/{row['sigma_x0']:g}"
            row["data"] = row["data_kind"]
    return _emit(args, rows, ["name", "version", "env_id", "env_kwargs", "data", "n_demos", "noise",
                              "demonstrator", "heldout", "description"])


def _notify(message: str) -> None:
    print(f"ioc-bench: {message}", file=sys.stderr)


def _cmd_sweep(args) -> int:
    from eval.paths import store_file
    from eval.runner import run_sweep
    from eval.sweep_config import load_sweep

    sweep = load_sweep(args.config)
    summary = run_sweep(sweep, store_file(args.store, _notify), backend=args.backend, workers=args.workers, address=args.address,
                        progress=not args.no_progress, retry_failed=args.retry_failed, time_limit=args.time_limit)
    for task, label, reason in summary.skipped:
        print(f"skipped {label} on {task}: {reason}", file=sys.stderr)
    print(summary)
    return 0


def _cmd_table(args) -> int:
    from eval.paths import write_text
    from eval.store import Store
    from eval.tables import render, splice

    with Store(args.store, create=False) as store:
        text = render(store, tasks=args.task, labels=args.method, metric=args.metric, stat=args.stat,
                      fmt_name=args.format, versions=dict(args.task_version or ()))
    if args.into:
        splice(args.into, args.block, text)
        print(f"updated the {args.block!r} block of {args.into}")
    elif args.out:
        write_text(args.out, text, "table")
    else:
        print(text, end="")
    return 0


def _cmd_report(args) -> int:
    from eval.paths import output_dir
    from eval.report import build
    from eval.store import Store

    with Store(args.store, create=False) as store:
        out = output_dir(args.out, "report directory")
        html_path, md_path = build(store, out, metric=args.metric, reference=args.reference,
                                   tasks=args.task, labels=args.method, reps=args.reps,
                                   versions=dict(args.task_version or ()))
    print(f"wrote {html_path} and {md_path}")
    return 0


def _cmd_reproduce(args) -> int:
    from eval.paths import output_dir, store_file

    recipe = reproduce.get(args.name)
    out = output_dir(args.out or f"reports/{args.name}", "output directory")
    store = store_file(args.store or f"results/{args.name}.sqlite", _notify)
    for path in recipe(out, trials=args.trials, store=store, workers=args.workers):
        print(f"wrote {path}")
    return 0


def _cmd_quick(args) -> int:
    from eval.paths import output_dir, store_file
    from eval.quick import quick

    store = store_file(args.store, _notify)
    result = quick(store, output_dir(args.out, "report directory"), workers=args.workers, seeds=args.seeds,
                   classes=args.classes, time_limit=args.time_limit, progress=not args.no_progress)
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


def _names(text: str) -> tuple[str, ...]:
    names = tuple(n.strip() for n in text.split(",") if n.strip())
    if not names:
        raise argparse.ArgumentTypeError(f"expected comma-separated names, got {text!r}")
    return names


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

    # the metric names are checked when the command runs (an unknown one is refused with the list
    # of known ones), so that --help needs no import of the metric registry
    metric_help = "metric to show, e.g. input_error, param_error, regret (default: the task's primary metric)"
    rank_help = ("lower-is-better metric to rank by, e.g. input_error, regret (default: the task's primary "
                 "metric)")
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
            "Rank methods per task and across tasks by interquartile mean with 95% stratified-bootstrap "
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

    p = add("quick", _cmd_quick, "small sweep of every quick task x every cheap estimator, a table and a report",
            "Run every registered estimator of the given cost classes (declared per estimator, measured "
            "once; see eval.quick.COST_CLASSES) on every quick task it supports, print the comparison table "
            "and write the leaderboard. No timing probes: the same estimators run on every machine. A run "
            "over the time limit is recorded as a timeout and the rest goes on; the store keeps every run, "
            "so a second quick computes only what is missing.")
    p.add_argument("--store", default="results/quick.sqlite", help="results store (default: %(default)s)")
    p.add_argument("--out", default="reports/quick", help="report directory (default: %(default)s)")
    workers(p, 2)
    p.add_argument("--seeds", type=_positive_int, default=10, help="seeds per task and method (default: %(default)s)")
    p.add_argument("--classes", type=_names, default="fast,medium",
                   help="cost classes to run, comma-separated, of fast, medium, slow (default: %(default)s; "
                        "slow: GAIL, AIRL, DAgger)")
    p.add_argument("--time-limit", type=_positive_float, default=120.0,
                   help="per-run limit in seconds (default: %(default)s)")
    progress(p)
    return parser


def _error(message: str) -> int:
    print(f"ioc-bench: error: {message}", file=sys.stderr)
    return 2


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``ioc-bench`` console script.

    Every failure the user can cause (bad arguments, files, configurations, data) ends in one
    line ``ioc-bench: error: ...`` on stderr and exit status 2, never a traceback.
    """
    args = build_parser().parse_args(argv)
    from ioc_envs import IOCError  # after parsing: --help needs none of the package

    try:
        code = args.fn(args)
        sys.stdout.flush()  # a closed pipe (``| head``) shows here, not at interpreter exit
        return code
    except BrokenPipeError:
        # nothing more can go to stdout; point it at devnull so that Python's final flush is quiet
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return _error("the output was closed before it was complete (broken pipe)")
    except IOCError as exc:
        return _error(str(exc))
    except OSError as exc:  # a file problem the paths module did not foresee: still one line
        return _error(f"{exc.strerror or type(exc).__name__}: {exc.filename}" if exc.filename else str(exc))


if __name__ == "__main__":
    sys.exit(main())
