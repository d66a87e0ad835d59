"""The p1-manipulation recipe: Tables P1-1, P1-2, P1-3, III-1 and Figure P1-7 on the quick run."""

import csv

import numpy as np
import pytest

from eval import reproduce
from eval.reproduce.p1_manipulation import GROUPS, SUBJECTS, group_sums, rms_degrees


def test_recipe_is_registered():
    assert "p1-manipulation" in reproduce.names()
    assert reproduce.get("p1-manipulation").__name__ == "run"


def test_rms_error_is_p1_17():
    predicted, measured = np.zeros((65, 8)), np.zeros((65, 8))
    predicted[:, 3] = np.radians(2.0)                 # one angle off by 2 degrees: sqrt(4 / 8) degrees
    assert np.isclose(rms_degrees(predicted, measured), np.sqrt(0.5))


def test_group_sums_sort_candidates_by_the_columns_they_name():
    groups = {"shoulder angle": (0, 1, 2), "elbow angle": (3,), "shoulder acceleration": (12, 13, 14)}
    candidates = [{"label": "x2 <= 0.47", "Lambda": 1.0}, {"label": "+0.5*x0 -0.3*x1 <= 0.2", "Lambda": 2.0},
                  {"label": "x3 >= 1.4", "Lambda": 4.0}, {"label": "u1 <= 8", "Lambda": 8.0},
                  {"label": "+1*x2 +1*x3 <= 1", "Lambda": 16.0}]               # spans two groups: in neither
    assert group_sums(candidates, groups, 12, "Lambda") == {"shoulder angle": 3.0, "elbow angle": 4.0,
                                                           "shoulder acceleration": 8.0}


def rows(path):
    return list(csv.DictReader(path.open()))


@pytest.mark.slow
def test_quick_run(tmp_path):
    paths = reproduce.get("p1-manipulation")(tmp_path, trials=3)
    names = {p.name for p in paths}
    assert names == {f"{t}.{ext}" for t in ("table_p1_1", "table_p1_2", "table_iii_1", "table_p1_3")
                     for ext in ("md", "csv")} | {"figure_p1_7.png", "figure_p1_7.csv"}
    assert (tmp_path / "figure_p1_7.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    table1 = rows(tmp_path / "table_p1_1.csv")
    assert {(int(r["subject"]), r["group"]) for r in table1} == {(s, g) for s in SUBJECTS for g in GROUPS}
    assert all(np.isfinite(float(r["Lambda_scaled"])) and float(r["Lambda_scaled"]) >= 0 for r in table1)
    for name in ("table_p1_2", "table_iii_1", "table_p1_3", "figure_p1_7"):
        for row in rows(tmp_path / f"{name}.csv"):
            assert all(np.isfinite(float(v)) for k, v in row.items() if k.endswith(("mean", "std"))), (name, row)
    for path in paths:
        if path.suffix == ".md":
            assert "nan" not in path.read_text()
