"""Soak: many steps of the fast variant with random actions; resident memory over time.

Run: ``python benchmarks/bench_soak.py [--steps 2000]``. Prints RSS (MB) after
the first episode and at the end, and the growth between them (goal: < 50 MB).
"""

from __future__ import annotations

import argparse
import resource

import gymnasium as gym
import numpy as np
from timing import cli_main

import ado_gym
from ado_gym.cli.options import positive_int


def rss_mb() -> float:
    """Current resident set size, MB (Linux /proc)."""
    with open("/proc/self/statm") as fh:
        pages = int(fh.read().split()[1])
    return pages * resource.getpagesize() / 2**20


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=positive_int, default=2000)
    parser.add_argument("--env", choices=ado_gym.ENV_IDS, default="ADOOffroadFast-v0")
    args = parser.parse_args()
    env = gym.make(args.env)
    rng = np.random.default_rng(0)
    env.reset(seed=0)
    after_first, episodes = None, 0
    for _ in range(args.steps):
        _, _, term, trunc, _ = env.step(int(rng.integers(3)))
        if term or trunc:
            episodes += 1
            if after_first is None:
                after_first = rss_mb()
            env.reset(seed=int(rng.integers(1 << 30)))
    end = rss_mb()
    env.close()
    base = after_first if after_first is not None else end
    print(
        f"{args.steps} steps, {episodes} episodes: RSS after the first episode {base:.1f} MB, "
        f"at the end {end:.1f} MB, growth {end - base:+.1f} MB"
    )


if __name__ == "__main__":
    cli_main(main)
