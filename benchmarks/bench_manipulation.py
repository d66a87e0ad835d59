"""Timing of ManipulationChain-v0 (P1 §4): spec, expert corrections, leave-one-out shortest-path models.

Target (issue 14, item 7): one leave-one-out model — a ``shortest-path`` fit on the 65-step
(1.2 s) segments of the other corrections of a subject, with candidates per joint group —
in at most 100 ms median.  The data are noise-free corrections of subject 1 in the
acceleration form (where the rate limits are stage bounds), ``--corrections`` of them; every
model leaves one out, as P1 §4.2 does with its 15.

Run::

    python -m benchmarks.bench_manipulation [--corrections 15] [--threads 1]

Prints the spec build, the first and the median expert correction, and per candidate kind
the first fit (cvxpy compilation) and the median of the others.
"""

from __future__ import annotations

import argparse
import os
import time


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--corrections", type=int, default=15)
    parser.add_argument("--threads", type=int, default=1)
    options = parser.parse_args(argv)
    # before numpy loads: the matrices are small, threaded BLAS on a loaded machine is slower
    os.environ.setdefault("OPENBLAS_NUM_THREADS", str(options.threads))
    report(options.corrections)


def report(n_corrections: int) -> None:
    """Print the table of the module docstring for ``n_corrections`` corrections."""
    import numpy as np

    import ioc_envs
    import methods

    kw = {"subject": 1, "horizon": 5, "demo_seconds": 1.2, "form": "acceleration"}
    env, clock = "ioc_envs/ManipulationChain-v0", time.perf_counter
    params = ioc_envs.params(env, **kw)
    start = clock()
    spec = params.spec()
    t_spec = clock() - start
    expert, times, demos = params.expert(), [], []
    for x0 in ioc_envs.initial_states(env, n_corrections, seed=1, **kw):
        start = clock()
        demos.append(spec.trajectory(*_record(expert, x0)))
        times.append(clock() - start)
    print("| what | first call | median | runs |\n|---|---|---|---|")
    print(f"| spec (horizon {spec.horizon}) | {t_spec:.2f} s | | 1 |")
    print(f"| expert: 1.2 s correction ({expert.problem.horizon + expert.problem.tail}-step window) | "
          f"{times[0]:.2f} s | {np.median(times[1:]):.2f} s | {len(times)} |")
    groups = tuple(params.candidate_groups().values())
    for kind in ("box", "convex-hull"):
        estimator = methods.make("shortest-path", candidates=kind, candidate_groups=groups, max_candidates=5000)
        fits = []
        for j in range(len(demos)):
            start = clock()
            result = estimator.fit(spec, demos[:j] + demos[j + 1:])
            fits.append(clock() - start)
        print(f"| shortest-path, {kind} per joint group, leave-one-out of {len(demos)} ({result.constraint_candidates} "
              f"candidates, {result.status}) | {fits[0] * 1e3:.0f} ms | {np.median(fits[1:]) * 1e3:.0f} ms | {len(fits)} |")


def _record(expert, x0):
    plan = expert.record(x0)
    return plan.states, plan.inputs


if __name__ == "__main__":
    main()
