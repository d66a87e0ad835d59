"""Closed-loop trials of Table P3-7 on GaitSettings-v0: the controller of P3 beside the baselines (issue 15).

Collects the Table P3-2 ratings of the 16 training subjects (seed 0), fits ``ratings-reward``
(S = 2, its defaults) and its unconstrained-W variant, and runs every agent of
``ioc-bench reproduce p3``'s Table P3-7 (:func:`eval.gait_trials.closed_loop_trials`: every
scenario the plant produces on each given test subject) — the numbers quoted in
``methods/ratings_reward.py``.  With ``--stopping`` it also prints, per test subject, the
controller's :math:`\\max_k|\\Delta s^k|` (P3 §4.4) at the subject's physiological settings.

Run::

    python -m benchmarks.bench_gait_closed_loop [--subjects test-03,test-05,test-08] [--stopping]

About 15 minutes on one loaded core for the default three subjects (the scenario searches and
up to 21 walks per trial).
"""

from __future__ import annotations

import argparse
import os
import time


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--subjects", default="test-03,test-05,test-08")
    parser.add_argument("--stopping", action="store_true")
    args = parser.parse_args()
    os.environ.setdefault("OMP_NUM_THREADS", "1")

    import numpy as np

    import ioc_envs
    from eval.gait_trials import closed_loop_trials
    from eval.reproduce.p3 import ENV, table_p3_7_agents
    from ioc_envs.envs.gait.collection import collect_ratings
    from ioc_envs.envs.gait.session import Session
    from ioc_envs.envs.gait.settings import normalise
    from ioc_envs.envs.gait.subjects import subject

    subjects = args.subjects.split(",")
    spec, data = ioc_envs.spec(ENV), collect_ratings(seed=0)
    agents = table_p3_7_agents(spec, data)
    if args.stopping:
        policy = agents["ratings-reward"].policy
        for name in subjects:
            s = subject(name).physiological
            e = Session(name, "therapist-1", np.random.default_rng(0)).evaluate(s)
            ds = policy.adaptation(e.features, normalise(s))
            print(f"{name}: max|ds| at the physiological settings {np.abs(ds).max():.3f} "
                  f"(beta {policy.beta}), action {policy.action(e.features, normalise(s))}")
    for label, agent in agents.items():
        start = time.perf_counter()
        rows = closed_loop_trials(agent, subjects, label)
        reached = [r["adaptations"] for r in rows if r["reached"]]
        print(f"{label}: {len(rows)} trials, reached {len(reached) / len(rows):.2f}, "
              f"APT {np.mean(reached) if reached else float('nan'):.1f}, "
              f"ratings per trial {np.mean([r['ratings_consumed'] for r in rows]):.1f}, "
              f"improved {np.nanmean([r['improved'] for r in rows]):.2f}, "
              f"not degraded {np.nanmean([r['not_degraded'] for r in rows]):.2f} "
              f"({time.perf_counter() - start:.0f} s)", flush=True)


if __name__ == "__main__":
    main()
