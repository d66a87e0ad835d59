"""The ratings tasks of GaitSettings-v0 (P3): registration, scores against their definitions, a runner run."""

import numpy as np
import pytest

import ioc_envs
import methods
from eval import gait_trials, tasks
from eval.evaluate import evaluate
from eval.suites import gait
from ioc_envs import ConfigError, Ratings

SPEC = "ioc_envs/GaitSettings-v0"


def quadratic_ratings(n, seed):
    """Good/bad ratings of a known concave quadratic reward of 12 features per phase, with settings
    that are a known linear map of the features (so the steady-state model has a known answer)."""
    rng = np.random.default_rng(seed)
    x = rng.standard_normal((n, 48))
    reward = np.stack([-(x[:, 12 * j:12 * j + 3] ** 2).sum(1) + x[:, 12 * j + 3] for j in range(4)], 1)
    labels = 1 + (reward > np.median(reward, axis=0)).astype(int)
    lo, hi = ioc_envs.spec(SPEC).state_bounds
    settings = lo + (0.5 + 0.05 * x[:, :7]) * (hi - lo)
    return Ratings(x, labels, ["therapist-1"] * n, settings, scale=2)


def test_the_gait_tasks_are_registered_with_the_p3_subjects():
    for name, primary in (("gait-ratings-model", "good_bad_error"), ("gait-closed-loop", "unreached")):
        task = tasks.get(name)
        assert task.data_kind == "ratings" and not task.quick and task.primary_metric == primary
        assert len(task.training_subjects) == 16 and len(task.test_subjects) == 10
    assert tasks.get("gait-closed-loop").unsupported_reason(methods.get("ratings-reward")) is None
    assert tasks.get("gait-closed-loop").unsupported_reason(methods.get("kkt-relaxed")) is not None
    with pytest.raises(ConfigError, match="not test subjects"):
        gait.GaitRatingsTask(name="x", env_id=SPEC, test_subjects=("train-01",))


def test_the_offline_scores_are_p3_9_and_p3_10_on_the_held_out_ratings(monkeypatch):
    held = quadratic_ratings(200, seed=1)
    monkeypatch.setattr(gait, "heldout_ratings", lambda subjects: held)
    task = tasks.get("gait-ratings-model")
    result = methods.make("ratings-reward", features="all").fit(task.spec(), quadratic_ratings(400, seed=0), seed=0)
    metrics, _ = evaluate(result, task, seed=0)
    # by hand: (P3-9) as the share of ordered (good, bad) pairs, (P3-10) as mean absolute errors
    p = result.params
    x = (held.features - p["feature_mean"]) / p["feature_std"]
    accuracy = []
    for j, phase in enumerate(("HS", "MS", "TO", "SW")):
        xj = x[:, 12 * j:12 * (j + 1)]
        r = np.array([0.5 * v @ p[f"W_{phase}"] @ v + p[f"w_{phase}"] @ v + p[f"b_{phase}"] for v in xj])
        good = held.labels[:, j] == 2
        accuracy.append(np.mean([r[g] > r[b] for g in np.flatnonzero(good) for b in np.flatnonzero(~good)]))
    assert metrics["good_bad_error"] == pytest.approx(1 - np.mean(accuracy))
    assert metrics["good_bad_error"] < 0.1                      # a concave quadratic reward is recovered
    lo, hi = task.spec().state_bounds
    predicted = x @ p["M"].T + p["m"]
    assert metrics["steady_state_error"] == pytest.approx(np.abs(predicted - (held.settings - lo) / (hi - lo)).mean())


def test_the_closed_loop_scores_count_the_trials(monkeypatch):
    rows = [{"reached": True, "adaptations": 4, "ratings_consumed": 20},
            {"reached": True, "adaptations": 7, "ratings_consumed": 32},
            {"reached": False, "adaptations": 20, "ratings_consumed": 84}]
    seen = []
    monkeypatch.setattr(gait_trials, "closed_loop_trials", lambda agent, subjects, label: seen.append(subjects) or rows)
    task = tasks.get("gait-closed-loop")
    result = methods.make("ratings-reward", features="all").fit(task.spec(), quadratic_ratings(300, seed=2), seed=0)
    metrics, _ = evaluate(result, task, seed=0)
    assert metrics == {"unreached": pytest.approx(1 / 3), "adaptations_per_trial": 5.5, "trial_ratings": 136 / 3}
    assert seen == [task.test_subjects]                         # one run of the trials for the three metrics


@pytest.mark.slow
def test_a_runner_run_on_two_training_subjects():
    from eval.runs import RunSpec, execute
    from eval.sweep_config import MethodEntry

    task = gait.GaitRatingsTask(name="gait-ratings-model-small", env_id=SPEC,
                                training_subjects=("train-01", "train-02"), test_subjects=("test-03",), metrics=("good_bad_error", "steady_state_error"))
    record = execute(RunSpec(task, MethodEntry.resolve("ratings-reward"), seed=0))
    assert record.status in ("optimal", "inaccurate"), record.error
    assert set(record.metrics) == {"good_bad_error", "steady_state_error"}
    assert 0.0 <= record.metrics["good_bad_error"] < 0.5           # better than chance on an unseen subject
    assert record.data_used["ratings"] == 2 * 32 * 4
