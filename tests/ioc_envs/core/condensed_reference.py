"""Fingerprints of the condensed functions of a few specs, to keep their numbers unchanged.

``python -m tests.ioc_envs.core.condensed_reference`` writes
``tests/ioc_envs/core/data/condensed_reference.json``; the stored file was written before the
condensed problem's construction was made lazy (issue 17, item 3), and
``test_condensed_reference.py`` compares the current functions with it.  A fingerprint of an
array is its shape, sum, sum of squares and its sum weighted by fixed random weights.
"""

from __future__ import annotations

import json
import pathlib

import numpy as np

import ioc_envs
from tests import systems

STORE = pathlib.Path(__file__).with_name("data") / "condensed_reference.json"


def specs() -> dict:
    """The fingerprinted specs: the chain of issue 17 at two horizons and both P2 systems."""
    return {"chain-10": systems.chain(10), "chain-20": systems.chain(20),
            "lq-linear": ioc_envs.spec("ioc_envs/ConstrainedLQ-v0", system="linear"),
            "lq-nonlinear": ioc_envs.spec("ioc_envs/ConstrainedLQ-v0", system="nonlinear")}


def fingerprint(a) -> list:
    a = np.asarray(a, dtype=float)
    w = np.random.default_rng(a.size).standard_normal(a.size)
    return [list(a.shape), float(a.sum()), float((a ** 2).sum()), float(w @ a.ravel(order="F"))]


def evaluate(spec) -> dict:
    """Every compiled function of ``spec.condensed`` at a fixed random point, fingerprinted."""
    cp, rng = spec.condensed, np.random.default_rng(7)
    V, x0 = 0.3 * rng.standard_normal(cp.n_v), 0.5 * rng.standard_normal(spec.n_x)
    theta, lam = rng.random(spec.n_params), rng.random(cp.n_g)
    out = {"properties": sorted(cp.properties), "labels": list(cp.constraint_labels),
           "phi": fingerprint(cp.phi(V, x0)), "g": fingerprint(cp.g(V, x0)),
           "kkt_terms": [fingerprint(t) for t in cp.kkt_terms(V, x0)],
           "lagrangian_derivatives": [fingerprint(t) for t in cp.lagrangian_derivatives(V, x0, theta, lam)],
           "rollout": fingerprint(cp.rollout(x0, V.reshape(spec.horizon, spec.n_u)))}
    if "quadratic-cost" in cp.properties:
        out["lq_matrices"] = [fingerprint(t) for t in cp.lq_matrices()]
    return out


def main() -> None:
    STORE.parent.mkdir(exist_ok=True)
    STORE.write_text(json.dumps({name: evaluate(spec) for name, spec in specs().items()}, indent=1) + "\n")
    print(f"wrote {STORE}")


if __name__ == "__main__":
    main()
