"""The particle-filter planner of DrivingTrack-v0: time per planned step and Table P4-5.

Target of issue 16 item 9: faster than real time, one 0.5 s step planned in <= 50 ms.

Run::

    python benchmarks/bench_driving_planner.py [--steps 240] [--particles 64] [--horizon 6]

Prints the median time per planned step on the oval with the Table P4-2 traffic, and the
mean speed of Planners C and 1-5 (the parameters of P4-21 and Table P4-3) on the circular
tracks of Table P4-5 next to the thesis' values.
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from ioc_envs.envs.driving.drivers import COMMON, DRIVERS
from ioc_envs.envs.driving.planner import HORIZON, PARTICLES, ParticlePlanner
from ioc_envs.envs.driving.requirements import Requirements
from ioc_envs.envs.driving.simulate import start_state
from ioc_envs.envs.driving.track import circle, oval
from ioc_envs.envs.driving.traffic import TABLE_P4_2, Traffic

TABLE_P4_5 = {500: (46.4, 46.0, 40.0, 49.7, 44.6, 44.3), 100: (41.0, 36.4, 26.0, 49.3, 34.5, 34.1),
              50: (35.6, 29.7, 19.4, 49.0, 27.7, 27.5), 25: (28.3, 23.2, 13.8, 48.2, 20.8, 20.7)}


def run(planner: ParticlePlanner, traffic: Traffic, steps: int, seed: int):
    """Closed loop of the planner; the states and the time of every planning step."""
    req, rng = planner.requirements, np.random.default_rng(seed)
    x, lane, states, seconds = start_state(req), 0, [], []
    obstacles = traffic.at(0.5 * np.arange(steps + 1), req.track)
    for k in range(1, steps + 1):
        start = time.perf_counter()
        lane = planner.lane(req.vehicle.f(x), lane, obstacles[k])
        u = planner.decide(x, lane, obstacles[k], rng)
        seconds.append(time.perf_counter() - start)
        x = req.vehicle.step(x, u)
        states.append(x)
    return np.array(states), np.array(seconds)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=240)
    parser.add_argument("--particles", type=int, default=PARTICLES)
    parser.add_argument("--horizon", type=int, default=HORIZON)
    args = parser.parse_args()
    kw = {"particles": args.particles, "horizon": args.horizon}
    _, seconds = run(ParticlePlanner(COMMON, Requirements(oval()), TABLE_P4_2, **kw), TABLE_P4_2, args.steps, 0)
    print(f"{args.particles} particles, horizon {args.horizon}: median {np.median(seconds) * 1e3:.1f} ms per 0.5 s "
          f"step (max {seconds.max() * 1e3:.1f} ms), oval with Table P4-2 traffic")
    names = ["C"] + [str(i) for i in range(1, 6)]
    print("Table P4-5 (mean speed km/h, ours / thesis):")
    print("radius  " + "  ".join(f"{'Planner ' + n:>15s}" for n in names))
    for radius, thesis in TABLE_P4_5.items():
        req = Requirements(circle(radius))
        speeds = [run(ParticlePlanner(p, req, **kw), Traffic(), args.steps, 0)[0][args.steps // 4:, 3].mean() * 3.6
                  for p in (COMMON, *DRIVERS.values())]
        print(f"{radius:5d} m " + "  ".join(f"{s:7.1f} / {t:5.1f}" for s, t in zip(speeds, thesis)))


if __name__ == "__main__":
    main()
