"""The study of P3 on ``GaitSettings-v0``: Figure P3-6, Tables P3-4, P3-5 and P3-7.

Data: the Table P3-2 collection (32 rated sets per training subject, 16 subjects,
:func:`ioc_envs.envs.gait.collection.collect_ratings`, seed 0).  Models: ``ratings-reward``
with S = 3 and S = 2 (all 48 features), and S = 2 on the kinematic features (Remark 7).

* **Figure P3-6** — on ``trials`` random 80/20 splits (the thesis uses 500): the mean pairwise
  reward differences (P3-8) of the S = 3 model and the good/bad accuracy (P3-9) of the S = 2
  model on the validation samples, per phase;
* **Table P3-4** — the steady-state errors (P3-10) of the S = 2 model's M on the validation
  samples, per setting;
* **Table P3-5** — Cases 1-3 per setting of :math:`\\Delta s^{ex}` (P3 §5.1) and the stops
  where no adaptation is needed, for S = 3, S = 2 and the kinematic S = 2 model; random choice
  gives 1/15 per option;
* **Table P3-7** — closed-loop trials of the S = 2 model (``ratings-reward``'s default, the
  kinematic features) trained on all training subjects
  (none of the test subject) on the test subjects of Table P3-7 from every scenario the plant
  produces (``GaitSettings-v0``, therapists alternating): adaptations per trial until a
  physiological gait (APT), % of adaptations that improved / did not degrade the rating
  sum, % of trials that reached a physiological gait within 20 adaptations, ratings consumed
  in the trial and ratings learned from; the same for the baselines of issue 15 item 5
  (:mod:`eval.gait_trials`): the same quadratic reward without W < 0
  (``concave=False``), the therapists' heuristic rules of Table P3-6, Bayesian optimisation
  of the rating sum over the settings (GP-UCB) and random adaptation (one of the 15 options
  uniformly).  ``trials``
  below 10 uses the first ``trials`` test subjects.

Thesis values are given as a reference column.  Default size (5 splits, all test subjects):
about 20 minutes on one core for the offline tables and the method's trials, most of it in the
semidefinite programs and the plant; each baseline adds its trials (up to 21 walks each).
"""

from __future__ import annotations

import pathlib

import numpy as np

import ioc_envs
import methods
from eval.gait_trials import BayesianAdaptation, PolicyAgent, RandomAdaptation, TherapistRules, closed_loop_trials
from eval.metrics import (
    adaptation_cases,
    good_bad_accuracy,
    pairwise_reward_differences,
    phase_rewards,
    steady_state_errors,
)
from eval.reproduce import write_csv
from ioc_envs import SolveError

__all__ = ["run", "LEARNED", "table_p3_7_agents"]

ENV = "ioc_envs/GaitSettings-v0"
MODELS = {"S=3": {"scale": 3, "features": "all"}, "S=2": {"scale": 2, "features": "all"},
          "S=2 kinematic": {"scale": 2, "features": "kinematic"}}
#: thesis values: Figure P3-6 / §5.1, Table P3-4, Table P3-5 (overall Case 1), Table P3-7
THESIS = {"dr31": 2.00, "dr32": 0.97, "dr21": 1.04, "p_good_bad": 0.925,
          "e": (0.0578, 0.0370, 0.0547, 0.0324, 0.0307, 0.0315, 0.0542),
          "case1": {"S=3": 0.807, "S=2": 0.806, "S=2 kinematic": 0.791}, "apt": 6.0, "improved": 0.63,
          "not_degraded": 0.93, "reached": 1.0}


def _splits(data, n_splits: int, rng):
    n = len(data)
    for _ in range(n_splits):
        order = rng.permutation(n)
        yield order[: int(0.8 * n)], order[int(0.8 * n):]


def _offline(data, spec, n_splits: int):
    """Rows of Figure P3-6, Table P3-4 and Table P3-5 over the splits."""
    lo, hi = spec.state_bounds
    steps = spec.input_bounds[1] / (hi - lo)
    ipg = {name: data.settings[[i for i, s in enumerate(data.subjects) if s == name][0]] for name in set(data.subjects)}
    fig, errors, cases = [], [], []
    for split, (train, valid) in enumerate(_splits(data, n_splits, np.random.default_rng(0))):
        held = data.select(valid)
        s_norm = (held.settings - lo) / (hi - lo)
        deviation = np.array([(ipg[name] - s) / (hi - lo) for name, s in zip(held.subjects, held.settings)])
        for label, config in MODELS.items():
            result = methods.make("ratings-reward", **config).fit(spec, data.select(train), seed=split)
            rewards = phase_rewards(result, held.features)
            for j, phase in enumerate(held.phases):
                row = {"split": split, "model": label, "phase": phase, "status": result.status,
                       "dr31": np.nan, "dr32": np.nan, "dr21": np.nan, "p_good_bad": np.nan}
                if config["scale"] == 3:
                    diffs = pairwise_reward_differences(rewards[:, j], held.labels[:, j])
                    row.update({f"dr{n}{m}": diffs.get((n, m), np.nan) for n, m in ((3, 1), (3, 2), (2, 1))})
                else:
                    row["p_good_bad"] = good_bad_accuracy(rewards[:, j], held.labels[:, j] == held.scale)
                fig.append(row)
            p = result.params
            x = ((held.features - p["feature_mean"]) / p["feature_std"])[:, p["columns"]]
            if label == "S=2":
                e = steady_state_errors(x @ p["M"].T + p["m"], s_norm)
                errors.append({"split": split, **{f"s{k + 1}": float(v) for k, v in enumerate(e)}})
            actions = [int(result.policy.predict(np.r_[f, s])[0]) for f, s in zip(held.features, s_norm)]
            c = adaptation_cases(actions, deviation, steps)
            cases.append({"split": split, "model": label, "no_adaptation": c["no_adaptation"],
                          **{f"case{i + 1}_s{k + 1}": float(c[f"case{i + 1}"][k]) for i in range(3) for k in range(7)},
                          **{f"overall_case{i + 1}": float(c["overall"][i]) for i in range(3)}})
    return fig, errors, cases


