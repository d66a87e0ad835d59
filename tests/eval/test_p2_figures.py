"""Figures P2-2, P2-3 and Table P2-1 from synthetic run records."""

import csv
import math

import numpy as np
import pytest

from eval import p2_figures
from eval.p2_figures import SIGMA_GRID, median_grid, write_all
from ioc_envs import DataError


def records(trials=5, sigmas=(0.0001, 0.01, 1.0)):
    """Errors grow with the noise and with the method index; Method 3 times out once at sigma = 1."""
    rng, out = np.random.default_rng(0), []
    times = {"kkt-relaxed": 0.001, "kkt-ml": 0.004, "kkt-ml-x0": 0.006}
    for system in ("linear", "nonlinear"):
        for m, method in enumerate(times):
            for su in sigmas:
                for s0 in sigmas:
                    for trial in range(trials):
                        error = (su + s0) * (3 - m) * (1 + 0.1 * rng.standard_normal())
                        seconds = times[method] * (1 + 0.01 * trial)
                        if method == "kkt-ml-x0" and su == s0 == 1.0 and trial == 0:
                            error, seconds = None, None          # a run the runner recorded as timeout
                        out.append({"system": system, "method": method, "sigma_u": su, "sigma_x0": s0, "trial": trial,
                                    "error": error, "fit_seconds": seconds})
    return out


def read_csv(path):
    with path.open() as fh:
        return list(csv.DictReader(fh))


def test_sigma_grid_is_the_one_of_p2():
    assert len(SIGMA_GRID) == 13 and SIGMA_GRID[0] == 1e-4 and SIGMA_GRID[-1] == 1.0
    np.testing.assert_allclose(SIGMA_GRID, np.logspace(-4, 0, 13), rtol=3e-3)


def test_median_grid_counts_failures_as_infinite():
    recs = records()
    median, counts = median_grid(recs, "linear", "kkt-ml-x0")
    i, j = SIGMA_GRID.index(0.01), SIGMA_GRID.index(0.0001)
    expected = np.median([r["error"] for r in recs if r["system"] == "linear" and r["method"] == "kkt-ml-x0"
                          and r["sigma_x0"] == 0.01 and r["sigma_u"] == 0.0001])
    assert median[i, j] == expected and counts[i, j].tolist() == [5, 0]
    assert counts[-1, -1].tolist() == [5, 1] and np.isfinite(median[-1, -1])
    assert np.isnan(median[1, 1]) and counts[1, 1, 0] == 0  # no runs on this cell


def test_write_all_produces_figures_and_tables(tmp_path):
    paths = write_all(records(), tmp_path)
    names = sorted(p.name for p in paths)
    assert names == ["figure_p2_2.csv", "figure_p2_2.png", "figure_p2_3.csv", "figure_p2_3.png",
                     "table_p2_1.csv", "table_p2_1.md", "table_p2_1_failures.csv"]
    for p in paths:
        assert p.stat().st_size > 0
        if p.suffix == ".png":
            assert p.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    cells = read_csv(tmp_path / "figure_p2_2.csv")
    assert len(cells) == 2 * 3 * 9  # systems x methods x occupied cells
    table = {(r["system"], r["method"]): r for r in read_csv(tmp_path / "table_p2_1.csv")}
    assert math.isclose(float(table[("linear", "kkt-ml")]["ratio_to_method_1"]), 4.0, rel_tol=1e-9)
    assert float(table[("nonlinear", "kkt-ml-x0")]["thesis_seconds"]) == 1.44
    timed = [r["fit_seconds"] for r in records() if r["system"] == "linear" and r["method"] == "kkt-ml-x0"
             and r["fit_seconds"] is not None]
    x0 = table[("linear", "kkt-ml-x0")]
    assert float(x0["median_seconds"]) == pytest.approx(np.median(timed)) and len(timed) == 9 * 5 - 1
    assert (x0["runs"], x0["failed"], table[("linear", "kkt-ml")]["failed"]) == ("45", "1", "0")
    md = (tmp_path / "table_p2_1.md").read_text()
    assert "Method 2 (`kkt-ml`)" in md and "4 |" in md.replace("4.0", "4")
    dist = {(r["system"], r["method"], float(r["sigma"])): r for r in read_csv(tmp_path / "figure_p2_3.csv")}
    failed = dist[("linear", "kkt-ml-x0", 1.0)]
    assert failed["failed"] == "1" and int(failed["runs"]) == 5 and math.isfinite(float(failed["mean"]))
    assert len(dist) == 2 * 3 * 3


