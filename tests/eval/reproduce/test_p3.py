"""ioc-bench reproduce p3: the study's tables from one split and one test subject (slow: the Table P3-2 collection)."""

import csv

import numpy as np
import pytest

from eval.reproduce import get, names


def test_the_recipe_is_registered():
    assert "p3" in names() and callable(get("p3"))


@pytest.mark.slow
def test_one_split_writes_every_table_with_the_thesis_values(tmp_path):
    paths = get("p3")(tmp_path, trials=1)
    assert {p.name for p in paths} == {"figure_p3_6.csv", "table_p3_4.csv", "table_p3_5.csv", "table_p3_7.csv",
                                       "p3.md"}
    fig = list(csv.DictReader((tmp_path / "figure_p3_6.csv").open()))
    assert len(fig) == 3 * 4                                   # three models x four phases, one split
    accuracy = [float(r["p_good_bad"]) for r in fig if r["model"] == "S=2"]
    assert all(0.5 < a <= 1.0 for a in accuracy)              # better than chance on held-out samples
    loop = list(csv.DictReader((tmp_path / "table_p3_7.csv").open()))
    consumed = np.array([int(r["ratings_consumed"]) for r in loop])
    assert len(loop) > 0 and (consumed % 4 == 0).all() and (consumed >= 4).all()
    summary = (tmp_path / "p3.md").read_text()
    assert "| p good/bad (P3-9, S=2) |" in summary and "0.925" in summary and "random" in summary
