"""The study of P1 §4 on ``ManipulationChain-v0``: Tables P1-1, P1-2, P1-3, III-1 and Figure P1-7.

Data: each synthetic subject's 15 corrections (``trials`` of them) as motion-capture recordings
(``recording="mocap"``: the predictive optimum of (P1-2), reactive movements after 1.4 s,
measurement noise, Kalman smoothing, finite-difference inputs), in the acceleration form of the
env, where the angle, velocity and acceleration limits all bound coordinates of the stage point
(P1 §4.2: a(k) = (u(k+1) - u(k))/Ts, a rate constraint).  Learning uses the first e = 65 steps
(1.2 s) of each correction from the start of the movement (P1 §4.2).

* **Leave-one-out** (P1 §4.2): per subject and candidate kind, ``shortest-path`` is fitted 15
  times on the segments of the other 14 corrections, with candidates per joint group of
  Table P1-1 (none on the object joints) — ``"none"`` (unconstrained) and ``"box"`` (chapter
  III addendum, remedy ii: the constrained model here) — and :math:`\\bar\\Lambda = 10^{-3}`.
  The thesis' constrained model is the convex hull; on these noisy recordings its fits fail
  or identify dozens of facets (subject 1, 4 corrections: one of four fits failed in
  Clarabel, 11–67 facets identified) that the held-out correction's measured path leaves, so
  that (P1-3) was infeasible for three of four held-out corrections and took 143 s: the hull
  is not in the default run.
* **Predictions** solve (P1-3) (:class:`ioc_envs.core.fixed_end.FixedEndSolver`) with the learned
  cost and the identified constraints from the held-out correction's measured initial state
  x(0) (and its last velocity, zero at the start of a correction) to its measured end state
  x(e), as P1 §4.3 does; the error is the RMS (P1-17) over the 8 angles in degrees.
* **Table P1-1** — mean over the leave-one-out fits (box) of the multiplier sums (P1-11) per
  constraint group; the Markdown table gives the scaled sums the threshold applies to
  (:mod:`methods.shortest_path`), the CSV also the raw :math:`\\Lambda_j` sums.
* **Table P1-2** — mean ± std of the held-out errors, unconstrained vs constrained (box); as an
  extension, the box model's pure forward prediction (no end-point constraint, free x(e)).
* **Table III-1** — the mean errors of the unconstrained and box models; the convex-hull
  column (above) and the ellipsoid column are not computed: the candidate builder has one
  ellipsoid on the whole stage point (it cannot be built per joint group without
  constraining the object joints, which P1 §4.2 models as unconstrained), and the
  fixed-end solver takes linear constraints only.
* **Table P1-3** — model of subject i (its leave-one-out fit k, box) predicting correction k
  of subject j through subject j's kinematics (the subject's cost and constraints are the
  model, the arm and object geometry are the measured system).
* **Figure P1-7** — mean held-out RMS error of subject 2's box models against the horizon e
  (30, 45, 65, 90 steps), learned and predicted on the first e steps.

A prediction that fails (the measured end state not reachable within the identified
constraints) is counted in the CSVs and left out of the means.  Everything is seeded and
deterministic; ``store`` and ``workers`` are unused.  The default run took 8 min wall time on 2
cores shared with other jobs (without the forward extension, about 50 more solves);
``--trials 3`` about 3 min.
"""

from __future__ import annotations

import pathlib
import re

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

import ioc_envs
import methods
from eval.reproduce import write_csv
from ioc_envs.core.fixed_end import FixedEndSolver
from ioc_envs.envs.manipulation.dynamics import TS
from ioc_envs.segments import segment

__all__ = ["run", "TABLE_P1_1", "TABLE_P1_2", "TABLE_III_1", "TABLE_P1_3"]

ENV = "ioc_envs/ManipulationChain-v0"
SUBJECTS = (1, 2, 3)
CORRECTIONS = 15
#: e = 65 steps (1.2 s at Ts = 0.0185 s), P1 §4.2
E = 65
#: horizons of Figure P1-7
HORIZONS = (30, 45, 65, 90)
LAMBDA_BAR = 1e-3
KINDS = ("none", "box")
#: the constrained model (module docstring: why not the convex hull)
CONSTRAINED = "box"
GROUPS = ("shoulder angle", "elbow angle", "shoulder velocity", "elbow velocity", "shoulder acceleration",
          "elbow acceleration")
