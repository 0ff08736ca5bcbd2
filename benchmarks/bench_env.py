"""Env throughput: decisions per second per variant and fixed action, and the env's overhead.

Run: ``python benchmarks/bench_env.py [--steps 30]``. For each variant and each
fixed action, times ``env.step`` and, in the same process, the planner +
physics alone (``ClosedLoop.cycle`` with the same model, preset and latency)
for the same number of control cycles; the ratio is the env's overhead
(perception, counterfactual replay, observation, reward). Goal: <= 1.25.

The camera variants also render a frame at the camera rate (10 Hz). That render is
the simulator's sensor, not the env's bookkeeping, so a second ratio divides by
planner + physics + render; both are printed.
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
    print("| variant | action | decisions/s | env ms/decision | planner+physics ms | "
          "camera render ms | ratio | ratio incl. render |")
    print("|---|---|---:|---:|---:|---:|---:|---:|")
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
            orchestrated = base._loop
            loop = orchestrated.loop
            cycles = steps * base.config.decision_every
            start = time.perf_counter()
            for _ in range(cycles):
                loop.cycle(action, latency=base.latency.of)
            bare_s = (time.perf_counter() - start) / steps
            # the camera frames the env rendered in those cycles
            frames = (sum(1 for c in range(cycles) if c % orchestrated.camera_every == 0)
                      if orchestrated.use_camera else 0)
            start = time.perf_counter()
            for _ in range(frames):
                loop.world.capture()
            render_s = (time.perf_counter() - start) / steps
            print(f"| {env_id} | {base.model_names[action]} | {1 / env_s:.2f} | "
                  f"{1000 * env_s:.1f} | {1000 * bare_s:.1f} | {1000 * render_s:.1f} | "
                  f"{env_s / bare_s:.2f} | {env_s / (bare_s + render_s):.2f} |")
        env.close()


if __name__ == "__main__":
    main()
