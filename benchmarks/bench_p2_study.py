"""Projected time of the full P2 study (issue 13 item 1) from a stratified sample of its grid.

The study (``ioc-bench reproduce p2 --trials 1000``): both systems of ``ConstrainedLQ-v0`` x the
13 x 13 grid of (sigma_u, sigma_0) x 1000 trials x Methods 1–3 (``kkt-relaxed``, ``kkt-ml``,
``kkt-ml-x0``, the latter two with the data's noise model, as ``eval.reproduce.p2``
configures them): 1,014,000 fits.  The sample here fits every cell ``--trials`` times with
every method on both systems (one demonstration per trial, seeds fixed per cell), prints the
mean fit time per method and system, and projects the study: mean x 169,000 fits per method
and system, summed, in CPU hours and in hours on 2 cores (fits are independent).

``--stride K`` samples a sub-grid instead: every K-th sigma on each axis and the last one
(``--stride 6``: sigma indices 0, 6, 12, 9 cells per system), each standing for the cells
nearest to it, so the projection weighs a sampled cell by the size of its block (stratified
over the grid); ``--stride 1`` (default) is every cell.

``--baseline DIR`` runs the same sample, in a subprocess, on another checkout of the package
(e.g. ``git worktree add /tmp/old 13c2a7f``; the script only uses the public API) and
prints the ratio of the two projections, both measured in the same run.

Fit times are CPU seconds of the process (``time.process_time``): on a shared machine they
depend less on the load than wall times (every fit runs with one BLAS thread).

Run from the repository root::

    python -m benchmarks.bench_p2_study [--trials 1] [--stride 1] [--baseline DIR]
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time

for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):  # before numpy loads BLAS
    os.environ.setdefault(_var, "1")

import numpy as np  # noqa: E402

import ioc_envs  # noqa: E402
import methods  # noqa: E402
from eval.p2_figures import METHODS, SIGMA_GRID  # noqa: E402

ENV = "ioc_envs/ConstrainedLQ-v0"
FITS_PER_METHOD_AND_SYSTEM = len(SIGMA_GRID) ** 2 * 1000


def estimator(name: str, sigma_u: float, sigma_x0: float):
    config = {"kkt-relaxed": {}, "kkt-ml": {"sigma_u": sigma_u}, "kkt-ml-x0": {"sigma_u": sigma_u, "sigma_x0": sigma_x0}}
    return methods.make(name, **config[name])


def strata(stride: int) -> dict[int, int]:
    """Sampled sigma indices of one axis -> the number of grid indices nearest to each (ties to the lower)."""
    picked = sorted(set(range(0, len(SIGMA_GRID), stride)) | {len(SIGMA_GRID) - 1})
    weights = dict.fromkeys(picked, 0)
    for k in range(len(SIGMA_GRID)):
        weights[min(picked, key=lambda i: (abs(i - k), i))] += 1
    return weights


def sample(trials: int, stride: int = 1) -> dict:
    """Weighted mean fit time and status counts per (system, method) over the sampled cells x ``trials``."""
    out = {}
    axis = strata(stride)
    for system in ("linear", "nonlinear"):
        spec = ioc_envs.spec(ENV, system=system)
        warm = ioc_envs.demonstrations(ENV, 1, seed=0, system=system)
        times = {name: [] for name in METHODS}
        weights = []
        statuses = {name: {} for name in METHODS}
        for name in METHODS:
            estimator(name, 0.01, 0.01).fit(spec, warm)  # per-spec compilation outside the timing
        for i, w_i in axis.items():
            for j, w_j in axis.items():
                sigma_u, sigma_x0 = SIGMA_GRID[i], SIGMA_GRID[j]
                weights += [w_i * w_j] * trials
                demos = ioc_envs.demonstrations(ENV, trials, seed=1000 + 13 * i + j, sigma_u=sigma_u,
                                                sigma_x0=sigma_x0, system=system)
                for name in METHODS:
                    est = estimator(name, sigma_u, sigma_x0)
                    for demo in demos:
                        start = time.process_time()
                        result = est.fit(spec, [demo])
                        times[name].append(time.process_time() - start)
                        statuses[name][result.status] = statuses[name].get(result.status, 0) + 1
        for name in METHODS:
            out[f"{system}/{name}"] = {"mean": float(np.average(times[name], weights=weights)),
                                       "statuses": statuses[name]}
    return out


def projection_hours(means: dict) -> float:
    return sum(v["mean"] for v in means.values()) * FITS_PER_METHOD_AND_SYSTEM / 3600


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--trials", type=int, default=1, help="trials per grid cell")
    parser.add_argument("--stride", type=int, default=1, help="every K-th sigma of each axis (1: every cell)")
    parser.add_argument("--baseline", help="checkout of the implementation to compare with")
    parser.add_argument("--json", action="store_true", help="print the raw means as JSON only")
    args = parser.parse_args()
    if args.stride < 1 or args.trials < 1:
        parser.error("--stride and --trials must be positive")
    new = sample(args.trials, args.stride)
    if args.json:
        print(json.dumps(new))
        return
    old = None
    if args.baseline:
        env = {**os.environ, "PYTHONPATH": os.path.abspath(args.baseline)}
        script = os.path.abspath(__file__)
        run = subprocess.run([sys.executable, script, "--trials", str(args.trials), "--stride", str(args.stride), "--json"], env=env,
                             cwd=args.baseline, check=True, capture_output=True, text=True)
        old = json.loads(run.stdout.strip().splitlines()[-1])
    cells = "every cell" if args.stride == 1 else f"{len(strata(args.stride)) ** 2} cells (stride {args.stride})"
    print(f"## Stratified sample: {cells} of the 13 x 13 grid, {args.trials} trial(s), both systems\n")
    print("| system | method | mean fit (CPU) | statuses |" + (" baseline mean | speed-up |" if old else ""))
    print("|---|---|---|---|" + ("---|---|" if old else ""))
    for key, v in new.items():
        system, name = key.split("/")
        row = f"| {system} | `{name}` | {1e3 * v['mean']:.1f} ms | {v['statuses']} |"
        if old:
            row += f" {1e3 * old[key]['mean']:.1f} ms | {old[key]['mean'] / v['mean']:.2f}x |"
        print(row)
    hours = projection_hours(new)
    print(f"\nFull study ({6 * FITS_PER_METHOD_AND_SYSTEM:,} fits), fits only: {hours:.1f} CPU hours, "
          f"{hours / 2:.1f} h on 2 cores.")
    if old:
        print(f"Baseline ({args.baseline}): {projection_hours(old):.1f} CPU hours, {projection_hours(old) / 2:.1f} h "
              f"on 2 cores; ratio {projection_hours(old) / hours:.2f}x.")


if __name__ == "__main__":
    main()
