"""Start-up time of the listings of ``ioc-bench``: ``--help``, ``envs``, ``tasks`` (issue 12 item 9).

Each command runs in a fresh interpreter (``python -m eval.cli ...``, the console script's
code path, output discarded) after one untimed warm-up run (a warm file cache), ``--repeat``
times.  Printed per command: the minimum and median wall time and the median CPU time
(user + system of the child process) — on a shared machine the CPU time is the steadier
number, the wall time includes waiting for a core.  The target is 0.5 s warm.

Run::

    python benchmarks/bench_cli_listings.py [--repeat 7]
"""

from __future__ import annotations

import argparse
import os
import pathlib
import resource
import statistics
import subprocess
import sys
import time

ROOT = pathlib.Path(__file__).resolve().parents[1]
COMMANDS = (("--help",), ("envs",), ("envs", "--json"), ("tasks",), ("tasks", "--json"))


def timed(args: tuple[str, ...], env: dict) -> tuple[float, float]:
    """(wall seconds, CPU seconds) of one fresh ``python -m eval.cli *args``."""
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    start = time.perf_counter()
    subprocess.run([sys.executable, "-m", "eval.cli", *args], cwd=ROOT, env=env, check=True,
                   stdout=subprocess.DEVNULL)
    wall = time.perf_counter() - start
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    return wall, (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=7, help="timed runs per command (default: %(default)s)")
    args = parser.parse_args()
    env = {**os.environ, "PYTHONPATH": str(ROOT), "OMP_NUM_THREADS": "1"}
    print("| command | min wall [s] | median wall [s] | median CPU [s] |")
    print("|---|---|---|---|")
    for command in COMMANDS:
        timed(command, env)   # warm-up: file cache
        walls, cpus = zip(*(timed(command, env) for _ in range(args.repeat)))
        print(f"| ioc-bench {' '.join(command)} | {min(walls):.3f} | {statistics.median(walls):.3f} "
              f"| {statistics.median(cpus):.3f} |")


if __name__ == "__main__":
    main()
