"""kkt-ml and spec construction at the size of P1 §4 (issue 17): the chain of ``tests.systems``.

The system (``tests.systems.chain``): 8 states, 4 inputs, nonlinear Euler dynamics, 13
parameters (PSD blocks Q 3x3 and R 2x2 with off-diagonals, trace(R) = 1, four diagonal
weights), input bounds |u| <= 1 and velocity bounds |w| <= 0.6 (16 bounds per step).  The
demonstration is the forward solver's exact optimum from a fixed x(0), with velocity bounds
active over several steps, so Methods 1 and 2 are both exact on it.

Run from the repository root::

    python -m benchmarks.bench_kkt_ml_scale [--horizons 10 20 40 65] [--noisy 10] [--max-seconds 60]

Table 1, per horizon: spec construction (a fresh spec), the forward solve of the demonstration
(first call: compiles the NLP), Method 1 (``kkt-relaxed``), and Method 2 (``kkt-ml``) cold
(first fit on the spec: compiles the lower level's CasADi functions) and warm (a second fit),
with the relative error of θ against the truth.  Table 2: noisy fits (σ_u = 0.01 on the
inputs, states rolled out from them, seed 0) within ``--max-seconds``.  Table 3: warm
noise-free fit time at horizon 10 against the number of bounds (velocity bounds on 0..4
joints).  BLAS runs single-threaded, as in a process pool.
"""

from __future__ import annotations

import argparse
import os
import time

for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):  # before numpy loads BLAS
    os.environ.setdefault(_var, "1")

import numpy as np  # noqa: E402

import methods  # noqa: E402
from tests import systems  # noqa: E402


def _timed(fn):
    start = time.perf_counter()
    out = fn()
    return out, time.perf_counter() - start


def _error(spec, result) -> str:
    if "theta" not in result.params:
        return "–"
    if result.diagnostics.get("normalized") is False:  # unit sphere: compare directions
        truth = systems.CHAIN_THETA / np.linalg.norm(systems.CHAIN_THETA)
    else:
        truth = spec.normalization.apply(systems.CHAIN_THETA, spec.param_names)
    return f"{np.linalg.norm(result.theta - truth) / np.linalg.norm(truth):.1e}"


def noise_free(horizon: int) -> str:
    systems.chain.cache_clear()
    spec, t_build = _timed(lambda: systems.chain(horizon))
    (demo, _), t_demo = _timed(lambda: systems.chain_demo(horizon))
    relaxed, t_relaxed = _timed(lambda: methods.make("kkt-relaxed").fit(spec, [demo], seed=0))
    est = methods.make("kkt-ml", sigma_u=0.01)
    cold, t_cold = _timed(lambda: est.fit(spec, [demo], seed=0))
    warm, t_warm = _timed(lambda: est.fit(spec, [demo], seed=0))
    return (f"| {horizon} | {spec.condensed.n_g} | {t_build:.2f} s | {t_demo:.2f} s | {_error(spec, relaxed)}, "
            f"{t_relaxed:.3f} s | {_error(spec, warm)}, {warm.status} | {t_cold:.2f} s | {t_warm:.2f} s | "
            f"{warm.diagnostics['subproblems_solved']} |")


def noisy(horizon: int, max_seconds: float) -> str:
    spec = systems.chain(horizon)
    _, plan = systems.chain_demo(horizon)
    inputs = plan.inputs + 0.01 * np.random.default_rng(0).standard_normal(plan.inputs.shape)
    demo = spec.trajectory(spec.rollout(plan.states[0], inputs), inputs)
    est = methods.make("kkt-ml", sigma_u=0.01, max_seconds=max_seconds)
    est.fit(spec, [systems.chain_demo(horizon)[0]])  # compile outside the timing
    result, t = _timed(lambda: est.fit(spec, [demo], seed=0))
    d = result.diagnostics
    why = "budget" if d.get("budget") else ("fallback" if d.get("fallback") else "–")
    return (f"| {horizon} | {t:.1f} s | {result.status} | {_error(spec, result)} | {d['subproblems_solved']} | "
            f"{d['bounds_computed']} | {why} |")


def against_bounds(horizon: int, joints: int) -> str:
    spec = systems.chain(horizon, joints)
    demo, _ = systems.chain_demo(horizon, bounded_velocities=joints)
    est = methods.make("kkt-ml", sigma_u=0.01)
    est.fit(spec, [demo], seed=0)
    result, t = _timed(lambda: est.fit(spec, [demo], seed=0))
    return f"| {joints} | {spec.condensed.n_g} | {t:.3f} s | {result.status} | {_error(spec, result)} |"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--horizons", type=int, nargs="*", default=[10, 20, 40, 65])
    parser.add_argument("--noisy", type=int, nargs="*", default=[10], help="horizons of the noisy fits")
    parser.add_argument("--max-seconds", type=float, default=60.0, help="budget of a noisy fit")
    args = parser.parse_args()
    print("## Noise-free demonstration\n")
    print("| horizon | bounds | build the spec | forward solve (first) | `kkt-relaxed` error, time "
          "| `kkt-ml` error, status | `kkt-ml` cold | `kkt-ml` warm | subproblems |")
    print("|---|---|---|---|---|---|---|---|---|")
    for horizon in args.horizons:
        print(noise_free(horizon), flush=True)
    print(f"\n## Noisy demonstration (sigma_u = 0.01), max_seconds = {args.max_seconds:g}\n")
    print("| horizon | `kkt-ml` time | status | error | subproblems | bounds | heuristic |")
    print("|---|---|---|---|---|---|---|")
    for horizon in args.noisy:
        print(noisy(horizon, args.max_seconds), flush=True)
    print("\n## Noise-free, horizon 10, against the number of bounds (warm)\n")
    print("| bounded velocities | bounds | `kkt-ml` | status | error |")
    print("|---|---|---|---|---|")
    for joints in (0, 1, 2, 4):
        print(against_bounds(10, joints), flush=True)


if __name__ == "__main__":
    main()
