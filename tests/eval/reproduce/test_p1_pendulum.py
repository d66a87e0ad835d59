"""The p1-pendulum recipe: Figures P1-1 and P1-2 as PNG + CSV."""

import csv

import pytest

from eval import reproduce
from eval.reproduce.p1_pendulum import ML_MAX_SECONDS, figure_p1_1, figure_p1_2


def test_recipe_is_registered():
    assert "p1-pendulum" in reproduce.names()
    assert reproduce.get("p1-pendulum").__name__ == "run"


def test_figure_p1_1_small(tmp_path):
    png, table = figure_p1_1(tmp_path, points=2)            # t_e = 0.1 s and 100 s
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    rows = {(float(r["t"]), r["method"]): r for r in csv.DictReader(table.open())}
    assert set(rows) == {(0.1, "shortest-path"), (0.1, "kkt-finite-horizon"), (0.1, "ml-finite-horizon"),
                         (100.0, "shortest-path"), (100.0, "kkt-finite-horizon")}   # ML only up to ML_MAX_SECONDS
    assert 100.0 > ML_MAX_SECONDS
    q11 = {key: float(row["Q11"]) for key, row in rows.items()}
    assert abs(q11[0.1, "shortest-path"] - 1) < 0.01 and abs(q11[100.0, "shortest-path"] - 1) < 0.01
    assert abs(q11[0.1, "kkt-finite-horizon"] - 1) > 0.1 and abs(q11[0.1, "ml-finite-horizon"] - 1) > 0.1
    assert abs(q11[100.0, "kkt-finite-horizon"] - 1) < 0.01   # the end effect vanishes on long segments


def test_figure_p1_2_small(tmp_path):
    png, table = figure_p1_2(tmp_path, points=2)            # t_i = 0 s (bound active) and 3 s
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    rows = list(csv.DictReader(table.open()))
    assert [r["method"] for r in rows[:3]] == ["shortest-path", "shortest-path[no candidates]", "kkt-finite-horizon"]
    first, last = rows[0], rows[3]
    assert first["identified"] == "u0 <= 5" and float(first["g_u"]) == 5.0 and float(first["Lambda_1"]) > 1.0
    assert last["identified"] == "" and float(last["g_u"]) < 5.0
    for row in (first, last):
        assert abs(float(row["Q11"]) - 10) < 0.2 and abs(float(row["r"]) - 1) < 0.02


@pytest.mark.slow
def test_full_recipe(tmp_path):
    paths = reproduce.get("p1-pendulum")(tmp_path, trials=4)
    assert [p.name for p in paths] == ["figure_p1_1.png", "figure_p1_1.csv", "figure_p1_2.png", "figure_p1_2.csv"]
    rows = list(csv.DictReader(paths[1].open()))
    sp = [r for r in rows if r["method"] == "shortest-path"]
    assert len(sp) == 4 and all(abs(float(r["Q11"]) - 1) < 0.01 for r in sp)
