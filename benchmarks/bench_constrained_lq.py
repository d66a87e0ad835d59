"""Timing of the ConstrainedLQ-v0 expert and of P2 Method 1 (``kkt-relaxed``).

Reference: Table P2-1 (MATLAB, 3.1 GHz i7): Method 1 median 0.148 s (linear) and 0.142 s
(nonlinear) per fit on one demonstration.  Targets here: median fit <= 2 ms, expert QP <= 1 ms.

Run::

    python benchmarks/bench_constrained_lq.py [--runs 500]

Prints medians over ``--runs`` fresh initial states / demonstrations (sigma_u = sigma_0 = 0.01,
one demonstration per fit as in P2 §6.2) and the speed-up over the thesis' MATLAB times.
"""

from __future__ import annotations

import argparse
import time

import numpy as np

import ioc_envs
import methods
from eval.p2_figures import THESIS_SECONDS

ENV = "ioc_envs/ConstrainedLQ-v0"


def median_seconds(fn, args_list) -> float:
    times = []
    for args in args_list:
        start = time.perf_counter()
        fn(*args)
        times.append(time.perf_counter() - start)
    return float(np.median(times))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--runs", type=int, default=500)
    args = parser.parse_args()
    print("| system | what | median | thesis (MATLAB) | speed-up |\n|---|---|---|---|---|")
    for system in ("linear", "nonlinear"):
        spec, expert = ioc_envs.spec(ENV, system=system), ioc_envs.expert(ENV, system=system)
        x0s = ioc_envs.initial_states(ENV, args.runs, seed=0, system=system)
        expert.plan(x0s[0])  # warm-up: first calls build caches
        t_expert = median_seconds(expert.plan, [(x0,) for x0 in x0s])
        demos = ioc_envs.demonstrations(ENV, args.runs, seed=1, sigma_u=0.01, sigma_x0=0.01, system=system)
        estimator = methods.make("kkt-relaxed")
        estimator.fit(spec, demos[:1])
        results = []
        t_call = median_seconds(lambda d: results.append(estimator.fit(spec, [d])), [(d,) for d in demos])
        t_fit = float(np.median([r.fit_seconds for r in results]))
        what = "expert QP" if spec.ocp.backend == "qp" else "expert NLP (IPOPT + polish)"
        print(f"| {system} | {what} | {1e3 * t_expert:.3f} ms | – | – |")
        thesis = THESIS_SECONDS[(system, "kkt-relaxed")]
        print(f"| {system} | kkt-relaxed fit (solve) | {1e3 * t_fit:.3f} ms | {thesis:.3f} s | {thesis / t_fit:.0f}x |")
        print(f"| {system} | kkt-relaxed fit() incl. validation | {1e3 * t_call:.3f} ms | {thesis:.3f} s "
              f"| {thesis / t_call:.0f}x |")


if __name__ == "__main__":
    main()
