"""The driving-log tasks of DrivingTrack-v0 (P4): data, scoring by parameter recovery, a runner run."""

import numpy as np
import pytest

import ioc_envs
import methods
from eval import tasks
from eval.evaluate import evaluate
from eval.runs import RunSpec, execute
from eval.sweep_config import MethodEntry


def small(name="driving-driver3-task2"):
    """The registered task with 3-minute drives (same recipe otherwise)."""
    task = tasks.get(name)
    kwargs = {**task.kwargs, "minutes": 3.0}
    return type(task)(name=f"{task.name}-small", env_id=task.env_id, env_kwargs=kwargs,
                      demonstrator=task.demonstrator)


def test_driving_tasks_are_registered():
    names = [n for n in tasks.names() if n.startswith("driving-") and not n.endswith("-quick")]
    assert len(names) == 11 and "driving-misspecified-task1" in names
    for name in names:
        task = tasks.get(name)
        assert task.data_kind == "driving-log" and not task.quick
        assert task.primary_metric == "driving_param_error" and "profile_error" in task.metrics
        assert task.version == 2
    quick = tasks.get("driving-driver3-task1-quick")
    assert quick.quick and quick.kwargs["minutes"] == 3.0 and "profile_error" not in quick.metrics
    assert tasks.get("driving-driver2-task2").kwargs == {"driver": "driver2", "traffic": "table-p4-2", "minutes": 15.0}


def test_data_are_seeded_and_shared():
    task = small()
    a, b, c = task.data(0), task.data(0), task.data(1)
    np.testing.assert_array_equal(a[0].inputs, b[0].inputs)
    assert not np.array_equal(a[0].inputs, c[0].inputs)
    assert tasks.get("driving-driver3-task1").unsupported_reason(methods.get("kkt-relaxed")) is not None
    assert tasks.get("driving-driver3-task1").unsupported_reason(methods.get("kalman-inverse-ii")) is None


def test_scores_are_the_relative_errors_against_table_p4_3():
    task = small()
    result = methods.make("kalman-inverse-ii").fit(task.spec(), task.data(0), seed=0)
    metrics, details = evaluate(result, task, seed=0)
    truth = ioc_envs.truth(task.env_id, **task.kwargs)
    Q, R = result.params["Q"], result.params["R"]
    cov = np.sqrt(np.sum((Q - truth["Q"]) ** 2) + np.sum((R - truth["R"]) ** 2)) / np.sqrt(
        np.sum(truth["Q"] ** 2) + np.sum(truth["R"] ** 2))
    names = ("s", "n_c", "d_min", "t_s")
    th_hat, th = np.array([result.params[n] for n in names], float), np.array([truth[n] for n in names], float)
    req = np.linalg.norm(th_hat - th) / np.linalg.norm(th)
    assert metrics["covariance_error"] == pytest.approx(cov) and metrics["requirement_param_error"] == pytest.approx(req)
    assert metrics["driving_param_error"] == pytest.approx((cov + req) / 2)
    assert "plan_failures" not in metrics and details["mode"] == "policy"


def test_a_runner_run():
    task = small("driving-misspecified-task1")
    record = execute(RunSpec(task, MethodEntry.resolve("kalman-inverse-iii"), seed=0))
    assert record.status == "optimal", record.error
    assert set(record.metrics) == {"driving_param_error", "covariance_error", "requirement_param_error",
                                   "profile_error"}
    assert 0 < record.metrics["profile_error"] < 1
    assert record.data_used["driving_logs"] == 1 and record.data_used["transitions"] == 360


@pytest.mark.slow
def test_profile_error_prefers_each_drivers_own_planner():
    """The planners of Driver 2 (slowest, Table P4-5) and Driver 3 (fastest) with their true
    parameters: each drives closer to its own driver than to the other (the personalisation of
    P4 Figures P4-6, P4-7), through the metric's own path."""
    from eval.evaluate import Evaluation, _profile_error
    from ioc_envs.envs.driving.drivers import DRIVERS
    from ioc_envs.envs.driving.requirements import Requirements
    from ioc_envs.envs.driving.track import oval
    from methods.kalman_inverse.policy import PlannerPolicy

    errors = {}
    for driver in ("driver2", "driver3"):
        task = tasks.get(f"driving-{driver}-task1")
        task = type(task)(name=f"{task.name}-small", env_id=task.env_id, env_kwargs={**task.kwargs, "minutes": 5.0})
        for planner in ("driver2", "driver3"):
            result = methods.FittedResult(planner, task.spec(), {}, "optimal",
                                          policy=PlannerPolicy(DRIVERS[planner], Requirements(oval()), seed=0))
            errors[(driver, planner)] = _profile_error(Evaluation(result, task, None, seed=0))
    assert errors[("driver2", "driver2")] < errors[("driver2", "driver3")]
    assert errors[("driver3", "driver3")] < errors[("driver3", "driver2")]
