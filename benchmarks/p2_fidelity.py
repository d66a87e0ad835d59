"""Fidelity checks of the P2 reproduction (issue 11, items 8 and 10): small, seeded studies.

Run::

    python benchmarks/p2_fidelity.py sigma0 [--trials 8]      # Figure P2-2 at sigma_0 = 1e-4
    python benchmarks/p2_fidelity.py diagonal [--trials 12] [--levels 0.1,0.464]   # sigma_u = sigma_0

``sigma0`` fits Method 2 and Method 3 told three covariances of x(0) — the data's
Sigma_0 = sigma_0^2 I (what ``ioc-bench reproduce p2`` tells it), Sigma_0 = sigma_u^2 I and I —
on demonstrations with sigma_0 = 1e-4 and growing sigma_u, and prints the median P2-19 error on
the demonstration's own z(0) (the reading of P2-19 in the text) and on held-out states (the
recipe's metric).

``diagonal`` runs the recipe's tasks and configurations (:mod:`eval.reproduce.p2`) on the
diagonal sigma_u = sigma_0 and prints, per level, the failed fits with their status and reason,
and the median errors of both readings.

Every trial is seeded (z(0), noise and held-out states), so the printed numbers repeat.
"""

from __future__ import annotations

import argparse
import collections
import json
import os

for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):  # before numpy loads BLAS
    os.environ.setdefault(_var, "1")

import numpy as np  # noqa: E402

import ioc_envs  # noqa: E402
import methods  # noqa: E402
from eval.reproduce.p2 import _methods, grid_tasks  # noqa: E402

ENV = "ioc_envs/ConstrainedLQ-v0"


def input_errors(result, cases) -> list[float]:
    """P2-19 errors ||V_hat - V|| / ||V|| of a fit on (z0, V) pairs; inf for a failed fit."""
    if not result.ok:
        return [np.inf] * len(cases)
    return [float(np.linalg.norm(result.plan(z0) - V) / np.linalg.norm(V)) for z0, V in cases]


def sigma0_study(trials: int) -> None:
    sigma_0 = 1e-4
    for system in ("linear", "nonlinear"):
        spec, expert = ioc_envs.spec(ENV, system=system), ioc_envs.expert(ENV, system=system)
        for sigma_u in (0.01, 0.0464, 0.1, 0.215):
            configs = {"Method 2": ("kkt-ml", {"sigma_u": sigma_u}),
                       "Method 3, Sigma_0 = sigma_0^2 I": ("kkt-ml-x0", {"sigma_u": sigma_u, "sigma_x0": sigma_0}),
                       "Method 3, Sigma_0 = sigma_u^2 I": ("kkt-ml-x0", {"sigma_u": sigma_u, "sigma_x0": sigma_u}),
                       "Method 3, Sigma_0 = I": ("kkt-ml-x0", {"sigma_u": sigma_u, "sigma_x0": 1.0})}
            own, heldout = collections.defaultdict(list), collections.defaultdict(list)
            for t in range(trials):
                rng = np.random.default_rng(1000 + t)
                z0 = rng.standard_normal(2)
                V = expert.plan(z0).inputs
                U = V + sigma_u * rng.standard_normal(V.shape)                  # (P2-3b)
                x0 = z0 + sigma_0 * rng.standard_normal(2)                     # (P2-3a)
                demo = spec.trajectory(spec.rollout(x0, U), U)
                held = [(h, expert.plan(h).inputs) for h in rng.standard_normal((5, 2))]
                for label, (name, config) in configs.items():
                    result = methods.make(name, **config).fit(spec, [demo], seed=t)
                    own[label] += input_errors(result, [(z0, V)])
                    heldout[label].append(float(np.median(input_errors(result, held))))
            print(json.dumps({"system": system, "sigma_u": sigma_u, "sigma_0": sigma_0,
                              "median error on z(0)": {k: round(float(np.median(v)), 5) for k, v in own.items()},
                              "median error held out": {k: round(float(np.median(v)), 5)
                                                        for k, v in heldout.items()}}), flush=True)


def diagonal_study(trials: int, levels) -> None:
    tasks = {(t.kwargs["system"], t.sigma_u, t.sigma_x0): t for t in grid_tasks()}
    for system in ("linear", "nonlinear"):
        expert = ioc_envs.expert(ENV, system=system)
        for sigma in levels:
            task = tasks[(system, sigma, sigma)]
            spec = task.spec()
            held = [(h, expert.plan(h).inputs) for h in task.heldout_states()]
            own, heldout, reasons = collections.defaultdict(list), collections.defaultdict(list), collections.Counter()
            for seed in range(trials):
                data, clean = task.data(seed), task.demonstrator_behaviour(seed)[0]
                case = (spec.states(clean)[0], spec.inputs(clean))
                for entry in _methods(sigma, sigma):
                    result = methods.make(entry.name, **dict(entry.config)).fit(spec, data, seed=seed)
                    if not result.ok:
                        theta = result.params.get("theta")
                        reasons[(entry.name, result.status, str(result.diagnostics.get("error", ""))[:70],
                                 None if theta is None else tuple(np.round(theta, 2)))] += 1
                    own[entry.name] += input_errors(result, [case])
                    heldout[entry.name].append(float(np.median(input_errors(result, held))))
            print(json.dumps({"system": system, "sigma_u = sigma_0": sigma,
                              "failed": {k: int(np.isinf(v).sum()) for k, v in own.items()},
                              "median error on z(0)": {k: round(float(np.median(v)), 5) for k, v in own.items()},
                              "median error held out": {k: round(float(np.median(v)), 5)
                                                        for k, v in heldout.items()}}), flush=True)
            for key, count in reasons.items():
                print("    failed:", count, key, flush=True)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("study", choices=("sigma0", "diagonal"))
    parser.add_argument("--trials", type=int, default=None)
    parser.add_argument("--levels", type=lambda text: [float(v) for v in text.split(",")],
                        default=[0.0001, 0.001, 0.00464, 0.0215, 0.0464, 0.1, 0.464],
                        help="sigma_u = sigma_0 levels of the diagonal study (comma-separated)")
    args = parser.parse_args()
    if args.study == "sigma0":
        sigma0_study(args.trials or 8)
    else:
        diagonal_study(args.trials or 12, args.levels)


if __name__ == "__main__":
    main()
