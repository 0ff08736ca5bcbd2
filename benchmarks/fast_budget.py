"""The fast ids' planner budget: the cheapest MPPI size at which M3 still gets through.

Run: ``python benchmarks/fast_budget.py [--budgets 256x30 500x20 500x30]
[--seeds 100 101 102 103 104] [--out runs/fast_budget.json]``.

For each budget K x H, drives fixed M1 and fixed M3 on ``ADOOffroadFast-v0`` (the
proving ground, privileged perception) with the ``fast`` preset set to that budget, one
episode per seed, and prints each model's successes, outcomes and wall seconds per
episode. The fast ids serve selector training only if the model decides the outcome
there as on ``ADOOffroad-v0``: M3 through and M1 stranded. The default seeds (100-104)
are tuning seeds, not the seeds of any reported table (Table I uses 0-9).

``MPPIConfig.fast`` is the cheapest budget of this sweep where M3 gets through on at
least 4 of 5 seeds and M1 on none (docs/env.md, "The fast ids' planner").
"""

from __future__ import annotations

import argparse
import contextlib
import json
import os
import sys
import time

import gymnasium as gym
import torch
from timing import cli_main

import ado_gym  # noqa: F401 - registers the ids
from ado_gym.cli.options import budget_pair, episode_seed, out_file
from ado_gym.eval.runner import run_episode
from ado_gym.io import atomic_write_text
from ado_gym.planning import config as planning_config
from ado_gym.policies.base import make_selector


def budget(text: str) -> tuple[int, int]:
    """An argparse type: ``KxH`` (samples x horizon) -> (K, H)."""
    if text != "default":
        with contextlib.suppress(argparse.ArgumentTypeError):
            return budget_pair(text)
    raise argparse.ArgumentTypeError(
        f"a budget is KxH (samples x horizon, e.g. 500x30), got {text!r}"
    )


budget.__name__ = "KxH"


def run(k: int, h: int, spec: str, seeds) -> dict:
    """Episodes of ``spec`` on the fast id with the fast preset at K x H."""
    fast = planning_config.MPPIConfig.fast
    planning_config.PRESETS["fast"] = lambda **o: fast(**{"samples": k, "horizon": h, **o})
    try:
        env = gym.make("ADOOffroadFast-v0")
        outcomes, walls, times = [], [], []
        for seed in seeds:
            t0 = time.perf_counter()
            record = run_episode(env, make_selector(spec), seed=seed)
            walls.append(time.perf_counter() - t0)
            outcomes.append(record.metrics["outcome"])
            times.append(record.metrics["traversal_s"])
        env.close()
    finally:
        planning_config.PRESETS["fast"] = fast
    return {
        "budget": f"{k}x{h}",
        "selector": spec,
        "seeds": list(seeds),
        "outcomes": outcomes,
        "successes": outcomes.count("success"),
        "sim_s": times,
        "wall_s_per_episode": sum(walls) / len(walls),
    }


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument(
        "--budgets", nargs="+", type=budget, default=[(256, 30), (500, 20), (500, 30)]
    )
    parser.add_argument("--selectors", nargs="+", default=["fixed-m3", "fixed-m1"])
    parser.add_argument("--seeds", nargs="+", type=episode_seed, default=[100, 101, 102, 103, 104])
    parser.add_argument("--out", type=out_file(".json"), default=None, help="JSON file of the rows")
    args = parser.parse_args(argv)
    for spec in args.selectors:
        make_selector(spec)  # an unknown selector is one line before any episode
    torch.set_num_threads(1)
    rows = []
    print("| budget | selector | successes | outcomes | wall s / episode |")
    print("|---|---|---:|---|---:|")
    for k, h in args.budgets:
        for spec in args.selectors:
            row = run(k, h, spec, args.seeds)
            rows.append(row)
            print(
                f"| {row['budget']} | {spec} | {row['successes']}/{len(args.seeds)} | "
                f"{' '.join(row['outcomes'])} | {row['wall_s_per_episode']:.1f} |",
                flush=True,
            )
            if args.out:
                os.makedirs(os.path.dirname(os.path.abspath(args.out)), exist_ok=True)
                atomic_write_text(args.out, json.dumps(rows, indent=2) + "\n")
    return 0


if __name__ == "__main__":
    cli_main(lambda: sys.exit(main()))
