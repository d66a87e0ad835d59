"""Wall time, env steps and true cost of the imitation baselines at their default budgets.

Fits ``gail``, ``airl``, ``bc`` and ``dagger`` (default configuration) on noise-free
demonstrations of ``ConstrainedLQ-v0`` and evaluates every learned policy by closed-loop
rollouts in the env from held-out initial states, next to a uniformly random policy, the
zero input (what an untrained policy does) and the exact expert.

Run::

    python benchmarks/bench_imitation.py [--system linear] [--demos 5] [--seeds 0 1 2] [--heldout 50]

Prints one Markdown row per method and seed (fit wall time, env steps, mean true cost on the
held-out states, median P2-19 input error of ``plan(x0)`` against the expert's plan) and the
reference costs.  Torch uses its default thread count; the timings
are of a shared machine unless you run it on a quiet one.
"""

from __future__ import annotations

import argparse

import gymnasium as gym
import numpy as np

import ioc_envs
import methods
from eval.metrics import closed_loop_costs, normalized_input_errors

ENV = "ioc_envs/ConstrainedLQ-v0"
#: the configuration keys that set each method's budget
BUDGET_FIELDS = {"gail": ("total_timesteps", "n_steps", "n_envs"), "airl": ("total_timesteps", "n_steps", "n_envs"),
                 "bc": ("n_epochs", "batch_size"), "dagger": ("rounds", "episodes_per_round", "bc_batches_per_round")}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--system", default="linear", choices=["linear", "nonlinear"])
    parser.add_argument("--demos", type=int, default=5)
    parser.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2])
    parser.add_argument("--heldout", type=int, default=50)
    parser.add_argument("--method", action="append", help="repeatable (default: gail airl bc dagger)")
    args = parser.parse_args()
    kwargs = {"system": args.system}
    spec, expert = ioc_envs.spec(ENV, **kwargs), ioc_envs.expert(ENV, **kwargs)
    env = gym.make(ENV, **kwargs)
    x0s = ioc_envs.initial_states(ENV, args.heldout, seed=10_000, **kwargs)
    rng = np.random.default_rng(0)
    reference = {
        "random policy": closed_loop_costs(env, lambda obs: rng.uniform(env.action_space.low, env.action_space.high),
                                           x0s).mean(),
        "zero input": closed_loop_costs(env, lambda obs: np.zeros(spec.n_u), x0s).mean(),
        "exact expert": float(np.mean([expert.plan(x0).cost for x0 in x0s])),
    }
    print(f"ConstrainedLQ-v0 ({args.system}), {args.demos} noise-free demonstrations, "
          f"{args.heldout} held-out initial states\n")
    print("| method | seed | budget | fit wall time | env steps | mean true cost | cost / expert | P2-19 median |")
    print("|---|---|---|---|---|---|---|---|")
    for name in args.method or ["gail", "airl", "bc", "dagger"]:
        oracle = {"oracle": expert} if methods.get(name).interactive else {}
        estimator = methods.make(name)
        budget = ", ".join(f"{key}={getattr(estimator, key)}" for key in BUDGET_FIELDS.get(name, ()))
        for seed in args.seeds:
            demos = ioc_envs.demonstrations(ENV, args.demos, seed=seed, **kwargs)
            result = estimator.fit(spec, demos, seed=seed, **oracle)
            cost, error = float("nan"), float("nan")
            if result.ok:
                cost = closed_loop_costs(env, lambda obs: result.policy.predict(obs, deterministic=True)[0], x0s).mean()
                error = float(np.median(normalized_input_errors(result, expert, x0s)))
            print(f"| {name} | {seed} | {budget} | {result.fit_seconds:.1f} s | {result.data_used['env_steps']} "
                  f"| {cost:.2f} | {cost / reference['exact expert']:.2f} | {error:.3f} |", flush=True)
    print()
    for what, cost in reference.items():
        print(f"{what}: mean true cost {cost:.2f}")


if __name__ == "__main__":
    main()
