"""Sweep files: parsing, and errors that name the line and the key."""

import pytest

from eval.sweep_config import MethodEntry, Sweep, budget_entries, budget_point, load_sweep, parse_sweep
from ioc_envs import ConfigError

GOOD = """\
name: demo
tasks: [lq-linear-clean, lq-nonlinear-noisy]
methods:
  - kkt-relaxed
  - name: kkt-relaxed
    label: tight
    config: {active_tol: 1.0e-6}
  - tests.eval.estimators:SlowKKT
seeds: [3, 5]
time_limit: 30
"""


def test_a_valid_sweep_file(sweep_file):
    sweep = load_sweep(sweep_file(GOOD))
    assert sweep.name == "demo" and [t.name for t in sweep.tasks] == ["lq-linear-clean", "lq-nonlinear-noisy"]
    assert [m.label for m in sweep.methods] == ["kkt-relaxed", "tight", "tests.eval.estimators:SlowKKT"]
    assert sweep.methods[1].kwargs == {"active_tol": 1e-6} and sweep.seeds == (3, 5) and sweep.time_limit == 30
    assert sweep.methods[2].estimator.__name__ == "SlowKKT" and "time_limit: 30" in sweep.text
    every = parse_sweep("tasks: all\nmethods: [kkt-relaxed]\nseeds: 2\n")
    assert len(every.tasks) >= 4 and every.seeds == (0, 1) and every.time_limit == 600


T, M = "tasks: [lq-linear-clean]\n", "methods: [kkt-relaxed]\n"  # a valid first and second line


@pytest.mark.parametrize("text, expected", [
    ("tasks: [lq-linear-clean, nope]\n" + M + "seeds: 1\n", r"s\.yaml:1: tasks\[1\]: unknown task 'nope'"),
    (T + "methods:\n  - kkt-relaxed\n  - no-such-method\nseeds: 1\n",
     r"s\.yaml:4: methods\[1\]: unknown method 'no-such-method'"),
    (T + "methods:\n  - name: kkt-relaxed\n    config: {step: 1}\nseeds: 1\n",
     r"s\.yaml:4: methods\[0\]\.config: .*unknown config key"),
    (T + "methods:\n  - name: kkt-relaxed\n    config: {active_tol: -1.0}\nseeds: 1\n",
     r"s\.yaml:4: methods\[0\]\.config: .*active_tol"),
    (T + M + "seeds: five\n", r"s\.yaml:3: seeds: expected a seed count"),
    (T + M + "seeds: [1, -2]\n", r"s\.yaml:3: seeds\[1\]: expected a non-negative"),
    (T + M + "seeds: 2\ntime_limit: soon\n", r"s\.yaml:4: time_limit"),
    ("tasks: lq-linear-clean\n" + M + "seeds: 2\n", r"s\.yaml:1: tasks: expected a non-empty list"),
    (T + M + "seeds: 2\nseed_count: 3\n", r"s\.yaml:4: seed_count: unknown key"),
    (T + "methods:\n  - {name: kkt-relaxed, lable: x}\nseeds: 1\n", r"s\.yaml:3: methods\[0\]\.lable: unknown key"),
    (T + "methods:\n  - label: x\nseeds: 1\n", r"s\.yaml:3: methods\[0\]: missing required key 'name'"),
    (T + "methods: [kkt-relaxed, kkt-relaxed]\nseeds: 1\n", r"s\.yaml:1: sweep: duplicate method label"),
    (M + "seeds: 1\n", r"s\.yaml:1: sweep: missing required key 'tasks'"),
    ("- just\n- a list\n", r"s\.yaml:1: sweep: expected a mapping"),
    ("tasks: [a\nmethods: b\n", r"s\.yaml: not valid YAML"),
    (T + "methods: [no_module_here:Thing]\nseeds: 1\n", r"s\.yaml:2: methods\[0\]: cannot import"),
])
def test_bad_files_name_line_and_key(sweep_file, text, expected):
    with pytest.raises(ConfigError, match=expected):
        load_sweep(sweep_file(text, "s.yaml"))


def test_programmatic_sweeps_are_validated():
    tasks = parse_sweep(T + M + "seeds: 1\n").tasks
    entry = MethodEntry.resolve("kkt-relaxed", config={"active_tol": 1e-6})
    assert entry.label == "kkt-relaxed(active_tol=1e-06)"
    with pytest.raises(ConfigError, match="same method"):
        Sweep(tasks, [entry, MethodEntry.resolve("kkt-relaxed", "x", {"active_tol": 1e-6})], [0])
    with pytest.raises(ConfigError, match="time_limit"):
        Sweep(tasks, [entry], [0], time_limit=0)
    with pytest.raises(ConfigError, match="at least one"):
        Sweep(tasks, [entry], [])
    with pytest.raises(ConfigError, match="cannot read"):
        load_sweep("/no/such/file.yaml")


def test_budget_series_expand_to_one_entry_per_value():
    sweep = parse_sweep(T + "methods:\n  - kkt-relaxed\n  - name: gail\n    config: {n_envs: 2}\n"
                            "    budgets: {total_timesteps: [1024, 4096]}\nseeds: 1\n")
    assert [m.label for m in sweep.methods] == ["kkt-relaxed", "gail(n_envs=2) [total_timesteps=1024]",
                                                "gail(n_envs=2) [total_timesteps=4096]"]
    assert [m.kwargs for m in sweep.methods[1:]] == [{"n_envs": 2, "total_timesteps": 1024},
                                                     {"n_envs": 2, "total_timesteps": 4096}]
    assert [budget_point(m.label) for m in sweep.methods] == [
        None, ("gail(n_envs=2)", "total_timesteps", "1024"), ("gail(n_envs=2)", "total_timesteps", "4096")]
    labelled = budget_entries("bc", "n_epochs", [5, 50], label="BC")
    assert [m.label for m in labelled] == ["BC [n_epochs=5]", "BC [n_epochs=50]"] and labelled[1].kwargs == {
        "n_epochs": 50}


@pytest.mark.parametrize("budgets, expected", [
    ("[1024]", r"s\.yaml:5: methods\[0\]\.budgets: expected one configuration key"),
    ("{total_timesteps: [1024], n_envs: [2]}", r"methods\[0\]\.budgets: expected one configuration key"),
    ("{total_timesteps: []}", r"methods\[0\]\.budgets: gail: the budgets of 'total_timesteps' must be a non-empty"),
    ("{total_timesteps: [10]}", r"methods\[0\]\.budgets: gail: total_timesteps=10 is less than one PPO rollout"),
    ("{n_steps: [64]}", r"methods\[0\]\.budgets: gail: 'n_steps' is the budget and cannot also be in the"),
])
def test_bad_budget_series_name_line_and_key(sweep_file, budgets, expected):
    text = T + f"methods:\n  - name: gail\n    config: {{n_steps: 32}}\n    budgets: {budgets}\nseeds: 1\n"
    with pytest.raises(ConfigError, match=expected):
        load_sweep(sweep_file(text, "s.yaml"))
