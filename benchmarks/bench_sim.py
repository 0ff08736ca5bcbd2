"""Simulator throughput: physics steps/s, control cycles/s, camera frames/s.

Run: ``python benchmarks/bench_sim.py [--seconds 5]``. Prints a markdown table;
ratios are against bare ``stepSimulation`` measured in the same process.
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from ado_gym.sim.world import World
from ado_gym.terrain.courses import make_course


def _rate(fn, seconds: float) -> float:
    """Calls of ``fn`` per second over about ``seconds`` of wall clock (after a warm-up)."""
    for _ in range(3):
        fn()
    n, start = 0, time.perf_counter()
    while time.perf_counter() - start < seconds:
        fn()
        n += 1
    return n / (time.perf_counter() - start)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seconds", type=float, default=3.0, help="wall time per measurement")
    args = parser.parse_args()

    world = World(make_course("testbed"))
    cfg = world.sim_config
    rng = np.random.default_rng(0)

    bare = _rate(world.client.stepSimulation, args.seconds)
    world.reset()
    world.apply(0.6, 0.0)
    full = _rate(world.step_physics, args.seconds)

    world.reset()

    def cycle() -> None:
        world.apply(float(rng.uniform(0.3, 1.0)), float(rng.uniform(-0.5, 0.5)))
        world.simulate(cfg.control_period)

    cycles = _rate(cycle, args.seconds)
    frames = _rate(world.capture, args.seconds)
    world.close()

    substeps = cfg.physics_hz / cfg.control_hz
    rows = [
        ("physics steps/s, bare stepSimulation", bare, 1.0),
        ("physics steps/s, with motors + suspension + wheel-terrain", full, full / bare),
        (f"control cycles/s ({cfg.control_hz:g} Hz, {substeps:g} substeps)", cycles,
         cycles * substeps / bare),
        (f"camera frames/s ({world.camera_config.width}x{world.camera_config.height} RGB-D)",
         frames, None),
    ]
    print("| measurement (testbed course) | rate | vs bare physics |")
    print("|---|---:|---:|")
    for name, rate, ratio in rows:
        print(f"| {name} | {rate:,.0f} | {'' if ratio is None else f'{ratio:.2f}'} |")
    print(f"\nreal-time factor of control cycles: {cycles / cfg.control_hz:.1f}x")


if __name__ == "__main__":
    main()
