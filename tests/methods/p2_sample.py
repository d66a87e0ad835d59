"""A fixed sample of the P2 study's grid cells and the kkt-ml estimates stored for it.

``python -m tests.methods.p2_sample`` (from the repository root) recomputes the estimates of
``kkt-ml`` and ``kkt-ml-x0`` on every sampled cell and writes them to
``tests/methods/data/p2_sample.json``; the stored file was written by the implementation
before the speed-ups of issue 13/17 (commit 13c2a7f), and
``tests/methods/test_kkt_ml_scale.py`` checks the current estimates against it.

:data:`NOISY_CELLS` (the noisy corner, sigma_u >= 0.215, where Algorithm P2-1 runs into
``max_candidates`` and most index sets are infeasible) are stored in
``tests/methods/data/p2_sample_noisy.json``, written by main at 0393dce, before the speed-ups
of branch ``kktspeed`` (``python -m tests.methods.p2_sample --noisy`` recomputes them).
"""

from __future__ import annotations

import json
import pathlib
import sys

import numpy as np

import ioc_envs
import methods

ENV = "ioc_envs/ConstrainedLQ-v0"
STORE = pathlib.Path(__file__).with_name("data") / "p2_sample.json"
NOISY_STORE = STORE.with_name("p2_sample_noisy.json")
#: (system, sigma_u, sigma_0, seed): corners and the middle of the grid of P2 §6.1
CELLS = tuple((system, su, s0, seed)
              for system in ("linear", "nonlinear")
              for su, s0 in ((0.0001, 0.0001), (0.01, 0.01), (0.1, 0.0001), (0.0001, 0.1), (0.0464, 0.0215),
                             (0.1, 0.1))
              for seed in (0, 1))
#: (system, sigma_u, sigma_0, seed) in the noisy corner of the grid
NOISY_CELLS = (("linear", 0.464, 0.1, 0), ("linear", 1.0, 1.0, 2), ("nonlinear", 0.215, 0.464, 1),
               ("nonlinear", 1.0, 0.0001, 3))


def estimators(sigma_u: float, sigma_x0: float) -> dict:
    """Methods 2 and 3 with the noise model of the data, as ``reproduce p2`` configures them."""
    return {"kkt-ml": methods.make("kkt-ml", sigma_u=sigma_u),
            "kkt-ml-x0": methods.make("kkt-ml-x0", sigma_u=sigma_u, sigma_x0=sigma_x0)}


def fit_cell(system: str, sigma_u: float, sigma_x0: float, seed: int) -> dict:
    """Status, θ (and z0) of both methods on the cell's demonstration."""
    spec = ioc_envs.spec(ENV, system=system)
    demos = ioc_envs.demonstrations(ENV, 1, seed=seed, sigma_u=sigma_u, sigma_x0=sigma_x0, system=system)
    out = {}
    for name, est in estimators(sigma_u, sigma_x0).items():
        r = est.fit(spec, demos, seed=seed)
        out[name] = {"status": r.status, "log_likelihood": r.diagnostics.get("log_likelihood"),
                     **{k: np.asarray(v).tolist() for k, v in r.params.items()}}
    return out


def main() -> None:
    noisy = "--noisy" in sys.argv[1:]
    store = NOISY_STORE if noisy else STORE
    records = [{"cell": list(cell), **fit_cell(*cell)} for cell in (NOISY_CELLS if noisy else CELLS)]
    store.write_text(json.dumps(records, indent=1) + "\n")
    print(f"wrote {len(records)} cells to {store}")


if __name__ == "__main__":
    main()