def test_bad_records_are_rejected(tmp_path):
    good = records(trials=1, sigmas=(0.01,))
    with pytest.raises(DataError, match="not on the sigma grid"):
        write_all([{**good[0], "sigma_u": 0.02}], tmp_path)
    with pytest.raises(DataError, match="lacks"):
        write_all([{k: v for k, v in good[0].items() if k != "error"}], tmp_path)
    with pytest.raises(DataError, match="no run records"):
        write_all([], tmp_path)
    with pytest.raises(DataError, match="sigma_u == sigma_x0"):
        p2_figures.figure_p2_3([{**good[0], "sigma_x0": 1.0}], tmp_path)


def test_figure_p2_3_counts_failures_beside_the_box_instead_of_plotting_them(tmp_path):
    """Three of five fits fail at sigma = 0.01 (issue 11, item 11): the box, median and mean are those
    of the two successful fits, the failures a count; the log axis spans the successful errors only."""
    errors = {0.0001: [1e-3, 2e-3, 3e-3, 4e-3, 5e-3], 0.01: [0.05, None, 0.07, float("nan"), None]}
    recs = [{"system": "linear", "method": "kkt-ml", "sigma_u": s, "sigma_x0": s, "trial": t, "error": e,
             "fit_seconds": 0.01} for s, es in errors.items() for t, e in enumerate(es)]
    p2_figures.figure_p2_3(recs, tmp_path)
    dist = {float(r["sigma"]): r for r in read_csv(tmp_path / "figure_p2_3.csv")}
    noisy = dist[0.01]
    assert (noisy["runs"], noisy["failed"]) == ("5", "3")
    ok = np.array([0.05, 0.07])
    assert float(noisy["median"]) == pytest.approx(0.06) and float(noisy["mean"]) == pytest.approx(ok.mean())
    assert float(noisy["q25"]) == pytest.approx(np.percentile(ok, 25)) and math.isfinite(float(noisy["q75"]))
    stats = [{k: float(v) for k, v in r.items() if k in ("q25", "median", "q75", "mean", "std")}
             for r in dist.values()]
    left, right = p2_figures._log_range(stats)
    # mean - std of the first group is positive, the second's is 0.06 - 0.014: both well above 1e-12
    assert 1e-4 < left < 1e-3 and 1.0 < right < 10.0


def test_table_p2_1_reports_failures_per_noise_level(tmp_path):
    """Item 8: the failure rate per noise level max(sigma_u, sigma_0) of a cell, counted by hand here."""
    recs = records()       # Method 3 fails once, in the cell sigma_u = sigma_0 = 1 of each system
    recs.append({**recs[0], "method": "kkt-ml", "sigma_u": 0.0001, "sigma_x0": 0.01, "error": float("nan")})
    rates = p2_figures.failure_rates(recs)
    # cells with max(sigma_u, sigma_0) = 1: (1e-4, 1), (0.01, 1), (1, 1e-4), (1, 0.01), (1, 1), 5 trials each
    assert rates[("linear", "kkt-ml-x0")][1.0] == (1, 25) and rates[("linear", "kkt-ml-x0")][0.01] == (0, 15)
    assert rates[("linear", "kkt-ml")][0.01] == (1, 16) and rates[("nonlinear", "kkt-relaxed")][1.0] == (0, 25)
    p2_figures.table_p2_1(recs, tmp_path)
    md = (tmp_path / "table_p2_1.md").read_text()
    assert "| linear (P2-18a) | Method 3 | 0/5 | – |" in md and md.rstrip().endswith("1/25 |")
    rows = read_csv(tmp_path / "table_p2_1_failures.csv")
    assert {(r["method"], float(r["sigma"]), r["failed"]) for r in rows if r["system"] == "linear"} >= {
        ("kkt-ml", 0.01, "1"), ("kkt-ml-x0", 1.0, "1")}