#: Table P1-1 (thesis): mean multiplier sums per group, order of GROUPS
TABLE_P1_1 = {1: (22.8, 0.0, 3.31e-2, 0.0, 1.38e-2, 8.66e-4), 2: (11.5, 0.0, 2.78e-1, 0.0, 2.15e-2, 6.98e-4),
              3: (3.50, 0.0, 4.36e-1, 2.86e-4, 1.05e-1, 0.0)}
#: Table P1-2 (thesis, degrees): (unconstrained mean, std), (constrained mean, std)
TABLE_P1_2 = {1: ((0.96, 0.49), (0.78, 0.42)), 2: ((3.26, 1.75), (2.45, 0.87)), 3: ((1.87, 1.00), (1.56, 0.79))}
#: Table III-1 (thesis, degrees): unconstrained, convex hull, box, ellipsoid
TABLE_III_1 = {1: (0.96, 0.78, 0.89, 0.90), 2: (3.26, 2.45, 3.03, 3.19), 3: (1.87, 1.56, 1.78, 1.80)}
#: Table P1-3 (thesis, degrees): (model i, trajectories j) -> (mean, std)
TABLE_P1_3 = {(1, 1): (0.78, 0.42), (1, 2): (3.99, 1.53), (1, 3): (2.22, 1.14),
              (2, 1): (3.23, 1.03), (2, 2): (2.45, 0.87), (2, 3): (1.91, 0.93),
              (3, 1): (2.39, 0.68), (3, 2): (3.59, 1.68), (3, 3): (1.56, 0.79)}
_VARIABLE = re.compile(r"\b([xu])(\d+)\b")


class _Subject:
    """A subject's spec, recorded corrections and cached fixed-end solvers (one per e and row budget)."""

    def __init__(self, number: int, n: int, seconds: float):
        kw = {"subject": number, "horizon": 5, "demo_seconds": seconds, "form": "acceleration", "recording": "mocap"}
        self.number, self.params = number, ioc_envs.params(ENV, **kw)
        self.spec = self.params.spec()
        self.demos = ioc_envs.demonstrations(ENV, n, seed=number, **kw)
        self.groups = self.params.candidate_groups()
        self._solvers: dict[tuple[int, int, bool], FixedEndSolver] = {}

    def segments(self, e: int) -> list:
        return [segment(self.spec, d, 0, e) for d in self.demos]

    def predict(self, theta, constraints, piece, free_end: bool = False) -> float:
        """RMS error (P1-17, degrees) of the (P1-3) prediction of ``piece``; NaN if it cannot be solved.

        Axis-aligned constraints are bounds of the stage points, the others general rows;
        ``free_end`` drops the end-point constraint (the forward prediction, an extension).
        """
        states = self.spec.states(piece)
        e, width = len(states) - 1, self.spec.n_x + self.spec.n_u
        lo, hi, rows = np.full(width, -np.inf), np.full(width, np.inf), []
        for c in constraints:
            a = np.asarray(c.a)                 # hull and box candidates: half-spaces
            if np.count_nonzero(a) != 1:
                rows.append(c)
                continue
            j = int(np.flatnonzero(a)[0])
            if a[j] > 0:
                hi[j] = min(hi[j], c.b / a[j])
            else:
                lo[j] = max(lo[j], c.b / a[j])
        budget = 1 << max(len(rows) - 1, 0).bit_length() if rows else 0   # few compiled sizes
        key = (e, budget, free_end)
        if key not in self._solvers:
            self._solvers[key] = FixedEndSolver(self.spec, e, fixed=() if free_end else range(8), max_rows=budget)
        P = np.array([c.a for c in rows], dtype=float).reshape(len(rows), width)
        try:
            plan = self._solvers[key].solve(theta, states[0], states[e], P, np.array([c.b for c in rows]),
                                                  bounds=(lo, hi))
        except ioc_envs.SolveError:
            return float("nan")
        return rms_degrees(plan.states[1:, :8], states[1:, :8])