#: the learned agents of Table P3-7 (``ratings-reward`` configurations): the method and the same quadratic
#: reward without W < 0 (issue 15 item 5)
LEARNED = {"ratings-reward": {"scale": 2}, "unconstrained W": {"scale": 2, "concave": False}}


def table_p3_7_agents(spec, data) -> dict:
    """The agents of Table P3-7: the learned ones of :data:`LEARNED` (fitted on ``data``) and the baselines."""
    agents = {}
    for label, config in LEARNED.items():
        result = methods.make("ratings-reward", **config).fit(spec, data, seed=0)
        if result.policy is None:
            raise SolveError(f"{label}: the ratings-reward fit failed ({result.status}): {result.diagnostics}")
        agents[label] = PolicyAgent(result.policy, data.labels.size)
    agents["therapist rules"] = TherapistRules()
    agents["bayesian optimisation"] = BayesianAdaptation()
    agents["random"] = RandomAdaptation(0)
    return agents


def _mean(rows, key, **match):
    values = [r[key] for r in rows if all(r[k] == v for k, v in match.items())]
    return float(np.nanmean(values)) if values else float("nan")


def run(out: pathlib.Path, *, trials: int | None = None, store: pathlib.Path | None = None,
        workers: int = 1) -> list[pathlib.Path]:
    """Write the CSVs and a Markdown summary of the P3 study into ``out`` (see the module docstring)."""
    from ioc_envs.envs.gait.collection import collect_ratings
    from ioc_envs.envs.gait.subjects import subject_names

    out = pathlib.Path(out)
    out.mkdir(parents=True, exist_ok=True)
    n_splits = trials or 5
    spec = ioc_envs.spec(ENV)
    data = collect_ratings(seed=0)
    fig, errors, cases = _offline(data, spec, n_splits)
    tests = subject_names("test")[: trials if trials and trials < 10 else 10]
    loop = [row for label, agent in table_p3_7_agents(spec, data).items()
            for row in closed_loop_trials(agent, tests, label)]
    paths = [write_csv(out / "figure_p3_6.csv", fig), write_csv(out / "table_p3_4.csv", errors),
             write_csv(out / "table_p3_5.csv", cases), write_csv(out / "table_p3_7.csv", loop)]
    lines = ["# P3 on GaitSettings-v0", "", f"{n_splits} random 80/20 splits of {len(data)} rated sets "
             f"(thesis: 500 splits); closed loop on {len(tests)} test subjects.", "",
             "| quantity | here | thesis |", "|---|---|---|"]
    for key in ("dr31", "dr32", "dr21"):
        lines.append(f"| Δr̄{key[2:]} (P3-8, S=3) | {_mean(fig, key, model='S=3'):.2f} | {THESIS[key]:.2f} |")
    lines.append(f"| p good/bad (P3-9, S=2) | {_mean(fig, 'p_good_bad', model='S=2'):.3f} | {THESIS['p_good_bad']} |")
    for k, e in enumerate(THESIS["e"]):
        lines.append(f"| ē{k + 1} (P3-10) | {_mean(errors, f's{k + 1}'):.4f} | {e:.4f} |")
    for label in MODELS:
        lines.append(f"| Case 1 overall, {label} | {_mean(cases, 'overall_case1', model=label):.3f} | "
                     f"{THESIS['case1'][label]:.3f} |")
        lines.append(f"| no adaptation when at IPG, {label} | {_mean(cases, 'no_adaptation', model=label):.3f} | "
                     f"{0.776 if label == 'S=3' else 0.768 if label == 'S=2' else float('nan'):.3f} |")
    lines.append(f"| random choice per option | {1 / 15:.3f} | 0.067 |")
    for method in (*LEARNED, "therapist rules", "bayesian optimisation", "random"):
        trials_of = [r for r in loop if r["method"] == method]
        reached = [r["adaptations"] for r in trials_of if r["reached"]]
        apt = np.mean(reached) if reached else float("nan")
        lines += [f"| closed loop, {method}: trials | {len(trials_of)} | 63 |",
                  f"| {method}: APT (reached trials) | {apt:.1f} | {THESIS['apt']} |",
                  f"| {method}: ratings consumed per trial (+ {trials_of[0]['training_ratings']} to train) | "
                  f"{_mean(trials_of, 'ratings_consumed'):.1f} | |",
                  f"| {method}: improved | {_mean(trials_of, 'improved'):.2f} | {THESIS['improved']} |",
                  f"| {method}: not degraded | {_mean(trials_of, 'not_degraded'):.2f} | {THESIS['not_degraded']} |",
                  f"| {method}: physiological reached | {np.mean([r['reached'] for r in trials_of]):.2f} | "
                  f"{THESIS['reached']} |"]
    summary = out / "p3.md"
    summary.write_text("\n".join(lines) + "\n")
    return [*paths, summary]
