"""Simulator throughput: physics steps/s, control cycles/s, camera frames/s.

Run: ``python benchmarks/bench_sim.py [--seconds 5]``. Prints a markdown table;
ratios are against bare ``stepSimulation`` measured in the same process.
"""

from __future__ import annotations

import argparse
import time

import numpy as np
from timing import cli_main

from ado_gym.cli.options import positive_float
from ado_gym.sim.world import World
from ado_gym.terrain.courses import make_course


def _rate(fn, seconds: float, reset=None, calls_per_episode: int = 10**9) -> float:
    """Calls of ``fn`` per second over about ``seconds`` of timed wall clock.

    ``reset`` (untimed) runs before each block of ``calls_per_episode`` calls, so
    the vehicle stays on the course instead of driving off it (a vehicle in free
    fall has no contacts and would flatter the figures).
    """
    n, timed = 0, 0.0
    while timed < seconds:
        if reset is not None:
            reset()
        start = time.perf_counter()
        for _ in range(calls_per_episode):
            fn()
            n += 1
            if time.perf_counter() - start + timed >= seconds:
                break
        timed += time.perf_counter() - start
    return n / timed


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument(
        "--seconds", type=positive_float, default=3.0, help="wall time per measurement"
    )
    args = parser.parse_args()

    world = World(make_course("testbed"))
    cfg = world.sim_config
    rng = np.random.default_rng(0)

    def reset() -> None:
        world.reset()
        world.apply(0.6, 0.0)

    episode_steps = int(5.0 * cfg.physics_hz)  # 5 s of driving stays on the testbed
    bare = _rate(world.client.stepSimulation, args.seconds, reset, episode_steps)
    full = _rate(world.step_physics, args.seconds, reset, episode_steps)

    def cycle() -> None:
        world.apply(float(rng.uniform(0.3, 1.0)), float(rng.uniform(-0.3, 0.3)))
        world.simulate(cfg.control_period)

    cycles = _rate(cycle, args.seconds, reset, int(5.0 * cfg.control_hz))
    frames = _rate(world.capture, args.seconds, reset, 200)
    world.close()

    substeps = cfg.physics_hz / cfg.control_hz
    rows = [
        ("physics steps/s, bare stepSimulation", bare, 1.0),
        ("physics steps/s, with motors + suspension + wheel-terrain", full, full / bare),
        (
            f"control cycles/s ({cfg.control_hz:g} Hz, {substeps:g} substeps)",
            cycles,
            cycles * substeps / bare,
        ),
        (
            f"camera frames/s ({world.camera_config.width}x{world.camera_config.height} RGB-D)",
            frames,
            None,
        ),
    ]
    print("| measurement (testbed course) | rate | vs bare physics |")
    print("|---|---:|---:|")
    for name, rate, ratio in rows:
        print(f"| {name} | {rate:,.0f} | {'' if ratio is None else f'{ratio:.2f}'} |")
    print(f"\nreal-time factor of control cycles: {cycles / cfg.control_hz:.1f}x")


if __name__ == "__main__":
    cli_main(main)
