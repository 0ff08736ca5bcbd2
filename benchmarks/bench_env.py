"""Env throughput: decisions per second per variant and fixed action, and the env's overhead.

Run: ``python benchmarks/bench_env.py [--steps 30]``. For each variant and each
fixed action, times ``env.step`` and, in the same process, the planner +
physics alone (``ClosedLoop.cycle`` with the same model, preset and latency)
for the same number of control cycles; the ratio is the env's overhead
(perception, counterfactual replay, observation, reward). Goal: <= 1.25.
"""

from __future__ import annotations

import argparse
import time

import gymnasium as gym

import ado_gym  # noqa: F401 - registers the ids


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=30)
    parser.add_argument("--variants", nargs="+", default=["ADOOffroadFast-v0", "ADOOffroad-v0"])
    args = parser.parse_args()
    print("| variant | action | decisions/s | env s/decision | planner+physics s | ratio |")
    print("|---|---|---:|---:|---:|---:|")
    for env_id in args.variants:
        env = gym.make(env_id)
        base = env.unwrapped
        for action in range(base.n):
            env.reset(seed=0)
            start = time.perf_counter()
            steps = 0
            for _ in range(args.steps):
                _, _, term, trunc, _ = env.step(action)
                steps += 1
                if term or trunc:
                    break
            env_s = (time.perf_counter() - start) / steps
            # the bare loop: same cycles, same model, same latency, nothing else
            env.reset(seed=0)
            loop = base._loop.loop
            cycles = steps * base.config.decision_every
            start = time.perf_counter()
            for _ in range(cycles):
                loop.cycle(action, latency=base.latency.of)
            bare_s = (time.perf_counter() - start) / steps
            print(f"| {env_id} | {base.model_names[action]} | {1 / env_s:.2f} | {env_s:.3f} | "
                  f"{bare_s:.3f} | {env_s / bare_s:.2f} |")
        env.close()


if __name__ == "__main__":
    main()
