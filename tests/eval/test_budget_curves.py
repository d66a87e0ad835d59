"""Compute-to-error curves on hand-made runs whose medians and crossings are worked out below."""

import math

import pytest

from eval.budget_curves import add_section, figure, task_curves
from eval.report import build
from eval.runner import run_sweep
from eval.store import RunRecord, Store
from eval.sweep_config import parse_sweep

# (label, method, errors over seeds 0..2 (None: a failed run), env steps, CPU seconds of each run)
RUNS = [
    ("kkt-ml", "kkt-ml", [0.01, 0.02, 0.03], 0, [0.005, 0.006, 0.007]),
    ("kkt-relaxed", "kkt-relaxed", [0.04, 0.05, 0.06], 0, [0.002, 0.002, 0.002]),
    ("gail [total_timesteps=1000]", "gail", [0.9, 0.8, 0.7], 1024, [9.0, 10.0, 11.0]),
    ("gail [total_timesteps=3000]", "gail", [0.01, 0.015, 0.1], 3072, [29.0, 30.0, 31.0]),
    ("gail [total_timesteps=10000]", "gail", [0.001, 0.002, 0.003], 10240, [99.0, 100.0, 101.0]),
    ("airl [total_timesteps=1000]", "airl", [0.5, 0.6, None], 1024, [12.0, 12.0, 12.0]),
    ("bc [n_epochs=10]", "bc", [0.4, 0.3, 0.2], 0, [1.0, 2.0, 3.0]),
]


def records(task="t"):
    out = []
    for label, method, errors, steps, cpu in RUNS:
        for seed, (error, seconds) in enumerate(zip(errors, cpu)):
            ok = error is not None
            out.append(RunRecord(key=f"{task}-{label}-{seed}", task=task, task_version=1, method=method, label=label,
                                 config={}, seed=seed, status="optimal" if ok else "infeasible",
                                 metrics={"input_error": error} if ok else {}, data_used={"env_steps": steps},
                                 details={"fit_cpu_seconds": seconds}, fit_seconds=seconds, sweep_id=None))
    return out


def test_curves_medians_and_the_crossing_of_the_reference():
    (tc,) = task_curves(records())
    curves = {c.label: c for c in tc.curves}
    assert list(curves) == ["airl", "bc", "gail", "kkt-ml", "kkt-relaxed"]   # series first, then single points
    assert [c.key for c in tc.curves] == ["total_timesteps", "n_epochs", "total_timesteps", None, None]
    gail = curves["gail"]
    assert [p.budget for p in gail.points] == ["1000", "3000", "10000"]      # numeric, not string, order
    assert [p.median for p in gail.points] == [0.8, 0.015, 0.002]
    assert gail.points[0].low == pytest.approx(0.75) and gail.points[0].high == pytest.approx(0.85)
    assert [p.env_steps for p in gail.points] == [1024, 3072, 10240]
    assert [p.cpu_seconds for p in gail.points] == [10.0, 30.0, 100.0]
    assert tc.reference.label == "kkt-ml" and tc.reference_error == 0.02     # lower than kkt-relaxed's 0.05
    assert gail.reached(tc.reference_error).budget == "3000"
    airl = curves["airl"]
    assert airl.points[0].median == 0.6 and airl.points[0].high == math.inf   # the failed run counts as inf
    assert airl.points[0].ok == 2 and airl.points[0].runs == 3 and airl.reached(tc.reference_error) is None


class Doc:
    """Records what a section writes."""

    def __init__(self):
        self.calls = []

    def __getattr__(self, name):
        return lambda *args, **kwargs: self.calls.append((name, args))


def test_section_states_where_each_series_reaches_the_reference():
    doc = Doc()
    assert add_section(doc, records())
    paras = [args[0] for name, args in doc.calls if name == "para"]
    # gail: 0.015 <= 0.02 at the second budget; 30 CPU s / 0.006 CPU s of kkt-ml = 5000
    assert any(p.startswith("gail: reaches kkt-ml's error 0.02 at total_timesteps=3000 (3.07e+03 env steps, 30 CPU s, "
                            "5e+03 x the CPU seconds of kkt-ml)") for p in paras)
    assert any(p.startswith("airl: kkt-ml's error 0.02 not reached within the budget (best median 0.6") for p in paras)
    assert any(p.startswith("bc: kkt-ml's error 0.02 not reached within the budget (best median 0.3") for p in paras)
    (table,) = [args for name, args in doc.calls if name == "table"]
    assert ["gail", "total_timesteps=3000", "3.07e+03", "30", "0.015 [0.0125, 0.0575]", "3/3"] in table[1]
    pngs = [args[0] for name, args in doc.calls if name == "figure"]
    assert len(pngs) == 1 and pngs[0].startswith(b"\x89PNG")
    without = [r for r in records() if "[" not in r.label]
    assert not add_section(Doc(), without)


def test_figure_of_a_task_without_reference():
    (tc,) = task_curves([r for r in records() if r.method == "gail"])
    assert tc.reference is None and figure(tc).startswith(b"\x89PNG")


def test_report_has_the_section_when_the_store_has_budget_series(tmp_path):
    with Store(tmp_path / "s.sqlite") as store:
        sweep = store.begin_sweep("x.yaml", "", {})
        for r in records():
            r.sweep_id = sweep
            store.add(r)
        _, md = build(store, tmp_path / "out", reps=50)
    text = md.read_text()
    assert "## Compute to error" in text and "### t: compute to error" in text
    assert "gail: reaches kkt-ml" in text


@pytest.mark.slow
def test_a_budget_sweep_end_to_end(tmp_path):
    sweep = parse_sweep("tasks: [lq-linear-clean]\nmethods:\n  - kkt-relaxed\n  - name: dagger\n"
                        "    config: {episodes_per_round: 4, n_envs: 4, bc_batches_per_round: 20}\n"
                        "    budgets: {rounds: [1, 2]}\nseeds: [0]\n")
    with Store(tmp_path / "s.sqlite") as store:
        run_sweep(sweep, store, progress=False)
        (tc,) = task_curves(store.records())
    dagger = next(c for c in tc.curves if c.key == "rounds")
    # every round rolls out 4 whole episodes of the 11-step task
    assert [p.env_steps for p in dagger.points] == [44, 88]
    assert all(p.cpu_seconds > 0 and p.ok == 1 for p in dagger.points)
    assert tc.reference.label == "kkt-relaxed" and tc.reference_error < 1e-9   # exact on noise-free data
