"""Timing of one evaluation of a setting on the GaitSettings-v0 plant (issue 15, item 1).

Target: one evaluation — 15 gait cycles on the MuJoCo plant (3 transient), the 48 features
of Table P3-3 with sensor noise and the therapist's ratings — in at most 1 s on one core.
The settings are the physiological ones of the test subjects of Table P3-7 with the orthosis
speed at the slowest value the subjects' physiological settings use and at the extremes
of Table P3-1 (0.15 is the slowest cadence: about 71 s of walking simulated).

Run::

    python -m benchmarks.bench_gait_plant [--subjects 3] [--threads 1]

Prints the median and worst wall time per orthosis speed.
"""

from __future__ import annotations

import argparse
import os
import time


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--subjects", type=int, default=3)
    parser.add_argument("--threads", type=int, default=1)
    args = parser.parse_args()
    os.environ.setdefault("OMP_NUM_THREADS", str(args.threads))

    import numpy as np

    from ioc_envs.envs.gait.session import Session, physiological_walk
    from ioc_envs.envs.gait.subjects import subject, subject_names

    names = subject_names("test")[:args.subjects]
    for name in names:
        physiological_walk(name)              # the subject's reference walk, computed once per subject
    for orthosis_speed in (None, 0.15, 0.8):
        times = []
        for i, name in enumerate(names):
            session = Session(name, "therapist-1", np.random.default_rng(i))
            settings = subject(name).physiological.copy()
            if orthosis_speed is not None:
                settings[5] = orthosis_speed
            start = time.perf_counter()
            session.evaluate(settings)
            times.append(time.perf_counter() - start)
        label = "physiological" if orthosis_speed is None else f"{orthosis_speed:.2f}"
        print(f"orthosis speed {label:>13s}: median {np.median(times):.3f} s, worst {max(times):.3f} s "
              f"({len(times)} subjects)")


if __name__ == "__main__":
    main()
