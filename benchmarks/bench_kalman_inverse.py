"""Storage and CPU time of the three variants of P4's inverse learning (Table P4-4, issue 16 item 9).

Reference: Table P4-4 (MATLAB + mex, 3.1 GHz i7) on 30 min of driving (3600 samples):
Variant I 408 s, Variant II 3.63 s, Variant III 0.356 s; data of 30 min 1440 kB for I and II,
0.44 kB for III.  Targets of issue 16: I <= 4 s, II <= 30 ms, III <= 3 ms.

Run::

    python benchmarks/bench_kalman_inverse.py [--driver driver3] [--traffic table-p4-2] [--repeats 3]

Prints, for 30 min of one synthetic driver (Task 1 or 2): the median wall time of each
variant's ``fit`` (Algorithm P4-4), split into its stages, with Algorithm P4-1 (the default)
and, for Variants II and III, with the projected Newton solver (``solver="newton"``); Variant III's constant-size
statistics (numbers stored, time per recursive update) and its Algorithm P4-1 alone; the
stored data of Variants I/II (the log's states, inputs, lane and separation per step);
and the fit times on 7.5, 15 and 30 min, which should grow linearly for I and II.
"""

from __future__ import annotations

import argparse
import time

import numpy as np

import ioc_envs
import methods
from ioc_envs.envs.driving.drivers import COMMON
from methods.kalman_inverse.data import nominal_jacobian, step_data
from methods.kalman_inverse.estimators import KalmanInverseIII

ENV = "ioc_envs/DrivingTrack-v0"
THESIS = {"kalman-inverse-i": 408.0, "kalman-inverse-ii": 3.63, "kalman-inverse-iii": 0.356}
TARGET = {"kalman-inverse-i": 4.0, "kalman-inverse-ii": 0.030, "kalman-inverse-iii": 0.003}


def timed_fit(name: str, spec, logs, repeats: int, **config):
    """The median run by wall time, and the median CPU seconds of this process per fit (on a
    shared machine the wall time counts other processes' load; the CPU time does not)."""
    results, cpu = [], []
    for _ in range(repeats):
        start = time.process_time()
        results.append(methods.make(name, **config).fit(spec, logs))
        cpu.append(time.process_time() - start)
    best = int(np.argsort([r.fit_seconds for r in results])[len(results) // 2])
    return results[best], float(np.median(cpu))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--driver", default="driver3")
    parser.add_argument("--traffic", default="table-p4-2")
    parser.add_argument("--repeats", type=int, default=3)
    args = parser.parse_args()
    spec = ioc_envs.spec(ENV)
    log = ioc_envs.driving_logs(ENV, 1, seed=0, driver=args.driver, traffic=args.traffic, minutes=30.0)[0]
    print(f"30 min of {args.driver}, traffic {args.traffic}: {log.steps} samples")
    print(f"{'variant':25s} {'fit [s]':>9s} {'CPU [s]':>9s} {'target':>8s} {'thesis':>8s}  stages [s], iterations")
    runs = [(name, {}) for name in THESIS] + [(name, {"solver": "newton"}) for name in list(THESIS)[1:]]
    for name, config in runs:
        r, cpu = timed_fit(name, spec, [log], args.repeats, **config)
        stages = ", ".join(f"{k} {v:.4f}" for k, v in r.diagnostics["seconds"].items())
        label = name + (" newton" if config else "")
        print(f"{label:25s} {r.fit_seconds:9.4f} {cpu:9.4f} {TARGET[name]:8.3f} {THESIS[name]:8.3f}  {stages}; "
              f"{r.diagnostics['iterations']} ({r.status})")
    # Variant III: the statistics are updated online; what a fit needs is Algorithm P4-1 on them
    data = step_data([log], COMMON.theta)
    start = time.perf_counter()
    stats = KalmanInverseIII._recursive_statistics([log])
    per_update = (time.perf_counter() - start) / log.steps
    n_u, n_y = stats.U.shape[0], stats.E.shape[0]
    print(f"Variant III statistics: {stats.stored_numbers} numbers ({stats.stored_numbers * 8 / 1000:.2f} kB) = "
          f"3 n_y^2 + n_u^2 + 1 = {3 * n_y ** 2 + n_u ** 2 + 1} (n_y = {n_y}, n_u = {n_u}, + the count T; "
          f"independent of T), {per_update * 1e6:.1f} us per step (data pass and update)")
    J_bar = nominal_jacobian(log, COMMON.theta)
    for solver in ("p4-1", "newton"):
        estimator = methods.make("kalman-inverse-iii", solver=solver)
        start = time.process_time()
        runs = 10 * args.repeats                   # a few ms each: more runs for a stable mean
        for _ in range(runs):
            ascent = estimator._ascent(stats, None, J_bar, COMMON.Q, COMMON.R, log.dt)
        print(f"Variant III on its statistics, {solver:6s}: {(time.process_time() - start) / runs * 1000:.2f} "
              f"ms CPU, {ascent.iterations} steps")
    stored = (log.states.size + log.inputs.size + log.context.lane.size + log.context.separation.size) * 8 / 1000
    print(f"Variants I/II store the drive: {stored:.0f} kB ({data.count} steps)")
    print("linear in T:")
    for minutes in (7.5, 15.0, 30.0):
        part = [log.window(0, int(minutes * 120))]
        times = {n: timed_fit(n, spec, part, 1)[0].fit_seconds for n in ("kalman-inverse-i", "kalman-inverse-ii")}
        print(f"  {minutes:5.1f} min: " + ", ".join(f"{n} {t:.3f} s" for n, t in times.items()))


if __name__ == "__main__":
    main()
