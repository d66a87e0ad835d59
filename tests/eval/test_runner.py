"""The sweep runner: resume after SIGKILL, recorded failures, determinism across backends."""

import os
import signal
import sqlite3
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

import eval.tasks as tasks
import ioc_envs
import methods
from eval.runner import plan_runs, run_sweep
from eval.runs import RunSpec, execute
from eval.store import Store
from eval.sweep_config import MethodEntry, parse_sweep
from methods import OK_STATUSES

ROOT = Path(__file__).resolve().parents[2]

FAILURES = """\
tasks: [lq-linear-clean, lq-nonlinear-noisy]
methods: [kkt-relaxed, {name: tests.eval.estimators:Misbehaves, label: raises, config: {mode: raise}},
          {name: tests.eval.estimators:Misbehaves, label: hangs, config: {mode: hang}},
          {name: tests.eval.estimators:Misbehaves, label: fails, config: {mode: fail}},
          {name: tests.eval.estimators:Misbehaves, label: crashes, config: {mode: crash}}]
seeds: 2
time_limit: 5.0
"""   # ample for kkt-relaxed on a loaded machine; the hangs sleep an hour

DETERMINISM = ("tasks: [lq-linear-noisy, lq-nonlinear-noisy]\nseeds: 3\nmethods: [kkt-relaxed, "
               "tests.eval.estimators:NoisyTheta, tests.eval.estimators:LeastSquaresPolicy]\n")

RESUME = """\
tasks: [lq-linear-noisy, lq-linear-clean]
methods:
  - name: tests.eval.estimators:SlowKKT
    config: {sleep: 0.1}
  - kkt-relaxed
seeds: 10
"""


def _numbers(path) -> dict:
    with Store(path, create=False) as store:
        return {r.key: (r.task, r.label, r.seed, r.status, r.metrics, r.params, r.details.get("input_error"))
                for r in store.records()}


def test_failures_are_recorded_and_the_sweep_goes_on(tmp_path):
    sweep = parse_sweep(FAILURES)
    summary = run_sweep(sweep, tmp_path / "s.sqlite", workers=2, progress=False)
    assert summary.computed == summary.runs == 20
    with Store(tmp_path / "s.sqlite") as store:
        by_label = {}
        for r in store.records():
            by_label.setdefault(r.label, set()).add(r.status)
            if not r.ok:
                assert r.error and not r.metrics
        assert by_label == {"kkt-relaxed": {"optimal"}, "raises": {"error"}, "hangs": {"timeout"},
                            "fails": {"failed"}, "crashes": {"crashed"}}
        raised = store.records(labels=["raises"])[0]
        assert "deliberate failure in fit" in raised.error and "Traceback" in raised.error
        hung = store.records(labels=["hangs"])[0]
        assert hung.run_seconds >= 5.0 and "time limit" in hung.error
    # a second pass computes nothing; --retry-failed recomputes exactly the runner's failures
    assert run_sweep(sweep, tmp_path / "s.sqlite", workers=2, progress=False).computed == 0
    retried = run_sweep(sweep, tmp_path / "s.sqlite", workers=2, progress=False, retry_failed=True, time_limit=0.5)
    assert retried.computed == 12 and dict(retried.statuses) == {"error": 4, "timeout": 4, "crashed": 4}


def test_same_numbers_with_one_and_two_workers(tmp_path):
    sweep = parse_sweep(DETERMINISM)
    for workers in (1, 2):
        run_sweep(sweep, tmp_path / f"w{workers}.sqlite", workers=workers, progress=False)
    one, two = _numbers(tmp_path / "w1.sqlite"), _numbers(tmp_path / "w2.sqlite")
    assert len(one) == 18 and one == two
    assert all(v[3] in OK_STATUSES for v in one.values())
    # the seeded estimator really depends on the seed, so equality is not vacuous
    thetas = {tuple(v[5]["theta"].values()) for v in one.values() if v[1].endswith("NoisyTheta")}
    assert len(thetas) == 3


@pytest.mark.slow
def test_every_fast_estimator_gives_the_same_numbers_with_one_and_two_workers(tmp_path):
    """The sweep of issue 12 item 6 (there feature-matching differed in 10 of 45 runs): the runs of
    each worker follow other estimators' runs in another order, so leaked state would show."""
    from eval.quick import COST_CLASSES

    fast = sorted(name for name, cost in COST_CLASSES.items()
                  if cost == "fast" and methods.get(name).data_kind == "demonstrations")   # these tasks' kind
    sweep = parse_sweep(f"tasks: [lq-linear-noisy, lq-nonlinear-noisy, lqr-noisy]\nseeds: 2\nmethods: {fast}\n")
    for workers in (1, 2):
        run_sweep(sweep, tmp_path / f"w{workers}.sqlite", workers=workers, progress=False)
    one, two = _numbers(tmp_path / "w1.sqlite"), _numbers(tmp_path / "w2.sqlite")
    assert len(one) == len(plan_runs(sweep)[0]) and {v[1] for v in one.values()} == set(fast)
    assert sorted(k for k in one if one[k] != two[k]) == []