def rms_degrees(predicted: np.ndarray, measured: np.ndarray) -> float:
    """:math:`E^j = \\sqrt{\\frac{1}{8e}\\sum_{i=1}^e \\|\\hat x_i - x(i)\\|^2}` (P1-17), in degrees."""
    return float(np.degrees(np.sqrt(np.mean((np.asarray(predicted) - np.asarray(measured)) ** 2))))


def group_sums(candidates: list[dict], groups: dict[str, tuple[int, ...]], n_x: int, key: str) -> dict[str, float]:
    """Sums of ``key`` (``"Lambda"`` or ``"Lambda_scaled"``) over the candidates of each joint group,
    a candidate belonging to the group of the stage-point columns its label names."""
    out = dict.fromkeys(groups, 0.0)
    for cand in candidates:
        columns = {int(j) + (n_x if kind == "u" else 0) for kind, j in _VARIABLE.findall(cand["label"])}
        for name, members in groups.items():
            if columns and columns <= set(members):
                out[name] += cand[key]
    return out


def _leave_one_out(subject: _Subject, kind: str, e: int) -> list:
    """The fits of ``kind`` on the e-step segments, each leaving out one correction."""
    pieces = subject.segments(e)
    groups = None if kind == "none" else tuple(subject.groups.values())
    estimator = methods.make("shortest-path", candidates=kind, threshold=LAMBDA_BAR, candidate_groups=groups,
                             max_candidates=5000)
    return [estimator.fit(subject.spec, pieces[:j] + pieces[j + 1:], seed=0) for j in range(len(pieces))]


def _errors(subject: _Subject, fits: list, e: int, free_end: bool = False) -> list[float]:
    """Held-out error of each fit on the correction it left out (NaN for failed fits or predictions)."""
    return [subject.predict(fit.theta, fit.identified_constraints, piece, free_end) if fit.ok else float("nan")
            for fit, piece in zip(fits, subject.segments(e))]


def _mean_std(values) -> tuple[float, float]:
    v = np.asarray(values, dtype=float)
    v = v[np.isfinite(v)]
    return (float(v.mean()), float(v.std())) if len(v) else (float("nan"), float("nan"))


