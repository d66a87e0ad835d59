"""The study of P4 on DrivingTrack-v0: Tables P4-3, P4-4, P4-5 and Figures P4-5 to P4-8.

* **Table P4-3** — Q, R, s, n_c, d_min, t_s of each of the five synthetic drivers estimated
  from their drives (Task 1 and Task 2, ``trials`` minutes each; P4: 15 + 15 min) by Variants
  I, II and III, next to the assigned truth (the thesis' Table P4-3 values).
* **Table P4-4** — per variant the measured fit time (median over the drivers) and the
  numbers stored: the drive's states, inputs, lanes and separations for I and II, the
  constant-size statistics for III; the thesis' MATLAB figures as a reference.
* **Figure P4-5** — the parameters against the minutes of Task 1 data used (0 … ``trials``)
  for Variants II and III, five drivers.
* **Table P4-5** — mean speed of Planners C and 1–5 on the circular tracks (500/100/50/25 m):
  the particle-filter planner (:mod:`ioc_envs.envs.driving.planner`) with the common
  parameters (P4-21) and with each driver's Variant II estimates, against the thesis.

* **Figure P4-6** — velocity, centerline error and lateral acceleration against the position
  on the first half of the oval (straight, then the 180° turn): each driver's drive (Task 1)
  and Planner x (Variant II estimates), Planner x (Variant III) and Planner C.
* **Figure P4-7** — the same profiles for the personalisation over time: each driver's drive
  and its Planner x with Variant II estimates from 0 (Planner C), 5, 10 and 30 min of data (the
  first 5 and 10 min of Task 1, and Tasks 1 + 2; with ``trials`` minutes per task: 0, 1/6,
  1/3 and all of the 2 · ``trials`` minutes).
* **Figure P4-8** — both lanes blocked by two slow OVs (30 and 25 km/h, ``traffic="blocking"``):
  velocity and separation over time of Planners C, 1, 2, 3 (Variant II estimates).

Everything is seeded; ``store`` and ``workers`` are not used (the recipe is a
few minutes on one core).
"""

from __future__ import annotations

import pathlib

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

import ioc_envs
import methods
from eval.reproduce import write_csv
from ioc_envs.envs.driving.drivers import COMMON, DRIVERS, DriverParams
from ioc_envs.envs.driving.planner import ParticlePlanner
from ioc_envs.envs.driving.requirements import Requirements, Theta
from ioc_envs.envs.driving.simulate import drive
from ioc_envs.envs.driving.track import CIRCLE_RADII, circle, oval
from ioc_envs.envs.driving.traffic import BLOCKING, Traffic

__all__ = ["run", "figure_p4_6", "figure_p4_7", "figure_p4_8", "TABLE_P4_4", "TABLE_P4_5"]

ENV = "ioc_envs/DrivingTrack-v0"
VARIANTS = ("kalman-inverse-i", "kalman-inverse-ii", "kalman-inverse-iii")
#: Table P4-4 (MATLAB + mex): CPU seconds and kB of data for 30 min of driving
TABLE_P4_4 = {"kalman-inverse-i": (408.0, 1440.0), "kalman-inverse-ii": (3.63, 1440.0),
              "kalman-inverse-iii": (0.356, 0.44)}
#: Table P4-5 (km/h): radius -> Planner C, 1..5
TABLE_P4_5 = {500.0: (46.4, 46.0, 40.0, 49.7, 44.6, 44.3), 100.0: (41.0, 36.4, 26.0, 49.3, 34.5, 34.1),
              50.0: (35.6, 29.7, 19.4, 49.0, 27.7, 27.5), 25.0: (28.3, 23.2, 13.8, 48.2, 20.8, 20.7)}
PARAMS = ("Q11", "Q22", "R11", "R22", "R23", "R24", "R33", "R34", "R44", "s", "n_c", "d_min", "t_s")


def _flat(Q, R, theta) -> dict:
    return {"Q11": Q[0, 0], "Q22": Q[1, 1], "R11": R[0, 0], "R22": R[1, 1], "R23": R[1, 2], "R24": R[1, 3],
            "R33": R[2, 2], "R34": R[2, 3], "R44": R[3, 3], **dict(zip(("s", "n_c", "d_min", "t_s"), theta))}


