"""The P2 reproduction recipe: grid, per-cell noise model, resumable store, figures."""

import numpy as np

from eval.p2_figures import SIGMA_GRID
from eval.reproduce import p2
from eval.store import Store


def test_grid_covers_both_systems_and_every_cell():
    cells = p2.grid_tasks()
    assert len(cells) == 2 * 13 * 13 and len({t.name for t in cells}) == len(cells)
    cell = cells[13 * 6 + 2]
    assert (cell.kwargs["system"], cell.sigma_u, cell.sigma_x0) == ("linear", SIGMA_GRID[6], SIGMA_GRID[2])
    methods = {m.name: m.kwargs for m in p2._methods(0.01, 0.001)}
    assert methods == {"kkt-relaxed": {}, "kkt-ml": {"sigma_u": 0.01},
                       "kkt-ml-x0": {"sigma_u": 0.01, "sigma_x0": 0.001}}


def test_recipe_runs_through_the_store_and_resumes(tmp_path, monkeypatch):
    full = p2.grid_tasks()
    small = [t for t in full if (t.sigma_u, t.sigma_x0) in ((SIGMA_GRID[3], SIGMA_GRID[3]), (SIGMA_GRID[6], SIGMA_GRID[3]))]
    monkeypatch.setattr(p2, "grid_tasks", lambda: small)
    store = tmp_path / "p2.sqlite"
    paths = p2.run(tmp_path / "out", trials=2, store=store, workers=1)
    assert {p.name for p in paths} >= {"figure_p2_2.png", "figure_p2_3.png", "table_p2_1.md"}
    with Store(store) as db:
        records = db.records()
        assert len(records) == len(small) * 3 * 2
        assert all(r.ok and np.isfinite(r.metrics["input_error"]) for r in records)
        assert {r.config.get("sigma_u") for r in records if r.method == "kkt-ml"} == {SIGMA_GRID[3], SIGMA_GRID[6]}
    table = (tmp_path / "out" / "table_p2_1.md").read_text()
    assert "Method 3" in table and "3.07 s" in table
    again = p2.run(tmp_path / "out2", trials=2, store=store, workers=1)  # nothing is recomputed
    assert len(again) == len(paths)
    with Store(store) as db:
        assert len(db.records()) == len(records)
