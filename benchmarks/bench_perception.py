"""Perception cost per camera frame as a share of the 20 ms control period.

Run: ``python benchmarks/bench_perception.py [--repeats 200]``. Captures one 96 x 72
frame per terrain class from a fixed pose on flat one-class courses, then calls in
turn (``timing.interleaved_ms``, so the machine's drift hits both alike) the per-patch
OpenCV features of a frame and a whole ``Perception.update`` (features, GMM, projection
into the semantic map). Goals, as shares of the control period: features <= 0.1
(2 ms), update <= 0.5 (10 ms); measured on 2 loaded cores: about 0.02-0.04 and 0.08.
The camera runs at 10 Hz, so the per-cycle cost is a fifth of these.
"""

from __future__ import annotations

import argparse
import itertools
import statistics

import torch
from timing import interleaved_ms

from ado_gym.config import CameraConfig, SimConfig
from ado_gym.perception.features import ground_mask, patch_features
from ado_gym.perception.pipeline import Perception
from ado_gym.sim.world import World
from ado_gym.terrain.classes import CLASS_NAMES
from ado_gym.terrain.courses import uniform

GOALS = {"features": 0.1, "update": 0.5}


def frames() -> list:
    """One frame per terrain class, from the same pose."""
    world = World(uniform(CLASS_NAMES[0]))
    try:
        captured = []
        for name in CLASS_NAMES:
            world.reset(course=uniform(name), pose=(-1.0, 0.5, 0.3), settle_s=0.3)
            captured.append(world.capture())
        return captured
    finally:
        world.close()


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=200)
    args = parser.parse_args()
    torch.set_num_threads(1)
    captured = frames()
    far = CameraConfig().far
    masks = [ground_mask(f.depth, far) for f in captured]
    perception = Perception(extent=uniform("concrete").extent)
    cycle = itertools.cycle(range(len(captured)))
    index = [0]

    def features():
        index[0] = next(cycle)
        patch_features(captured[index[0]].rgb, masks[index[0]])

    def update():
        perception.update(captured[index[0]])

    times = interleaved_ms({"features": features, "update": update}, args.repeats)
    period_ms = 1000 * SimConfig().control_period
    print(f"{'call':<10}{'median ms':>10}{'share of period':>17}{'goal':>7}")
    failed = False
    for name, ms in times.items():
        share = statistics.median(ms) / period_ms
        failed |= share > GOALS[name]
        print(f"{name:<10}{statistics.median(ms):>10.2f}{share:>17.3f}{GOALS[name]:>7.2f}")
    print("goals met" if not failed else "GOAL MISSED")


if __name__ == "__main__":
    main()
