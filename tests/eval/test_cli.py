"""The ioc-bench command."""

import json

import pytest

from eval import reproduce, tasks
from eval.cli import main
from methods import registry
from tests.eval.estimators import Hangs, Raises
from tests.eval.test_cli_process import one_run_store, path_cases

SWEEP = """\
name: cli-demo
tasks: [lq-linear-clean, lq-linear-noisy]
methods: [kkt-relaxed]
seeds: 3
"""


def test_listings_json(capsys):
    assert main(["envs", "--json"]) == 0
    envs = {e["id"] for e in json.loads(capsys.readouterr().out)}
    assert {"ioc_envs/ConstrainedLQ-v0", "ioc_envs/LQR-v0"} <= envs
    assert main(["methods", "--json"]) == 0
    assert "kkt-relaxed" in [m["name"] for m in json.loads(capsys.readouterr().out)]
    assert main(["tasks", "--json"]) == 0
    tasks = {t["name"]: t for t in json.loads(capsys.readouterr().out)}
    assert tasks["lq-nonlinear-noisy"]["env_kwargs"] == {"system": "nonlinear"}
    assert tasks["lq-nonlinear-noisy"]["sigma_u"] == 0.01
    assert tasks["lq-nonlinear-noisy"]["demonstrator"] == "exact"
    assert tasks["lq-nonlinear-misspecified"]["demonstrator"] == "misspecified"
    assert main(["tasks"]) == 0
    listing = capsys.readouterr().out
    assert "lq-linear-clean" in listing and "| demonstrator |" in listing and "misspecified" in listing


def test_help_on_every_subcommand(capsys):
    for cmd in ("envs", "methods", "tasks", "sweep", "table", "report", "reproduce", "quick"):
        with pytest.raises(SystemExit) as info:
            main([cmd, "--help"])
        assert info.value.code == 0
        assert f"usage: ioc-bench {cmd}" in capsys.readouterr().out


