"""Figures P1-1 and P1-2 (P1 §3): shortest-path vs finite-horizon IOC on ``Pendulum-v0``.

* **Figure P1-1** — :math:`Q^{gt} = I`, :math:`r^{gt} = 0`: the learned :math:`Q` from segments
  :math:`[0, t_e]` against :math:`t_e` (log scale, 0.1 s to 100 s), for ``shortest-path``
  (middle) and the finite-horizon methods ``kkt-finite-horizon`` and ``ml-finite-horizon``
  (bottom; the maximum-likelihood method up to 5 s, its Hessians cost O(e^3)).  The bound
  |u| <= 5 is never active here, so no candidate constraints are used.
* **Figure P1-2** — :math:`Q^{gt} = 10 I`, :math:`r^{gt} = 1`: 2 s segments
  :math:`[t_i, t_i + 2]` against :math:`t_i \\in [0, 3]` s: ``shortest-path`` with the input
  candidates (P1-13) — Q, r, the candidate bounds :math:`g_u, g_l` and the multiplier sums
  :math:`\\Lambda_1, \\Lambda_2` (P1-11; plotted as the force beyond the fit's misfit scaled by
  the cost's terms, the measure the threshold applies to, :mod:`methods.shortest_path`; the CSV
  has both) —, ``shortest-path`` without candidates, and ``kkt-finite-horizon`` with candidates,
  which identifies u <= 5 for :math:`t_i < 0.96` s as the thesis reports and nothing after: the
  bounds its multipliers took up there (e.g. "u >= -0.2246" from 2.2 s, share 3.3e-3 of the
  cost's terms) were the misfit of a finite horizon on infinite-horizon data, no larger than the
  misfit it leaves at the neighbouring steps.

Each figure is a PNG plus a CSV of every plotted number.  The data are noise-free expert
demonstrations of the default initial state (1.65, 0), deterministic, so ``store`` and
``workers`` are not needed; ``trials`` sets the number of segment positions per figure.

A note on :math:`Q_{12}`: along the Euler dynamics :math:`\\sum_i 2x_{1,i}x_{2,i}` telescopes to
:math:`(x_{1,e}^2 - x_{1,0}^2)/T_s - T_s\\sum_i x_{2,i}^2`, so on shortest paths (and in the
infinite-horizon problem itself) only :math:`Q_{22} - T_sQ_{12}` is determined;
``shortest-path`` reports the least-norm equivalent Q (:math:`Q_{12} = -T_sQ_{22}/2`, within
0.5% of the truth).  The finite-horizon methods instead use :math:`Q_{12}` as a terminal cost
:math:`(Q_{12}/T_s)x_{1,e}^2` that mimics the missing infinite-horizon tail, hence
:math:`Q_{12} \\approx 1` in Figure P1-1 for long segments, until the end state is so close to
rest that the direction becomes numerically unidentified there too.
"""

from __future__ import annotations

import pathlib

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

import ioc_envs
import methods
from eval.reproduce import write_csv
from ioc_envs.segments import segment, steps_of

__all__ = ["run", "figure_p1_1", "figure_p1_2"]

ENV = "ioc_envs/Pendulum-v0"
Q_NAMES = ("Q11", "Q12", "Q22")
ML_MAX_SECONDS = 5.0


def _row(t, method: str, result, **extra) -> dict:
    """One CSV row: segment position, method, learned parameters, status."""
    theta = result.params.get("theta", np.full(5, np.nan))
    row = {"t": float(t), "method": method, **{k: float(v) for k, v in zip(Q_NAMES + ("r",), theta[:4])},
           "status": result.status, "fit_seconds": float(result.fit_seconds)}
    row.update(extra)
    return row


