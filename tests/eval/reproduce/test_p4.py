"""The p4 recipe: Tables P4-3, P4-4, P4-5 and Figures P4-5 to P4-8 on DrivingTrack-v0."""

import csv

import pytest

from eval import reproduce


def test_recipe_is_registered():
    assert "p4" in reproduce.names() and reproduce.get("p4").__name__ == "run"


@pytest.mark.slow
def test_small_reproduction_writes_every_table(tmp_path):
    files = reproduce.get("p4")(tmp_path, trials=1)
    names = {f.name for f in files}
    assert names == {"table_p4_3.csv", "table_p4_3.md", "table_p4_4.md", "figure_p4_5.png", "figure_p4_5.csv",
                     "table_p4_5.md", "figure_p4_6.png", "figure_p4_6.csv", "figure_p4_7.png", "figure_p4_7.csv",
                     "figure_p4_8.png", "figure_p4_8.csv"}
    rows = list(csv.DictReader((tmp_path / "table_p4_3.csv").open()))
    assert len(rows) == 5 * 4                                    # five drivers: truth + three variants
    truth = [r for r in rows if r["variant"].startswith("truth")]
    assert float(truth[1]["d_min"]) == 13.6 and float(truth[2]["s"]) == 0.65     # Table P4-3
    assert (tmp_path / "figure_p4_5.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    table5 = (tmp_path / "table_p4_5.md").read_text().splitlines()
    assert len(table5) == 2 + 4 and table5[2].startswith("| 500")


def test_figure_p4_8_small(tmp_path):
    from eval.reproduce.p4 import figure_p4_8
    from ioc_envs.envs.driving.drivers import COMMON, DRIVERS

    png, table = figure_p4_8(tmp_path, {"C": COMMON, "3": DRIVERS["driver3"]}, steps=30)
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    rows = list(csv.DictReader(table.open()))
    assert len(rows) == 2 * 31 and {r["planner"] for r in rows} == {"C", "3"}
    blocked = [float(r["separation"]) for r in rows if r["planner"] == "C"]
    assert min(blocked) > 5.0 and blocked[0] == 150.0                 # the OVs start 150 m ahead


def test_figure_p4_6_small(tmp_path):
    from eval.reproduce.p4 import figure_p4_6
    from ioc_envs.envs.driving.drivers import DRIVERS

    d3 = DRIVERS["driver3"]
    png, table = figure_p4_6(tmp_path, {"driver3": (d3, d3)}, minutes=0.5)
    rows = list(csv.DictReader(table.open()))
    assert {r["source"] for r in rows} == {"driver", "planner II", "planner III", "planner C"}
    assert all(0 <= float(r["position"]) < 736.78 / 2 for r in rows)


def test_figure_p4_7_small(tmp_path):
    from eval.reproduce.p4 import figure_p4_7
    from ioc_envs.envs.driving.drivers import COMMON, DRIVERS

    d3 = DRIVERS["driver3"]
    over_time = {"driver3": [("0 min", COMMON), ("5 min", d3), ("10 min", d3), ("30 min", d3)]}
    png, table = figure_p4_7(tmp_path, over_time, minutes=0.5, steps=60)
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    rows = list(csv.DictReader(table.open()))
    assert {r["source"] for r in rows} == {"driver", "planner 0 min", "planner 5 min", "planner 10 min",
                                           "planner 30 min"}
    assert all(0 <= float(r["position"]) < 736.78 / 2 for r in rows)
    # the same seed and parameters give the same drive: the 5 and 10 min planners' profiles coincide
    profile = {s: [r["velocity_kmh"] for r in rows if r["source"] == s] for s in ("planner 5 min", "planner 10 min")}
    assert profile["planner 5 min"] == profile["planner 10 min"] and len(profile["planner 5 min"]) > 30
