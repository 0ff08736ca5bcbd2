"""Env throughput: decisions per second per variant and fixed action, and the env's overhead.

Run: ``python benchmarks/bench_env.py [--steps 30]``. For each variant and each
fixed action, times ``env.step`` over one episode and, inside those same steps,
the time spent in the planner + physics (``ClosedLoop.cycle``: MPPI with the
model, latency, simulation). Their ratio is the env's overhead (perception,
counterfactual replay, observation, reward, bookkeeping). Goal: <= 1.25. Timing
both inside the same steps makes the ratio immune to this machine's drift (a
separate bare run drifted by 10-20 % and gave ratios below 1).

The camera variants also render a frame at the camera rate (10 Hz). That render is
the simulator's sensor, not the env's bookkeeping, so a second ratio divides by
planner + physics + render; both are printed.

``--baseline-course`` (default ``testbed``) adds, for every variant, the same env on that
smaller course and its start (no jitter): the id's decisions per second over that
baseline's, measured in the same run, is the ``vs baseline course`` column (what the
12 x 12 m maps, hazards and soil cost against an 8 x 8 m mostly rigid course).

The last column is the median MPPI call in the loop (``PlanResult.time_s`` of each
control cycle): the planner between physics steps, perception and replays, rather
than called back to back as in ``bench_mppi``. The control period is 20 ms.
"""

from __future__ import annotations

import argparse
import statistics
import time

import gymnasium as gym
from timing import cli_main

import ado_gym
from ado_gym.cli.options import positive_int
from ado_gym.terrain.courses import COURSE_NAMES


class _Timed:
    """Wraps a bound method and sums the wall time spent in it, s; ``record`` (optional)
    maps each call's result to a value kept in ``kept``."""

    def __init__(self, obj, name: str, record=None) -> None:
        self.obj, self.name, self.inner, self.total = obj, name, getattr(obj, name), 0.0
        self.record, self.kept = record, []
        setattr(obj, name, self)

    def __call__(self, *args, **kwargs):
        start = time.perf_counter()
        try:
            result = self.inner(*args, **kwargs)
        finally:
            self.total += time.perf_counter() - start
        if self.record is not None:
            self.kept.append(self.record(result))
        return result

    def restore(self) -> None:
        setattr(self.obj, self.name, self.inner)


def measure(env, action: int, steps: int) -> tuple[float, float, float, float]:
    """(env, planner + physics, camera render) seconds per decision over ``steps`` steps
    of one seed-0 episode with a fixed action, all timed inside the same steps, and the
    median MPPI call in them, s."""
    base = env.unwrapped
    env.reset(seed=0)
    loop = base._loop.loop
    cycle = _Timed(loop, "cycle", record=lambda c: c.plan.time_s)
    render = _Timed(loop.world, "capture")
    try:
        start = time.perf_counter()
        done = 0
        for _ in range(steps):
            _, _, term, trunc, _ = env.step(action)
            done += 1
            if term or trunc:
                break
        total = time.perf_counter() - start
    finally:
        cycle.restore()
        render.restore()
    return total / done, cycle.total / done, render.total / done, statistics.median(cycle.kept)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=positive_int, default=30)
    parser.add_argument(
        "--variants",
        nargs="+",
        choices=ado_gym.ENV_IDS,
        default=["ADOOffroadFast-v0", "ADOOffroad-v0"],
    )
    parser.add_argument(
        "--baseline-course",
        choices=("", *COURSE_NAMES),
        default="testbed",
        help="baseline course ('' for none)",
    )
    args = parser.parse_args()
    print(
        "| variant | action | decisions/s | env ms/decision | planner+physics ms | "
        "camera render ms | ratio | ratio incl. render | MPPI ms per plan | vs baseline course |"
    )
    print("|---|---|---:|---:|---:|---:|---:|---:|---:|---:|")
    for env_id in args.variants:
        runs = [("", {})]
        if args.baseline_course:
            runs.append(
                (
                    f" on {args.baseline_course}",
                    {"course": args.baseline_course, "start_jitter": 0.0},
                )
            )
        rate = {}
        for label, kwargs in runs:
            env = gym.make(env_id, **kwargs)
            base = env.unwrapped
            for action in range(base.n):
                env_s, bare_s, render_s, plan_s = measure(env, action, args.steps)
                rate[label, action] = 1 / env_s
                versus = f"{rate['', action] * env_s:.2f}" if label else ""
                print(
                    f"| {env_id}{label} | {base.model_names[action]} | {1 / env_s:.2f} | "
                    f"{1000 * env_s:.1f} | {1000 * bare_s:.1f} | {1000 * render_s:.1f} | "
                    f"{env_s / bare_s:.2f} | {env_s / (bare_s + render_s):.2f} | "
                    f"{1000 * plan_s:.1f} | {versus} |"
                )
            env.close()


if __name__ == "__main__":
    cli_main(main)
