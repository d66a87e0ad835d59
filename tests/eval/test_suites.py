"""The built-in tasks (eval/suites): misspecified demonstrations are outside the model class.

A consistent estimator recovers the truth from noise-free demonstrations of the exact expert
(parameter error ~0) and cannot from noise-free demonstrations of the misspecified
demonstrator of the same env and seed: no member of its family explains them.
"""

import pytest

import eval.tasks as tasks
import methods
from eval.metrics import parameter_error

#: (exact task, misspecified task, a consistent estimator, its tolerance on exact data, seeds)
CASES = [("lq-linear-clean", "lq-linear-misspecified", "kkt-relaxed", 1e-9, range(4)),        # P2 §6.2
         ("lq-nonlinear-clean", "lq-nonlinear-misspecified", "kkt-relaxed", 1e-9, range(4)),
         ("lqr-clean", "lqr-misspecified", "riccati-ml", 1e-9, range(2)),                    # ch. IV (13)
         # the pendulum's 0.35 % is the cross term the shortest path cannot see (methods.shortest_path)
         ("pendulum-clean", "pendulum-misspecified", "shortest-path", 1e-2, range(1))]     # P1-12


def _errors(task_name: str, method: str, seeds) -> list[float]:
    task = tasks.get(task_name)
    truth = task.env_params().true_theta()
    results = [methods.make(method).fit(task.spec(), task.data(seed), seed=0) for seed in seeds]
    assert all(r.ok for r in results)
    return [parameter_error(r.theta, truth) for r in results]


@pytest.mark.parametrize("exact, misspecified, method, tol, seeds", CASES, ids=[c[1] for c in CASES])
def test_misspecified_data_are_outside_the_estimators_model_class(exact, misspecified, method, tol, seeds):
    assert max(_errors(exact, method, seeds)) < tol
    assert min(_errors(misspecified, method, seeds)) > 0.05