def _estimate(result) -> tuple[dict, DriverParams]:
    p = result.params
    theta = [float(p[n]) for n in ("s", "n_c", "d_min", "t_s")]
    return _flat(p["Q"], p["R"], theta), DriverParams(result.method, p["Q"], p["R"], Theta(*theta))


def _drives(driver: str, minutes: float) -> list:
    return [ioc_envs.driving_logs(ENV, 1, seed=seed, driver=driver, traffic=traffic, minutes=minutes)[0]
            for seed, traffic in ((0, "none"), (1, "table-p4-2"))]


def _markdown(path: pathlib.Path, header: list[str], rows: list[list]) -> pathlib.Path:
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    lines += ["| " + " | ".join(f"{v:.4g}" if isinstance(v, float) else str(v) for v in row) + " |" for row in rows]
    path.write_text("\n".join(lines) + "\n")
    return path


def _mean_speed(params: DriverParams, radius: float, steps: int) -> float:
    req = Requirements(circle(radius))
    log = drive(ParticlePlanner(params, req), req, Traffic(), steps, np.random.default_rng(0), name=params.name)
    return float(log.states[steps // 4:, 3].mean() * 3.6)


def run(out: pathlib.Path, *, trials: int | None = None, store: pathlib.Path | None = None,
        workers: int = 1) -> list[pathlib.Path]:
    """Write the tables and the figure into ``out``; ``trials`` = minutes per task (default 15)."""
    out = pathlib.Path(out)
    out.mkdir(parents=True, exist_ok=True)
    minutes = 15.0 if trials is None else float(trials)
    planner_steps = 240 if trials is None else 40
    spec = ioc_envs.spec(ENV)
    rows, fitted, seconds, stored, over_time = [], {}, {v: [] for v in VARIANTS}, {}, {}
    for driver, truth in DRIVERS.items():
        logs = _drives(driver, minutes)
        variant2 = methods.make("kalman-inverse-ii")
        over_time[driver] = [("0 min", COMMON)] + [
            (f"{m:.3g} min", _estimate(variant2.fit(spec, [logs[0].window(0, int(m * 120))]))[1])
            for m in (2 * minutes / 6, 2 * minutes / 3)]
        rows.append({"driver": driver, "variant": "truth (Table P4-3)", **_flat(truth.Q, truth.R, truth.theta.array())})
        for variant in VARIANTS:
            result = methods.make(variant).fit(spec, logs)
            flat, params = _estimate(result)
            rows.append({"driver": driver, "variant": variant, **flat, "status": result.status})
            seconds[variant].append(result.fit_seconds)
            fitted[(driver, variant)] = params
            if variant == "kalman-inverse-ii":
                over_time[driver].append((f"{2 * minutes:g} min", params))
            stored[variant] = result.diagnostics.get("stored_numbers", sum(
                log.states.size + log.inputs.size + 2 * (log.steps + 1) for log in logs))
    files = [write_csv(out / "table_p4_3.csv", [{**r, "status": r.get("status", "")} for r in rows])]
    files.append(_markdown(out / "table_p4_3.md", ["driver", "variant", *PARAMS],
                           [[r["driver"], r["variant"], *(float(r[k]) for k in PARAMS)] for r in rows]))
    table4 = [[v, float(np.median(seconds[v])), TABLE_P4_4[v][0], stored[v], stored[v] * 8 / 1000, TABLE_P4_4[v][1]]
              for v in VARIANTS]
    files.append(_markdown(out / "table_p4_4.md", ["variant", f"fit s ({2 * minutes:g} min)", "thesis s (30 min)",
                                                   "numbers stored", "kB", "thesis kB"], table4))
    files += _figure_p4_5(out, minutes, spec)
    speeds = []
    for radius in CIRCLE_RADII:
        ours = [_mean_speed(COMMON, radius, planner_steps)]
        ours += [_mean_speed(fitted[(d, "kalman-inverse-ii")], radius, planner_steps) for d in DRIVERS]
        truth = [_mean_speed(p, radius, planner_steps) for p in DRIVERS.values()]
        speeds.append([radius, *ours, *truth, *TABLE_P4_5[radius]])
    header = ["radius m"] + [f"Planner {n}" for n in ("C", 1, 2, 3, 4, 5)] + [f"true {i}" for i in range(1, 6)] \
        + [f"thesis {n}" for n in ("C", 1, 2, 3, 4, 5)]
    files.append(_markdown(out / "table_p4_5.md", header, speeds))
    planners = {d: (fitted[(d, "kalman-inverse-ii")], fitted[(d, "kalman-inverse-iii")]) for d in DRIVERS}
    files += figure_p4_6(out, planners, minutes)
    files += figure_p4_7(out, over_time, minutes, planner_steps)
    files += figure_p4_8(out, {"C": COMMON, **{d[-1]: planners[d][0] for d in ("driver1", "driver2", "driver3")}},
                         steps=240 if trials is None else 40)
    return files


def _profile(log, requirements: Requirements, source: str, driver: str) -> list[dict]:
    """Velocity, centerline error and lateral acceleration on the first half of the oval, per step."""
    track = requirements.track
    frame = track.project(log.states[:, :2])
    half = frame.progress < track.length / 2
    error = frame.offset - track.lane_offset(log.context.lane)
    ay = log.requirement("a_y")
    return [{"driver": driver, "source": source, "position": float(p), "velocity_kmh": float(v * 3.6),
             "centerline_error": float(e), "a_y": float(a)}
            for p, v, e, a, keep in zip(frame.progress, log.states[:, 3], error, ay, half) if keep]


def figure_p4_6(out: pathlib.Path, planners: dict, minutes: float) -> list[pathlib.Path]:
    """Figure P4-6: drivers (Task 1) vs their planners (Variant II, Variant III) and Planner C."""
    steps = int(round(minutes * 60 / 0.5))
    rows = [row for driver, (variant2, variant3) in planners.items() for row in _profiles(
        driver, minutes, [("planner II", variant2), ("planner III", variant3), ("planner C", COMMON)], steps)]
    styles = {"driver": "k.", "planner II": "C0.", "planner III": "C1.", "planner C": "C4."}
    return _profile_figure(out / "figure_p4_6", rows, list(planners), styles)


def figure_p4_7(out: pathlib.Path, over_time: dict, minutes: float, steps: int) -> list[pathlib.Path]:
    """Figure P4-7: drivers (Task 1) vs Planner x after increasing durations of training.

    Parameters
    ----------
    over_time : dict
        Driver name -> list of (label, DriverParams): the common parameters ("0 min") and the
        Variant II estimates from more and more data, in order.
    minutes : float
        Length of the drivers' Task 1 drives.
    steps : int
        Steps each planner drives (from the start of a straight).
    """
    rows = [row for driver, planners in over_time.items()
            for row in _profiles(driver, minutes, [(f"planner {label}", p) for label, p in planners], steps)]
    labels = [f"planner {label}" for label, _ in next(iter(over_time.values()))]
    styles = {"driver": "k.", **dict(zip(labels, ("C4.", "C8.", "C6.", "C0.")))}
    return _profile_figure(out / "figure_p4_7", rows, list(over_time), styles)


def _profiles(driver: str, minutes: float, planners: list, steps: int) -> list[dict]:
    """The profile rows of the driver's Task 1 drive and of each (source, DriverParams) planner's drive."""
    req = Requirements(oval())
    rows = _profile(ioc_envs.driving_logs(ENV, 1, seed=0, driver=driver, minutes=minutes)[0], req, "driver", driver)
    for source, params in planners:
        planned = drive(ParticlePlanner(params, req), req, Traffic(), steps, np.random.default_rng(0), name=source)
        rows += _profile(planned, req, source, driver)
    return rows


def _profile_figure(stem: pathlib.Path, rows: list[dict], drivers: list[str], styles: dict) -> list[pathlib.Path]:
    """Velocity, centerline error and lateral acceleration (rows) against the position for each
    driver (columns), one marker style per source; the PNG and the CSV of ``rows``."""
    fig = Figure(figsize=(14, 8))
    FigureCanvasAgg(fig)
    for j, driver in enumerate(drivers):
        for i, key in enumerate(("velocity_kmh", "centerline_error", "a_y")):
            ax = fig.add_subplot(3, len(drivers), i * len(drivers) + j + 1)
            for source, style in styles.items():
                picked = [r for r in rows if r["driver"] == driver and r["source"] == source]
                ax.plot([r["position"] for r in picked], [r[key] for r in picked], style, ms=1.5, label=source)
            ax.set_title(f"{driver}: {key}", fontsize=8)
    fig.axes[0].legend(fontsize=6, markerscale=4)
    fig.tight_layout()
    png = stem.with_suffix(".png")
    fig.savefig(png, dpi=90)
    return [png, write_csv(stem.with_suffix(".csv"), rows)]


def figure_p4_8(out: pathlib.Path, planners: dict, steps: int = 240) -> list[pathlib.Path]:
    """Figure P4-8: both lanes blocked by slow OVs (30 and 25 km/h); velocity and separation over time."""
    req, rows = Requirements(oval()), []
    for label, params in planners.items():
        log = drive(ParticlePlanner(params, req, BLOCKING), req, BLOCKING, steps, np.random.default_rng(0),
                    name=f"planner {label}")
        rows += [{"planner": label, "time": float(t), "velocity_kmh": float(v * 3.6), "separation": float(d),
                  "lane": int(lane)} for t, v, d, lane in zip(log.time, log.states[:, 3], log.context.separation,
                                                             log.context.lane)]
    fig = Figure(figsize=(9, 6))
    FigureCanvasAgg(fig)
    for i, key in enumerate(("velocity_kmh", "separation")):
        ax = fig.add_subplot(2, 1, i + 1)
        for label in planners:
            picked = [r for r in rows if r["planner"] == label]
            ax.plot([r["time"] for r in picked], [min(r[key], 200.0) for r in picked], label=f"Planner {label}")
        ax.set_ylabel(key)
    fig.axes[0].legend(fontsize=7)
    fig.axes[1].set_xlabel("t (s)")
    fig.tight_layout()
    png = out / "figure_p4_8.png"
    fig.savefig(png, dpi=100)
    return [png, write_csv(out / "figure_p4_8.csv", rows)]


def _figure_p4_5(out: pathlib.Path, minutes: float, spec) -> list[pathlib.Path]:
    """Figure P4-5: Variant II (solid) and III (dashed) estimates against minutes of Task 1 data."""
    points = np.linspace(minutes / 5, minutes, 5)
    shown = ("s", "n_c", "Q11", "R22", "R23", "R33")
    rows = []
    for driver in DRIVERS:
        log = ioc_envs.driving_logs(ENV, 1, seed=0, driver=driver, minutes=minutes)[0]
        rows.append({"driver": driver, "variant": "common", "minutes": 0.0,
                     **_flat(COMMON.Q, COMMON.R, COMMON.theta.array())})
        for m in points:
            part = [log.window(0, int(round(m * 60 / log.dt)))]
            for variant in VARIANTS[1:]:
                rows.append({"driver": driver, "variant": variant, "minutes": float(m),
                             **_estimate(methods.make(variant).fit(spec, part))[0]})
    fig = Figure(figsize=(12, 6))
    FigureCanvasAgg(fig)
    for i, key in enumerate(shown):
        ax = fig.add_subplot(2, 3, i + 1)
        for j, driver in enumerate(DRIVERS):
            for variant, style in (("kalman-inverse-ii", "-"), ("kalman-inverse-iii", "--")):
                picked = [r for r in rows if r["driver"] == driver and r["variant"] in ("common", variant)]
                ax.plot([r["minutes"] for r in picked], [r[key] for r in picked], style, color=f"C{j}",
                        label=driver if variant.endswith("-ii") else None)
        ax.set_title(key)
        ax.set_xlabel("minutes of Task 1")
    fig.axes[0].legend(fontsize=7)
    fig.tight_layout()
    png = out / "figure_p4_5.png"
    fig.savefig(png, dpi=100)
    return [png, write_csv(out / "figure_p4_5.csv", rows)]