def _trajectory_panel(ax, spec, demo, u_max: float | None) -> None:
    states, inputs = spec.states(demo), spec.inputs(demo)
    t = np.arange(len(states)) * spec.dt
    ax.plot(t, states[:, 0], label=r"$\theta$ (rad)")
    ax.plot(t, states[:, 1], label=r"$\dot\theta$ (rad/s)")
    ax.step(t[:-1], inputs[:, 0], where="post", label="u (Nm)")
    if u_max is not None:
        ax.axhline(u_max, color="k", lw=0.6, ls=":")
    ax.set_xlabel("t (s)")
    ax.legend(loc="upper right", fontsize=7, ncol=3)


def _series(rows, method, key):
    picked = [r for r in rows if r["method"] == method]
    return np.array([r["t"] for r in picked]), np.array([r[key] for r in picked], dtype=float)


def figure_p1_1(out: pathlib.Path, points: int = 20) -> list[pathlib.Path]:
    """Figure P1-1: learned Q against the segment end t_e (Q_gt = I, r_gt = 0)."""
    kwargs = {"Q": ((1.0, 0.0), (0.0, 1.0)), "r": 0.0, "demo_seconds": 100.0}
    spec = ioc_envs.spec(ENV, **kwargs)
    demo = ioc_envs.demonstrations(ENV, 1, seed=0, **kwargs)[0]
    ends = np.logspace(-1.0, 2.0, points)
    estimators = {"shortest-path": methods.make("shortest-path", candidates="none"),
                  "kkt-finite-horizon": methods.make("kkt-finite-horizon", candidates="none"),
                  "ml-finite-horizon": methods.make("ml-finite-horizon")}
    rows = []
    for t_e in ends:
        piece = segment(spec, demo, 0, max(steps_of(spec, t_e), 1))
        for name, estimator in estimators.items():
            if name == "ml-finite-horizon" and t_e > ML_MAX_SECONDS:
                continue
            rows.append(_row(t_e, name, estimator.fit(spec, [piece])))
    fig = Figure(figsize=(7, 8), tight_layout=True)
    FigureCanvasAgg(fig)
    top, middle, bottom = fig.subplots(3, 1)
    _trajectory_panel(top, spec, segment(spec, demo, 0, steps_of(spec, 10.0)), None)
    top.set_title(r"Figure P1-1: $Q^{gt} = I$, $r^{gt} = 0$, segments $[0, t_e]$")
    for ax, names in ((middle, ["shortest-path"]), (bottom, ["kkt-finite-horizon", "ml-finite-horizon"])):
        for name, style in zip(names, ("-o", "--s")):
            for key, color in zip(Q_NAMES, ("C0", "C1", "C2")):
                t, v = _series(rows, name, key)
                ax.semilogx(t, v, style, color=color, ms=3, label=f"{key} ({name})")
        for truth in (0.0, 1.0):
            ax.axhline(truth, color="k", lw=0.6, ls=":")
        ax.set_xlabel(r"$t_e$ (s)")
        ax.legend(fontsize=6, ncol=2)
    middle.set_ylim(-0.5, 1.5)
    bottom.set_ylim(-1.0, 5.0)
    png = out / "figure_p1_1.png"
    fig.savefig(png, dpi=120)
    return [png, write_csv(out / "figure_p1_1.csv", rows)]


