"""The p4 recipe: Tables P4-3, P4-4, P4-5 and Figure P4-5 on DrivingTrack-v0."""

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
                     "table_p4_5.md"}
    rows = list(csv.DictReader((tmp_path / "table_p4_3.csv").open()))
    assert len(rows) == 5 * 4                                    # five drivers: truth + three variants
    truth = [r for r in rows if r["variant"].startswith("truth")]
    assert float(truth[1]["d_min"]) == 13.6 and float(truth[2]["s"]) == 0.65     # Table P4-3
    assert (tmp_path / "figure_p4_5.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    table5 = (tmp_path / "table_p4_5.md").read_text().splitlines()
    assert len(table5) == 2 + 4 and table5[2].startswith("| 500")
