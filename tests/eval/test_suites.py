"""The built-in tasks (eval/suites): misspecified demonstrations are outside the model class.

A consistent estimator recovers the truth from noise-free demonstrations of the exact expert
and cannot from noise-free demonstrations of the misspecified demonstrator of the same env and
seed: no member of its family explains them.  Both halves are checked against the estimator's
problem solved again here, from its statement, by another solver
(:mod:`tests.eval.references`): on exact data that reference returns the truth (or its
least-norm equivalent) with a zero residual; on misspecified data its minimal residual is far
from zero — the data are optimal for no member of the family — and the estimator returns the
reference's (wrong) parameters, so its parameter error is the reference's.
"""

import numpy as np
import pytest

import eval.tasks as tasks
import methods
from eval.metrics import parameter_error
from tests.eval import references
from tests.methods.test_shortest_path import RECOVERY_RTOL, least_norm_truth

#: data are explained by a member of the family iff the reference's minimal relative residual is at
#: the level of the demonstrators' optimality certificates (relative KKT residuals ~1e-8 at worst,
#: tests/methods/test_shortest_path.py; the polished QP/NLP plans of ConstrainedLQ-v0 and the
#: closed-loop LQR gain are exact to round-off, ~1e-13)
EXPLAINED = 1e-8


def _kkt_relaxed(task, data):
    spec = task.spec()
    theta, residual = references.di_kkt_relaxed([(spec.states(d)[0], spec.inputs(d)) for d in data],
                                                task.kwargs.get("system", "linear"))
    return theta, residual, None


def _riccati_ml(task, data):
    spec = task.spec()
    theta, residual = references.riccati_ml(np.vstack([spec.states(d)[:-1] for d in data]),
                                            np.vstack([spec.inputs(d) for d in data]))
    return theta, residual, None


def _shortest_path(task, data):
    (demo,) = data
    spec = task.spec()
    theta, Lambda, residual, scale = references.pendulum_shortest_path(spec.states(demo), spec.inputs(demo))
    return theta, residual, Lambda / scale      # the scaled measure the threshold applies to


#: agreement of an estimator with its reference on the same data (both solve one convex or smooth
#: problem): kkt-relaxed and the reference are exact bounded least squares (round-off: 1e-10);
#: riccati-ml and scipy's least squares stop at their tolerances on a smooth problem (1e-6, as in
#: tests/methods/test_riccati.py); shortest-path runs Clarabel (accuracy 1e-8) on a problem of
#: condition number ~1e4, hence RECOVERY_RTOL (tests/methods/test_shortest_path.py)
AGREE = {"kkt-relaxed": {"atol": 1e-10}, "riccati-ml": {"atol": 1e-6}, "shortest-path": {"rtol": RECOVERY_RTOL}}

#: (exact task, misspecified task, a consistent estimator, its reference, the truth it recovers, seeds)
CASES = [("lq-linear-clean", "lq-linear-misspecified", "kkt-relaxed", _kkt_relaxed, None, range(4)),   # P2 §6.2
         ("lq-nonlinear-clean", "lq-nonlinear-misspecified", "kkt-relaxed", _kkt_relaxed, None, range(4)),
         ("lqr-clean", "lqr-misspecified", "riccati-ml", _riccati_ml, None, range(2)),             # ch. IV (13)
         # the cross term Q12 is unidentified on a shortest path (methods.shortest_path): the
         # least-norm member of the identified set is what it must return (P1-12)
         ("pendulum-clean", "pendulum-misspecified", "shortest-path", _shortest_path, least_norm_truth(10.0, 1.0),
          range(1))]


@pytest.mark.parametrize("exact, misspecified, method, reference, recovered, seeds", CASES, ids=[c[1] for c in CASES])
def test_misspecified_data_are_outside_the_estimators_model_class(exact, misspecified, method, reference, recovered,
                                                                  seeds):
    for name in (exact, misspecified):
        task = tasks.get(name)
        truth = task.env_params().true_theta()
        for seed in seeds:
            data = task.data(seed)
            result = methods.make(method).fit(task.spec(), data, seed=0)
            assert result.ok
            theta, residual, Lambda = reference(task, data)
            np.testing.assert_allclose(result.theta, theta, **AGREE[method])
            if name == exact:            # inside the model class: the truth, explained exactly
                assert residual < EXPLAINED
                np.testing.assert_allclose(theta, truth if recovered is None else recovered, **AGREE[method])
                np.testing.assert_allclose(result.theta, truth if recovered is None else recovered,
                                           **({"atol": 1e-9} if recovered is None else {"rtol": RECOVERY_RTOL}))
            else:                        # outside: no member explains the data, the estimate is biased
                assert residual > EXPLAINED, (name, seed, residual)
                # |pe(a) - pe(b)| <= sin(angle(a, b)) <= ||a - b|| / ||a|| (pe measures the distance
                # of the truth from the line through the estimate)
                bound = np.linalg.norm(result.theta - theta) / np.linalg.norm(result.theta) + 1e-15
                assert abs(parameter_error(result.theta, truth) - parameter_error(theta, truth)) <= bound
            if Lambda is not None:       # it identifies the candidates the reference's Lambda_j select (P1-11)
                threshold = methods.get(method).threshold
                assert all(lam > 10 * threshold or lam < threshold / 10 for lam in Lambda)   # a clear decision
                u = task.spec().inputs(data[0])
                expected = [label for label, lam in zip((f"u0 <= {u.max():g}", f"u0 >= {u.min():g}"), Lambda)
                            if lam >= threshold]
                assert list(result.identified_labels) == expected