def figure_p1_2(out: pathlib.Path, points: int = 31) -> list[pathlib.Path]:
    """Figure P1-2: 2 s segments with and without candidate constraints (Q_gt = 10 I, r_gt = 1)."""
    spec = ioc_envs.spec(ENV)
    demo = ioc_envs.demonstrations(ENV, 1, seed=0, demo_seconds=5.0)[0]
    starts = np.linspace(0.0, 3.0, points)
    runs = {"shortest-path": methods.make("shortest-path"),
            "shortest-path[no candidates]": methods.make("shortest-path", candidates="none"),
            "kkt-finite-horizon": methods.make("kkt-finite-horizon")}
    rows = []
    for t_i in starts:
        piece = segment(spec, demo, steps_of(spec, t_i), steps_of(spec, 2.0))
        u = spec.inputs(piece)[:, 0]
        for name, estimator in runs.items():
            result = estimator.fit(spec, [piece])
            cands = result.diagnostics.get("candidates", [])
            lam = [c["Lambda"] for c in cands] + [np.nan, np.nan]
            scaled = [c["Lambda_scaled"] for c in cands] + [np.nan, np.nan]
            rows.append(_row(t_i, name, result, g_u=float(u.max()), g_l=float((-u).max()),
                             Lambda_1=float(lam[0]), Lambda_2=float(lam[1]),
                             Lambda_1_scaled=float(scaled[0]), Lambda_2_scaled=float(scaled[1]),
                             identified="; ".join(result.identified_labels)))
    fig = Figure(figsize=(7, 11), tight_layout=True)
    FigureCanvasAgg(fig)
    axes = fig.subplots(5, 1)
    _trajectory_panel(axes[0], spec, demo, 5.0)
    axes[0].set_title(r"Figure P1-2: $Q^{gt} = 10I$, $r^{gt} = 1$, segments $[t_i, t_i + 2\,s]$")
    for ax, name, title in ((axes[1], "shortest-path", "shortest path, candidates u <= g_u, -u <= g_l"),
                            (axes[3], "shortest-path[no candidates]", "shortest path, no candidates"),
                            (axes[4], "kkt-finite-horizon", "finite-horizon KKT, candidates")):
        for key, color in zip(Q_NAMES + ("r",), ("C0", "C1", "C2", "C3")):
            t, v = _series(rows, name, key)
            ax.plot(t, v, "-o", color=color, ms=3, label=key)
        for truth in (0.0, 1.0, 10.0):
            ax.axhline(truth, color="k", lw=0.6, ls=":")
        ax.set_title(title, fontsize=8)
        ax.set_ylim(-2.0, 40.0)
        ax.legend(fontsize=6, ncol=4)
    twin = axes[1].twinx()
    for key, marker, color in (("g_u", "D", "C3"), ("g_l", "^", "C2")):
        t, v = _series(rows, "shortest-path", key)
        twin.plot(t, v, marker, color=color, ms=3, mfc="none", label=key)
    twin.set_ylabel("g (Nm)")
    twin.legend(fontsize=6, loc="center right")
    for name, style in (("shortest-path", "-o"), ("kkt-finite-horizon", "--s")):
        for key, color in (("Lambda_1_scaled", "C3"), ("Lambda_2_scaled", "C2")):
            t, v = _series(rows, name, key)
            axes[2].semilogy(t, np.maximum(v, 1e-12), style, color=color, ms=3, label=f"{key} ({name})")
    axes[2].axhline(methods.get("shortest-path").threshold, color="k", lw=0.6, ls=":")
    axes[2].set_title(r"scaled multiplier sums $\tilde\Lambda_j$ (P1-11: force beyond the fit's misfit over the "
                      r"cost's terms, methods.shortest_path), threshold dotted; raw $\Lambda_j$ in the CSV", fontsize=8)
    axes[2].legend(fontsize=6, ncol=2)
    axes[-1].set_xlabel(r"$t_i$ (s)")
    png = out / "figure_p1_2.png"
    fig.savefig(png, dpi=120)
    return [png, write_csv(out / "figure_p1_2.csv", rows)]


def run(out: pathlib.Path, *, trials: int | None = None, store: pathlib.Path | None = None,
        workers: int = 1) -> list[pathlib.Path]:
    """Write Figures P1-1 and P1-2 (PNG + CSV) into ``out``.

    Parameters
    ----------
    out : pathlib.Path
        Output directory (created).
    trials : int, optional
        Segment positions per figure (default 20 segment ends, 31 segment starts).
    store, workers
        Unused: the recipe is deterministic and takes about two minutes on one core.
    """
    out = pathlib.Path(out)
    out.mkdir(parents=True, exist_ok=True)
    return figure_p1_1(out, trials or 20) + figure_p1_2(out, trials or 31)