def test_sweep_table_report(tmp_path, sweep_file, capsys):
    store = str(tmp_path / "r.sqlite")
    assert main(["sweep", str(sweep_file(SWEEP)), "--store", store, "--workers", "2", "--no-progress"]) == 0
    assert "6 computed (6 optimal)" in capsys.readouterr().out
    assert main(["sweep", str(sweep_file(SWEEP)), "--store", store, "--no-progress"]) == 0
    assert "6 already stored, 0 computed" in capsys.readouterr().out
    assert main(["table", "--store", store, "--task", "lq-linear-noisy", "--format", "csv"]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert lines[0].startswith("method,task,task_version,data_kind,metric")
    assert lines[1].startswith("kkt-relaxed,lq-linear-noisy,2,demonstrations,input_error,3,3")
    assert main(["table", "--store", store, "--metric", "regret", "--out", str(tmp_path / "t.tex"),
                 "--format", "latex"]) == 0
    assert "tabular" in (tmp_path / "t.tex").read_text()
    assert main(["report", "--store", store, "--out", str(tmp_path / "rep"), "--reps", "200"]) == 0
    assert (tmp_path / "rep" / "report.html").is_file() and "wrote" in capsys.readouterr().out


def test_errors_are_reported_not_raised(tmp_path, sweep_file, capsys):
    bad = sweep_file("tasks: [lq-linear-clean]\nmethods: [nope]\nseeds: 1\n", "bad.yaml")
    assert main(["sweep", str(bad), "--store", str(tmp_path / "x.sqlite")]) == 2
    assert "bad.yaml:2: methods[0]: unknown method 'nope'" in capsys.readouterr().err
    assert main(["table", "--store", str(tmp_path / "missing.sqlite")]) == 2
    assert "no results store" in capsys.readouterr().err
    assert main(["reproduce", "no-such-recipe"]) == 2
    assert "unknown recipe" in capsys.readouterr().err
    assert main(["sweep", str(sweep_file(SWEEP)), "--store", str(tmp_path / "y.sqlite"), "--address", "x"]) == 2
    assert "Ray backend only" in capsys.readouterr().err


def test_unusable_paths_are_one_line_errors(tmp_path, capsys):
    for words, args in path_cases(tmp_path, one_run_store(tmp_path / "r.sqlite")).items():
        assert main(list(args)) == 2, args
        err = capsys.readouterr().err
        assert err.startswith("ioc-bench: error: ") and words in err and len(err.splitlines()) == 1, err


def test_listings_read_as_plain_text(capsys):
    assert main(["envs", "--json"]) == 0
    envs = {e["id"]: e for e in json.loads(capsys.readouterr().out)}
    lqr, lq = envs["ioc_envs/LQR-v0"], envs["ioc_envs/ConstrainedLQ-v0"]
    assert lqr["constraints"] == [] and not {"box-constraints", "linear-constraints"} & set(lqr["properties"])
    assert lq["constraints"] == ["input bounds"] and "box-constraints" in lq["properties"]   # |u| <= 1 (P2 §6.1)
    assert main(["methods"]) == 0
    listing = capsys.readouterr().out
    assert "``" not in listing and ":class:" not in listing and "data_kind" not in listing
    assert "Finite-horizon KKT IOC: ShortestPath with ν = 0" in listing and "(imitation BC)" in listing
    with pytest.raises(SystemExit):
        main(["report", "--help"])
    text = " ".join(capsys.readouterr().out.split())
    assert "95% stratified-bootstrap" in text and "%%" not in text


def recipe(out, *, trials=None, store=None, workers=1):
    """A reproduction recipe for the test: writes one file that records its arguments."""
    path = out / "args.json"
    path.write_text(json.dumps({"trials": trials, "store": str(store), "workers": workers}))
    return [path]


def test_reproduce_dispatches_to_the_recipe(tmp_path, monkeypatch, capsys):
    monkeypatch.setitem(reproduce.RECIPES, "test-recipe", f"{__name__}:recipe")
    out = tmp_path / "out"
    assert main(["reproduce", "test-recipe", "--trials", "7", "--out", str(out), "--store",
                 str(tmp_path / "s.sqlite"), "--workers", "1"]) == 0
    assert json.loads((out / "args.json").read_text()) == {"trials": 7, "store": str(tmp_path / "s.sqlite"),
                                                           "workers": 1}
    assert "args.json" in capsys.readouterr().out


def test_quick_runs_the_declared_cost_classes_and_survives_broken_and_hanging_estimators(tmp_path, monkeypatch,
                                                                                          capsys):
    import eval.quick

    # the built-ins but kkt-relaxed and bc declare no class here: left out, saying so (keeps the test short)
    monkeypatch.setattr(eval.quick, "COST_CLASSES", {"kkt-relaxed": "fast", "bc": "slow"})
    monkeypatch.setitem(registry._BUILTIN, "test-unloadable", "no_such_module_xyz:Estimator")
    for cls in (Hangs, Raises):
        registry.register(cls)
    args = ["quick", "--store", str(tmp_path / "q.sqlite"), "--out", str(tmp_path / "q"), "--seeds", "2",
            "--time-limit", "4", "--no-progress"]
    assert main(args) == 0
    out = capsys.readouterr().out
    assert "left out test-unloadable: cannot be loaded" in out and "left out bc: cost class 'slow'" in out
    assert "left out feature-matching: declares no cost class" in out
    table = out[out.index("| method"):out.index("leaderboard:")]
    # every quick task of demonstrations x 2 seeds (not the pendulum, not the driving-log quick task)
    n_runs = 2 * sum(t.quick and t.data_kind == "demonstrations" for t in tasks.all_tasks())
    for label in ("kkt-relaxed", "test-raises", "test-hangs"):
        assert f"| {label} |" in table
    assert table.count(f"0/{n_runs}") == 2 and f"{n_runs}/{n_runs}" in table   # the two broken ones fail
    page = (tmp_path / "q" / "report.html").read_text()
    assert "lq-nonlinear-noisy" in page and "Left out of this quick run: bc (cost class" in page
    assert main(args) == 0                     # the same table again, nothing computed
    again = capsys.readouterr().out
    assert f"{3 * n_runs} already stored, 0 computed" in again and again[again.index("| method"):again.index("leaderboard:")] == table
    assert main([*args, "--classes", "fast,huge"]) == 2
    assert "unknown cost class(es) ['huge']" in capsys.readouterr().err