def _markdown(path: pathlib.Path, title: str, header: list[str], rows: list[list], note: str) -> pathlib.Path:
    lines = [f"# {title}", "", "| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    lines += ["| " + " | ".join(f"{v:.3g}" if isinstance(v, float) else str(v) for v in row) + " |" for row in rows]
    path.write_text("\n".join(lines + ["", note, ""]))
    return path


def _pm(mean_std) -> str:
    return f"{mean_std[0]:.2f}° ± {mean_std[1]:.2f}°"


def run(out: pathlib.Path, *, trials: int | None = None, store: pathlib.Path | None = None,
        workers: int = 1) -> list[pathlib.Path]:
    """Write Tables P1-1, P1-2, P1-3, III-1 (Markdown + CSV) and Figure P1-7 (PNG + CSV) into ``out``.

    ``trials`` is the number of corrections per subject (default 15 as in P1 §4.2, at least 3 so
    that every leave-one-out fit sees two; ``--trials 3`` is the quick run); ``store`` and
    ``workers`` are unused (module docstring).  Returns the paths written.
    """
    n = CORRECTIONS if trials is None else int(trials)
    if n < 3:
        raise ioc_envs.ConfigError(f"p1-manipulation needs at least 3 corrections per subject, got {n}")
    out = pathlib.Path(out)
    out.mkdir(parents=True, exist_ok=True)
    seconds = (max(HORIZONS) + 2) * TS
    subjects = {s: _Subject(s, n, seconds) for s in SUBJECTS}
    fits = {(s, kind): _leave_one_out(subjects[s], kind, E) for s in SUBJECTS for kind in KINDS}
    errors = {key: _errors(subjects[key[0]], f, E) for key, f in fits.items()}
    files = _table_p1_1(out, subjects, fits)
    forward = {s: _errors(subjects[s], fits[s, CONSTRAINED], E, free_end=True) for s in SUBJECTS}
    files += _table_p1_2(out, errors, forward)
    files += _table_iii_1(out, errors)
    files += _table_p1_3(out, subjects, fits, errors)
    files += _figure_p1_7(out, subjects[2], fits[2, CONSTRAINED], errors[2, CONSTRAINED])
    return files


def _table_p1_1(out, subjects, fits) -> list[pathlib.Path]:
    rows, md = [], []
    for s, subject in subjects.items():
        hull = [f for f in fits[s, CONSTRAINED] if f.ok]
        sums = {key: [group_sums(f.diagnostics["candidates"], subject.groups, subject.spec.n_x, key) for f in hull]
                for key in ("Lambda", "Lambda_scaled")}
        mean = {key: {g: float(np.mean([d[g] for d in v])) if v else float("nan") for g in GROUPS}
                for key, v in sums.items()}
        for g, thesis in zip(GROUPS, TABLE_P1_1[s]):
            rows.append({"subject": s, "group": g, "Lambda_scaled": mean["Lambda_scaled"][g],
                         "Lambda": mean["Lambda"][g], "identified": mean["Lambda_scaled"][g] >= LAMBDA_BAR,
                         "thesis_Lambda": thesis, "fits": len(hull), "failed_fits": len(fits[s, CONSTRAINED]) - len(hull)})
        md.append([f"Subject {s}", *(mean["Lambda_scaled"][g] for g in GROUPS), *TABLE_P1_1[s]])
    header = ["", *GROUPS, *(f"thesis {g}" for g in GROUPS)]
    note = (f"Mean over the leave-one-out fits (box candidates per joint group) of the scaled multiplier sums per group "
            f"(P1-11; identified where >= {LAMBDA_BAR:g}); raw sums and fit counts in table_p1_1.csv.")
    return [_markdown(out / "table_p1_1.md", "Table P1-1: Lagrange multipliers to identify constraints", header, md,
                      note), write_csv(out / "table_p1_1.csv", rows)]


def _table_p1_2(out, errors, forward) -> list[pathlib.Path]:
    rows, md = [], []
    for s in SUBJECTS:
        u, c = _mean_std(errors[s, "none"]), _mean_std(errors[s, CONSTRAINED])
        (tu, su), (tc, sc) = TABLE_P1_2[s]
        f = _mean_std(forward[s])
        rows.append({"subject": s, "unconstrained_mean": u[0], "unconstrained_std": u[1], "constrained_mean": c[0],
                     "constrained_std": c[1], "thesis_unconstrained_mean": tu, "thesis_unconstrained_std": su,
                     "thesis_constrained_mean": tc, "thesis_constrained_std": sc,
                     "forward_constrained_mean": f[0], "forward_constrained_std": f[1],
                     "forward_failed": int(np.isnan(forward[s]).sum()),
                     "failed": int(np.isnan(errors[s, "none"]).sum() + np.isnan(errors[s, CONSTRAINED]).sum())})
        md.append([f"Subject {s}", _pm(u), _pm(c), _pm((tu, su)), _pm((tc, sc)), _pm(f)])
    note = ("RMS error (P1-17) over the 8 angles of the held-out corrections (first 1.2 s), predictions of (P1-3) "
            "from the measured x(0) to the measured x(e); constrained = box candidates per joint group.  Extension "
            "(not in the thesis): the constrained model's forward prediction from x(0) without the end-point "
            "constraint.")
    return [_markdown(out / "table_p1_2.md", "Table P1-2: Prediction errors, unconstrained vs constrained",
                      ["", "unconstrained", "constrained", "thesis unconstrained", "thesis constrained",
                       "constrained, forward (extension)"], md, note),
            write_csv(out / "table_p1_2.csv", rows)]


def _table_iii_1(out, errors) -> list[pathlib.Path]:
    rows, md = [], []
    for s in SUBJECTS:
        means = [_mean_std(errors[s, kind])[0] for kind in KINDS]
        rows.append({"subject": s, **{f"{kind}_mean": m for kind, m in zip(KINDS, means)},
                     **{f"thesis_{k}": v for k, v in zip(("unconstrained", "convex-hull", "box", "ellipsoid"),
                                                         TABLE_III_1[s])}})
        md.append([f"Subject {s}", means[0], "not computed", means[1], "not computed", *TABLE_III_1[s]])
    header = ["", "unconstrained", "convex hull", "box", "ellipsoid", "thesis unconstrained", "thesis convex hull",
              "thesis box", "thesis ellipsoid"]
    note = ("Mean RMS error (P1-17, degrees); the convex-hull and ellipsoid columns are not computed (see the "
            "recipe's docstring).")
    return [_markdown(out / "table_iii_1.md", "Table III-1: Prediction errors with different candidate sets", header,
                      md, note), write_csv(out / "table_iii_1.csv", rows)]


def _table_p1_3(out, subjects, fits, errors) -> list[pathlib.Path]:
    rows, md = [], []
    for i in SUBJECTS:
        line = [f"Model of subject {i}"]
        for j in SUBJECTS:
            if i == j:
                values = errors[i, CONSTRAINED]
            else:
                target = subjects[j]
                values = [target.predict(f.theta, f.identified_constraints, piece) if f.ok else float("nan")
                          for f, piece in zip(fits[i, CONSTRAINED], target.segments(E))]
            mean, std = _mean_std(values)
            rows.append({"model": i, "trajectories": j, "mean": mean, "std": std,
                         "failed": int(np.isnan(values).sum()), "thesis_mean": TABLE_P1_3[i, j][0],
                         "thesis_std": TABLE_P1_3[i, j][1]})
            line.append(f"{_pm((mean, std))} (thesis {_pm(TABLE_P1_3[i, j])})")
        md.append(line)
    note = ("Model i's leave-one-out fit k (box) predicts correction k of subject j through subject j's "
            "kinematics; RMS error (P1-17).")
    return [_markdown(out / "table_p1_3.md", "Table P1-3: Cross-validation between subjects",
                      ["", *(f"trajectories of subject {j}" for j in SUBJECTS)], md, note),
            write_csv(out / "table_p1_3.csv", rows)]


def _figure_p1_7(out, subject: _Subject, fits_at_e, errors_at_e) -> list[pathlib.Path]:
    rows = []
    for e in HORIZONS:
        errs = errors_at_e if e == E else _errors(subject, _leave_one_out(subject, CONSTRAINED, e), e)
        mean, std = _mean_std(errs)
        rows.append({"e": e, "seconds": e * subject.spec.dt, "mean": mean, "std": std,
                     "failed": int(np.isnan(errs).sum())})
    demo = subject.demos[0]
    states = subject.spec.states(demo)
    t = np.arange(len(states)) * subject.spec.dt
    fig = Figure(figsize=(7, 6), tight_layout=True)
    FigureCanvasAgg(fig)
    top, bottom = fig.subplots(2, 1)
    for k, name in ((4, "object joint 1"), (5, "object joint 2")):
        top.plot(t, np.degrees(states[:, k]), label=name)
        top.axhline(np.degrees(subject.params.target[k - 4]), color="k", ls="--", lw=0.7)
    top.axvline(1.4, color="0.5", lw=0.7, ls=":")
    top.set_xlabel("t (s)")
    top.set_ylabel("angle (°)")
    top.set_title(f"Figure P1-7: subject {subject.number}, a recorded correction (reactive part from 1.4 s)")
    top.legend(fontsize=7)
    bottom.errorbar([r["seconds"] for r in rows], [r["mean"] for r in rows], yerr=[r["std"] for r in rows],
                    fmt="-o", capsize=3)
    bottom.set_xlabel("horizon e · Ts (s)")
    bottom.set_ylabel("RMS error (P1-17, °)")
    png = out / "figure_p1_7.png"
    fig.savefig(png, dpi=120)
    return [png, write_csv(out / "figure_p1_7.csv", rows)]
