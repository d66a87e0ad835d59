"""A fit depends on its problem, data and seed only — not on what ran before in the process.

Every registered estimator fits demonstrations A, then other demonstrations B of the same
system, then A again: the two fits of A must agree bitwise (parameters, status, and the plan
or policy action at a held-out state).  State that leaks from one fit into the next — a
cached cvxpy program re-solved with the previous solution as warm start, a forward solver
object that keeps its last iterate, an unseeded global generator — shows as a difference
here (it made ``feature-matching`` results depend on the worker count, issue 12 item 6).
Parametrised over :func:`methods.names`, so a new estimator is covered without editing this
file.  The deep baselines train on the tiny budgets of
``tests/methods/test_estimators_on_every_system.py``.
"""

from __future__ import annotations

import functools

import numpy as np
import pytest

import ioc_envs
import methods
from tests.methods.test_estimators_on_every_system import SMALL

#: systems tried in this order; an estimator is tested on the first one it supports
SYSTEMS = (("ioc_envs/ConstrainedLQ-v0", {"system": "nonlinear"}), ("ioc_envs/LQR-v0", {}))
#: noisy data (P2-3), so that the fits have something to estimate and differ between A and B
NOISE = {"sigma_u": 0.01, "sigma_x0": 0.01}
#: estimators whose three fits take more than a few seconds even on the small budgets
SLOW = {"airl", "gail", "dagger", "guided-cost", "maxent-sampled"}


@functools.lru_cache(maxsize=None)
def _system(env_id: str, kwargs: tuple):
    kw = dict(kwargs)
    spec = ioc_envs.spec(env_id, **kw)
    data_a = tuple(ioc_envs.demonstrations(env_id, 2, seed=0, **NOISE, **kw))
    data_b = tuple(ioc_envs.demonstrations(env_id, 3, seed=1, **NOISE, **kw))
    return spec, data_a, data_b, ioc_envs.expert(env_id, **kw)


def _arrays(value) -> list[np.ndarray]:
    """The numbers of a parameter value (array, scalar, or nested dict/list of them)."""
    if isinstance(value, dict):
        return [a for k in sorted(value) for a in _arrays(value[k])]
    if isinstance(value, (list, tuple)) and value and not np.isscalar(value[0]):
        return [a for v in value for a in _arrays(v)]
    return [np.asarray(value, dtype=float)]


def _action(result, obs: np.ndarray) -> np.ndarray:
    """The policy's action at an observation, or the plan from its state (the first ``n_x`` entries)."""
    if result.policy is not None:
        return np.asarray(result.policy.predict(obs[None], deterministic=True)[0], dtype=float)
    return np.asarray(result.plan(obs[: result.problem.n_x]), dtype=float)


@pytest.mark.parametrize("name", [pytest.param(n, marks=[pytest.mark.slow] if n in SLOW else [])
                                  for n in methods.names()])
def test_a_fit_does_not_depend_on_the_fit_before(name):
    cls = methods.get(name)
    key = next(((env_id, tuple(kw.items())) for env_id, kw in SYSTEMS if cls.supports(ioc_envs.spec(env_id, **kw))),
               None)
    if key is None:
        pytest.skip(f"{name} supports none of {[s[0] for s in SYSTEMS]}")
    spec, data_a, data_b, expert = _system(*key)
    oracle = {"oracle": expert} if cls.interactive else {}

    def fit(data):
        return methods.make(name, **SMALL.get(name, {})).fit(spec, list(data), seed=0, **oracle)

    first = fit(data_a)
    fit(data_b)
    again = fit(data_a)
    assert first.ok, f"{name}: {first.status} {first.diagnostics.get('error', '')}"
    assert again.status == first.status and sorted(again.params) == sorted(first.params)
    for k in first.params:
        for a, b in zip(_arrays(first.params[k]), _arrays(again.params[k]), strict=True):
            assert np.array_equal(a, b), f"{name}: {k} differs by {np.abs(a - b).max():.3g} after another fit"
    obs = np.asarray(data_b[0].obs[0], dtype=float)
    assert np.array_equal(_action(first, obs), _action(again, obs))