@pytest.mark.slow
def test_ray_gives_the_same_numbers(tmp_path):
    pytest.importorskip("ray")
    sweep = parse_sweep(DETERMINISM)
    run_sweep(sweep, tmp_path / "local.sqlite", workers=2, progress=False)
    run_sweep(sweep, tmp_path / "ray.sqlite", backend="ray", workers=2, progress=False)
    assert _numbers(tmp_path / "local.sqlite") == _numbers(tmp_path / "ray.sqlite")


def _count(path) -> int:
    try:
        with sqlite3.connect(f"file:{path}?mode=ro", uri=True, timeout=5) as db:
            return db.execute("SELECT COUNT(*) FROM runs").fetchone()[0]
    except sqlite3.OperationalError:  # not created yet
        return 0


def test_sigkill_mid_sweep_then_resume(tmp_path, sweep_file):
    config = sweep_file(RESUME)
    sweep = parse_sweep(RESUME)
    total = len(plan_runs(sweep)[0])
    killed = tmp_path / "killed.sqlite"
    proc = subprocess.Popen([sys.executable, "-m", "eval.cli", "sweep", str(config), "--store", str(killed),
                             "--workers", "2", "--no-progress"], cwd=ROOT, stdout=subprocess.DEVNULL,
                            stderr=subprocess.DEVNULL, start_new_session=True)
    try:
        deadline = time.monotonic() + 60
        while _count(killed) < 5 and proc.poll() is None and time.monotonic() < deadline:
            time.sleep(0.01)
        os.kill(proc.pid, signal.SIGKILL)  # the sweep process only; its workers die with it
    finally:
        proc.wait()
    at_kill = _count(killed)
    assert 5 <= at_kill < total, "the sweep was not interrupted part-way"
    summary = run_sweep(sweep, killed, workers=2, progress=False)
    assert summary.stored_before == at_kill and summary.computed == total - at_kill
    run_sweep(sweep, tmp_path / "clean.sqlite", workers=2, progress=False)
    resumed, clean = _numbers(killed), _numbers(tmp_path / "clean.sqlite")
    assert len(resumed) == total and resumed == clean
    with sqlite3.connect(killed) as db:  # exactly once: one row per key, no duplicates
        assert db.execute("SELECT COUNT(*), COUNT(DISTINCT key) FROM runs").fetchone() == (total, total)


def test_a_budget_stops_the_sweep_and_the_next_call_finishes_it(tmp_path):
    sweep = parse_sweep("tasks: [lq-linear-clean]\nseeds: 30\n"
                        "methods: [{name: tests.eval.estimators:SlowKKT, config: {sleep: 0.2}}]\n")
    first = run_sweep(sweep, tmp_path / "s.sqlite", progress=False, budget=2.5)  # room for a loaded machine
    assert first.computed > 0 and first.not_run > 0 and first.computed + first.not_run == 30
    with Store(tmp_path / "s.sqlite") as store:
        assert len(store) == first.computed and all(r.ok for r in store.records())
    second = run_sweep(sweep, tmp_path / "s.sqlite", progress=False)
    assert second.computed == first.not_run and second.not_run == 0


def test_interactive_estimators_get_the_task_expert(tmp_path):
    sweep = parse_sweep("tasks: [lq-linear-noisy, lq-nonlinear-clean]\nseeds: 1\n"
                        "methods: [tests.eval.estimators:AsksExpert]\n")
    run_sweep(sweep, tmp_path / "s.sqlite", progress=False)
    with Store(tmp_path / "s.sqlite") as store:
        records = store.records()
    assert len(records) == 2 and all(r.ok and r.details["mode"] == "policy" for r in records)
    assert all(r.metrics["input_error"] < 1e-9 for r in records)  # it replays the right expert


def test_unsupported_pairs_are_skipped(tmp_path):
    sweep = parse_sweep("tasks: [lq-linear-clean, lq-nonlinear-clean]\n"
                        "methods: [tests.eval.estimators:LinearOnly]\nseeds: 2\n")
    summary = run_sweep(sweep, tmp_path / "s.sqlite", progress=False)
    assert summary.computed == 2 and len(summary.skipped) == 1
    task, label, reason = summary.skipped[0]
    assert task == "lq-nonlinear-clean" and "linear-dynamics" in reason


def test_a_run_stores_theta_by_parameter_name_and_its_task_version():
    task = tasks.get("lq-linear-clean")
    record = execute(RunSpec(task, MethodEntry.resolve("kkt-relaxed"), seed=0))
    assert record.ok and record.task_version == task.version == 2
    theta = record.params["theta"]
    assert list(theta) == list(task.spec().param_names)
    np.testing.assert_allclose(list(theta.values()), ioc_envs.truth(task.env_id, **task.kwargs)["theta"], atol=1e-9)


def test_a_run_records_the_cpu_seconds_of_its_fit_apart_from_wall_time():
    task = tasks.get("lq-linear-clean")
    record = execute(RunSpec(task, MethodEntry.resolve("tests.eval.estimators:SlowKKT", config={"sleep": 0.3}), seed=0))
    cpu = record.details["fit_cpu_seconds"]
    assert record.ok and 0 < cpu < record.fit_seconds - 0.25   # the 0.3 s asleep took no CPU
