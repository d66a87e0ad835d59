"""The p1-pendulum recipe: Figures P1-1 and P1-2 as PNG + CSV."""

import csv

import numpy as np
import pytest

import ioc_envs
import methods
from eval import reproduce
from eval.reproduce.p1_pendulum import ENV, ML_MAX_SECONDS, figure_p1_1, figure_p1_2
from ioc_envs.segments import segment, steps_of
from tests.eval.references import pendulum_shortest_path
from tests.methods.test_shortest_path import RECOVERY_RTOL, least_norm_truth

#: thesis line 826 (P1 §3.1, Figure P1-1): shortest-path IOC "only needs a segment from t = 0 s through
#: t_e ~ 0.5 s to find the ground truth", the finite-horizon methods "are not able to learn the ground
#: truth"; the figure reads to about 1 % (the tolerance of the claims below that are not closed forms)
FIGURE_READING = 0.01


def theta_of(row) -> np.ndarray:
    """(Q11, Q12, Q22, r, R = 1) of a CSV row."""
    return np.array([float(row[k]) for k in ("Q11", "Q12", "Q22", "r")] + [1.0])


def relative_error(row, truth) -> float:
    return float(np.linalg.norm(theta_of(row) - truth) / np.linalg.norm(truth))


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
    # noise-free data, a segment well beyond 0.5 s: the ground truth up to the unidentified cross term,
    # i.e. its least-norm member in closed form, to the accuracy of the solve (RECOVERY_RTOL)
    assert relative_error(rows[100.0, "shortest-path"], least_norm_truth(1.0, 0.0)) < RECOVERY_RTOL
    # t_e = 0.1 s, shorter than the thesis needs (line 826: about 0.5 s): the 10 stationarity equations
    # still determine theta (the exact least squares of tests.eval.references returns least_norm_truth
    # with a residual of 1e-15), but so badly conditioned (smallest singular value ~5e-7) that the
    # interior-point solve, which stops at a residual of ~2e-8, may move Q by up to 2e-8 / 5e-7 = 4 %
    # (it does by 1e-3): not a closed-form claim, the figure read to FIGURE_READING
    q11 = {key: float(row["Q11"]) for key, row in rows.items()}
    assert abs(q11[0.1, "shortest-path"] - 1) < FIGURE_READING
    for method in ("kkt-finite-horizon", "ml-finite-horizon"):             # line 826: not the ground truth
        assert abs(q11[0.1, method] - 1) > 10 * FIGURE_READING
    assert abs(q11[100.0, "kkt-finite-horizon"] - 1) < FIGURE_READING      # the end effect vanishes on long segments


def test_figure_p1_2_small(tmp_path):
    png, table = figure_p1_2(tmp_path, points=2)            # t_i = 0 s (bound active) and 3 s
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    rows = list(csv.DictReader(table.open()))
    assert [r["method"] for r in rows[:3]] == ["shortest-path", "shortest-path[no candidates]", "kkt-finite-horizon"]
    first, last = rows[0], rows[3]
    # thesis P1 §3.2: t_i < 0.96 s: g_u = 5 and Lambda_1 > 0 (identified); t_i > 0.96 s: g_u < 5, Lambda_1 = 0
    assert first["identified"] == "u0 <= 5" and float(first["g_u"]) == 5.0
    assert last["identified"] == "" and float(last["g_u"]) < 5.0
    demo = ioc_envs.demonstrations(ENV, 1, seed=0, demo_seconds=5.0)[0]       # the recipe's data, again
    spec = ioc_envs.spec(ENV)
    for row in (first, last):
        # "Q and r are very close to the ground truth for all t_i": noise-free data, so the least-norm member
        assert relative_error(row, least_norm_truth(10.0, 1.0)) < RECOVERY_RTOL
        piece = segment(spec, demo, steps_of(spec, float(row["t"])), steps_of(spec, 2.0))
        _, Lambda, _, _ = pendulum_shortest_path(spec.states(piece), spec.inputs(piece))   # P1-11 by exact least squares
        # multipliers that vanish exactly come out at the solver's tolerance; the estimator itself counts
        # only those above 1e-3 of its threshold as positive (methods.shortest_path)
        np.testing.assert_allclose([float(row["Lambda_1"]), float(row["Lambda_2"])], Lambda, rtol=RECOVERY_RTOL,
                                   atol=1e-3 * methods.get("shortest-path").threshold)


@pytest.mark.slow
def test_full_recipe(tmp_path):
    paths = reproduce.get("p1-pendulum")(tmp_path, trials=4)
    assert [p.name for p in paths] == ["figure_p1_1.png", "figure_p1_1.csv", "figure_p1_2.png", "figure_p1_2.csv"]
    rows = list(csv.DictReader(paths[1].open()))
    sp = [r for r in rows if r["method"] == "shortest-path"]
    assert len(sp) == 4 and all(abs(float(r["Q11"]) - 1) < FIGURE_READING for r in sp)          # line 826
    assert relative_error(sp[-1], least_norm_truth(1.0, 0.0)) < RECOVERY_RTOL                 # t_e = 100 s
