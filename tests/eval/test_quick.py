"""The estimator set of ``ioc-bench quick`` comes from declared cost classes, not from timings."""

import dataclasses
from typing import ClassVar

import pytest

from eval import quick
from ioc_envs import ConfigError
from methods import registry
from methods.kkt_relaxed import KKTRelaxed


def test_every_built_in_estimator_has_a_measured_cost_class():
    assert set(quick.COST_CLASSES) == set(registry._BUILTIN)
    assert set(quick.COST_CLASSES.values()) <= set(quick.COST_LIMITS)
    assert set(quick.QUICK_CLASSES) < set(quick.COST_LIMITS)


def test_cost_classes_of_seconds_and_declarations():
    limits = list(quick.COST_LIMITS.items())
    assert [quick.cost_class_of(0.0), quick.cost_class_of(limits[0][1]), quick.cost_class_of(limits[0][1] * 1.01),
            quick.cost_class_of(1e9)] == ["fast", "fast", "medium", "slow"]

    @dataclasses.dataclass
    class Declared(KKTRelaxed):
        name: ClassVar[str] = "test-declared"
        cost_class: ClassVar[str] = "slow"

    @dataclasses.dataclass
    class Wrong(KKTRelaxed):
        name: ClassVar[str] = "test-wrong"
        cost_class: ClassVar[str] = "instant"

    assert quick.cost_class("test-declared", Declared) == "slow"         # the attribute beats the table
    assert quick.cost_class("kkt-relaxed", KKTRelaxed) == quick.COST_CLASSES["kkt-relaxed"]
    assert quick.cost_class("test-unknown", type("Plain", (), {})) is None
    with pytest.raises(ConfigError, match="cost class 'instant'"):
        quick.cost_class("test-wrong", Wrong)


def test_an_estimator_no_quick_task_can_take_is_left_out_for_that_reason_whatever_its_class():
    tasks = [t for t in quick.task_registry.all_tasks() if t.quick]
    chosen, excluded = quick._choose(tasks, ("fast", "medium", "slow"))
    assert excluded["ratings-reward"] == "supports none of the quick tasks"            # ratings data
    assert "kalman-inverse-iii" in {entry.label for entry in chosen}          # driving-driver3-task1-quick
    assert "kkt-ml" in {entry.label for entry in chosen}


def test_quick_runs_every_data_kind_through_the_pool_and_prints_a_table_per_primary_metric(tmp_path, monkeypatch):
    """The driving-log quick task has no expert reference (its metrics score the fit itself): the pool
    must not compute one (it raised AttributeError there), and its P4 error gets its own table."""
    monkeypatch.setattr(quick, "COST_CLASSES", {"kkt-relaxed": "fast", "kalman-inverse-iii": "fast"})
    result = quick.quick(tmp_path / "q.sqlite", tmp_path / "q", seeds=1, progress=False, echo=lambda _: None)
    first, second = result.table.split("\n\n| method")[0], result.table.split("P4 parameter error")[1]
    assert first.startswith("P2-19 input error (input_error)") and "driving" not in first
    row = next(line for line in second.splitlines() if line.startswith("| kalman-inverse-iii |"))
    cell = row.split("|")[2].strip()
    assert 0 < float(cell.split()[0]) < float("inf")       # a computed parameter error, not a failure
    assert "| kalman-inverse-iii |" not in result.table.split("P4 parameter error")[0]
    page = result.html.read_text()       # the leaderboard ranks each set by its own primary metric
    assert "Ranked by P2-19 input error (6 tasks)" in page and "Ranked by P4 parameter error (1 tasks)" in page
    assert "IQM P4 parameter error" in page and "IQM P2-19 input error" in page
