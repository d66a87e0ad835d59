"""Every registered estimator on every built-in env and on a user-defined nonlinear system.

What an estimator claims must hold: where ``supports(spec)`` is true, ``fit`` succeeds on
noise-free data and returns a θ inside the spec's admissible set; where it is false,
``unsupported_reason`` says why and ``fit`` refuses before any work.  Where a method is exact
(noise-free data of its own model class) it recovers the truth.  The only exceptions are the
documented, data-dependent limits of an approximate method (:data:`KNOWN_FAILURES`): there the
fit must fail with a status and the documented reason, and the estimator's module must
describe the case.  Parametrised over
:func:`methods.names`, so a new estimator is covered without editing this file.

The systems: ``ConstrainedLQ-v0`` (linear and nonlinear, P2 §6), ``LQR-v0`` (ch. IV §3.4),
``Pendulum-v0`` (P1 §3; a 0.6 s window with a 5 s tail, so that its infinite-horizon expert
is quick) and the damped pendulum of :mod:`tests.systems`, built with the README's
own-system constructor (nonlinear, terminal cost, five demonstrations).
"""

from __future__ import annotations

import functools
import sys

import pytest

import ioc_envs
import methods
from eval.metrics import parameter_error
from ioc_envs import UnsupportedProblemError
from tests.systems import PENDULUM_THETA, damped_pendulum, damped_pendulum_demos, pendulum_least_norm_theta

#: small budgets of the expensive estimators (their own tests train with larger ones)
SMALL = {
    "gail": {"total_timesteps": 256, "n_steps": 32, "n_epochs": 2, "batch_size": 64},
    "airl": {"total_timesteps": 256, "n_steps": 32, "n_epochs": 2, "batch_size": 64},
    "bc": {"n_epochs": 20},
    "dagger": {"rounds": 2, "episodes_per_round": 2, "n_envs": 2, "bc_batches_per_round": 10},
}
ENVS = {"lq-linear": ("ioc_envs/ConstrainedLQ-v0", {"system": "linear"}, 3),
        "lq-nonlinear": ("ioc_envs/ConstrainedLQ-v0", {"system": "nonlinear"}, 3),
        "lqr": ("ioc_envs/LQR-v0", {}, 2),
        "pendulum": ("ioc_envs/Pendulum-v0", {"horizon": 60, "tail_seconds": 5.0, "initial_spread": 0.5}, 2)}
SYSTEMS = (*ENVS, "user")

#: where a method is exact on noise-free data of its model class, the θ it must return:
#: ``None`` for the truth, else a function of the truth (an identified set's least-norm member)
EXACT = {
    **{(m, s): None for m in ("kkt-relaxed", "kkt-ml", "kkt-ml-x0", "shortest-path", "kkt-finite-horizon")
       for s in ("lq-linear", "lq-nonlinear", "user")},                     # finite horizon (P2-2), P1-12
    ("riccati-convex", "lqr"): None, ("riccati-ml", "lqr"): None,         # ch. IV (13), (14): u = Kx exactly
    ("maxent-local", "user"): None,        # no active constraint: the Laplace approximation (9) is exact
    # P1: the end-point multiplier makes windows of the infinite-horizon plan exact; the torque
    # bound is identified (P1-11); Q12 is not determined (its least-norm member is returned)
    ("shortest-path", "pendulum"): lambda theta: pendulum_least_norm_theta(theta[0], theta[3]),
}
#: the data are optimal to the forward solver's certificate (relative KKT residual <= 1e-8 for the
#: NLP backend, round-off for the QP); the estimators' least squares amplify that by their
#: conditioning (about 1e2 here, 1e4 on the pendulum's 0.01 s steps, cf. test_shortest_path)
RECOVERY = {"pendulum": 1e-4}
RECOVERY_DEFAULT = 1e-6
#: documented limits of approximate methods: (estimator, system) -> (status, words of the reason,
#: words of the module docstring that describe the case).  maxent-sampled's Gauss prior (10)
#: holds the reward's scale where the samples cannot resolve the u^2 weight that the
#: normalisation fixes (user pendulum: weights 10 : 1 : 0.001), and (10) has no constraints
#: while the pendulum's demonstrations sit on the torque bound the spec does not state
KNOWN_FAILURES = {("maxent-sampled", "user"): ("failed", "zero weight", "damped pendulum"),
                  ("maxent-sampled", "pendulum"): ("failed", "zero weight", "Pendulum-v0")}
#: pairs that take more than ~20 s (DAgger queries the infinite-horizon expert at every step)
SLOW = {("dagger", "pendulum"), ("ml-finite-horizon", "user"), ("ml-finite-horizon", "pendulum"),
        ("guided-cost", "pendulum"), ("feature-matching", "pendulum")}


@functools.lru_cache(maxsize=None)
def system(key: str):
    """(spec, noise-free demonstrations, true theta, oracle for interactive estimators)."""
    if key == "user":
        return damped_pendulum(), tuple(damped_pendulum_demos()), PENDULUM_THETA, None
    env_id, kwargs, n = ENVS[key]
    return (ioc_envs.spec(env_id, **kwargs), tuple(ioc_envs.demonstrations(env_id, n, seed=0, **kwargs)),
            ioc_envs.truth(env_id, **kwargs)["theta"], ioc_envs.expert(env_id, **kwargs))


def _pairs():
    for name in methods.names():
        for key in SYSTEMS:
            marks = [pytest.mark.slow] if (name, key) in SLOW else []
            yield pytest.param(name, key, marks=marks, id=f"{name}-{key}")


@pytest.mark.parametrize(("name", "key"), list(_pairs()))
def test_supported_means_fitted_admissible_and_exact_where_claimed(name, key):
    spec, demos, truth, oracle = system(key)
    cls = methods.get(name)
    estimator = methods.make(name, **SMALL.get(name, {}))
    kwargs = {"oracle": oracle} if cls.interactive else {}
    if not cls.supports(spec):
        reason = cls.unsupported_reason(spec)
        assert isinstance(reason, str) and name in reason and len(reason) > 40   # says what and why
        with pytest.raises(UnsupportedProblemError):
            estimator.fit(spec, list(demos), seed=0, **kwargs)
        assert (name, key) not in EXACT, f"{name} refuses {key}, where it should be exact"
        return
    result = estimator.fit(spec, list(demos), seed=0, **kwargs)
    if (name, key) in KNOWN_FAILURES:
        status, reason, documented = KNOWN_FAILURES[(name, key)]
        assert result.status == status and reason in result.diagnostics["error"] and "theta" not in result.params
        assert documented in sys.modules[cls.__module__].__doc__
        return
    assert result.ok, f"{name} on {key}: {result.status} {result.diagnostics.get('error', '')}"
    assert result.params or result.policy is not None
    if "theta" in result.params:
        assert spec.inadmissibility(result.theta) is None
    if (name, key) in EXACT:
        target = EXACT[(name, key)]
        expected = truth if target is None else target(truth)
        assert parameter_error(result.theta, expected) <= RECOVERY.get(key, RECOVERY_DEFAULT)


def test_the_user_system_is_nonlinear_with_a_terminal_cost():
    spec = system("user")[0]
    assert "linear-dynamics" not in spec.properties and spec.terminal_features is not None
    assert len(system("user")[1]) == 5
