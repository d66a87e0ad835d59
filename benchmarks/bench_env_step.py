"""Env step time of the built-in envs against Gymnasium's ``Pendulum-v1``, and vector-env throughput.

Part 1 times ``step`` of every built-in state env and of Gymnasium's ``Pendulum-v1``, each
made with ``gym.make`` (so with the same wrappers: order enforcing, passive env checker),
under random in-range actions with a reset at truncation.  The envs are timed in
interleaved rounds so that a shared machine's load affects all of them alike; the script
prints the median µs per step over the rounds and the ratio to ``Pendulum-v1`` of the same
round (median over rounds).

Part 2 (``--vector``) prints the steps per second of
:class:`ioc_envs.envs.vector.StateVectorEnv` with N = 1, 16, 256 copies (N env steps per
call), with the single env's steps per second beside them.

Run::

    OMP_NUM_THREADS=1 python benchmarks/bench_env_step.py [--rounds 15] [--steps 2000] [--vector]
"""

from __future__ import annotations

import argparse
import statistics
import time

import gymnasium as gym
import numpy as np

import ioc_envs  # noqa: F401  (registers the ids)

ENVS = {
    "ConstrainedLQ-v0 (linear)": ("ioc_envs/ConstrainedLQ-v0", {}),
    "ConstrainedLQ-v0 (nonlinear)": ("ioc_envs/ConstrainedLQ-v0", {"system": "nonlinear"}),
    "LQR-v0": ("ioc_envs/LQR-v0", {}),
    "Pendulum-v0": ("ioc_envs/Pendulum-v0", {}),
}
REFERENCE = "Pendulum-v1 (Gymnasium)"


def random_actions(space, shape, seed: int = 0) -> np.ndarray:
    """Uniform actions inside the bounds (inside [-1, 1] where a bound is infinite)."""
    low, high = np.maximum(space.low, -1.0), np.minimum(space.high, 1.0)
    return np.random.default_rng(seed).uniform(low, high, shape + space.shape)


def seconds_per_step(env, actions: np.ndarray) -> float:
    """Seconds per ``step`` call (a single env is reset at truncation, a vector env resets itself)."""
    vector = isinstance(env, gym.vector.VectorEnv)
    env.reset(seed=0)
    start = time.perf_counter()
    for a in actions:
        truncated = env.step(a)[3]
        if not vector and truncated:
            env.reset()
    return (time.perf_counter() - start) / len(actions)


def single_env_table(rounds: int, steps: int) -> None:
    envs = {name: gym.make(env_id, **kw) for name, (env_id, kw) in ENVS.items()}
    envs[REFERENCE] = gym.make("Pendulum-v1")
    actions = {name: random_actions(env.action_space, (steps,)) for name, env in envs.items()}
    times = {name: [] for name in envs}
    for _ in range(rounds):
        for name, env in envs.items():
            times[name].append(seconds_per_step(env, actions[name]))
    print(f"Env step, gym.make, {rounds} interleaved rounds of {steps} steps (median)\n")
    print("| env | µs per step | ratio to Pendulum-v1 |")
    print("|---|---|---|")
    for name in envs:
        ratio = statistics.median(t / r for t, r in zip(times[name], times[REFERENCE]))
        print(f"| {name} | {1e6 * statistics.median(times[name]):.1f} | {ratio:.2f} |")


def vector_table(steps: int) -> None:
    from ioc_envs.envs.vector import StateVectorEnv

    sizes = (1, 16, 256)
    print(f"\nSteps per second (env steps: N per vector call; {steps} calls per N)\n")
    print("| env | single env | " + " | ".join(f"vector N={n}" for n in sizes) + " |")
    print("|---|---|" + "---|" * len(sizes))
    for name, (env_id, kw) in ENVS.items():
        env = gym.make(env_id, **kw)
        row = [1.0 / seconds_per_step(env, random_actions(env.action_space, (steps,)))]
        for n in sizes:
            venv = StateVectorEnv(env_id, n, **kw)
            row.append(n / seconds_per_step(venv, random_actions(venv.single_action_space, (steps, n))))
        print(f"| {name} | " + " | ".join(f"{v:,.0f}" for v in row) + " |")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--rounds", type=int, default=15, help="interleaved rounds (default: %(default)s)")
    parser.add_argument("--steps", type=int, default=2000, help="steps per env and round (default: %(default)s)")
    parser.add_argument("--vector", action="store_true", help="also time the vector env at N = 1, 16, 256")
    args = parser.parse_args()
    single_env_table(args.rounds, args.steps)
    if args.vector:
        vector_table(args.steps)


if __name__ == "__main__":
    main()
