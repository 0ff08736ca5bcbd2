"""What keeping freed memory (``ado_gym.numerics.keep_freed_memory``) does to rollouts and plans.

Run: ``python benchmarks/bench_malloc.py [--rounds 4] [--repeats 30]``. Each round
runs two fresh processes, one with glibc's malloc defaults (the package's default) and
one with freed memory kept (``ADO_GYM_MALLOC=keep``), in turn; the allocator cannot be
put back in one process, so this is the one benchmark whose baseline runs in another
process. Each process times, at the paper preset (K=2000, H=30):

- ``M1 alone``: M1 rollouts on the plain height map, the first thing the process does;
- then each model's rollout and MPPI plan, called in turn (see ``timing.py``).

Prints the median ms of each setting over the rounds, their ratio (the median of the
per-round ratios) and the processes' peak RSS.
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import statistics
import subprocess
import sys

import torch
from timing import cli_main, interleaved_ms

from ado_gym.cli.options import positive_int
from ado_gym.numerics import MALLOC_ENV


def measure(repeats: int) -> dict:
    """The child: {label: median ms}, plus the peak RSS in MB."""
    from ado_gym.dynamics.library import load_library
    from ado_gym.dynamics.m1_bicycle import BicycleSE3
    from ado_gym.dynamics.terrain_map import TerrainMap
    from ado_gym.planning.costs import PathCost
    from ado_gym.planning.mppi import MPPI, MPPIConfig
    from ado_gym.terrain.courses import make_course

    course = make_course("testbed")
    cfg = MPPIConfig.paper()
    state = torch.zeros(12)
    state[0], state[1], state[6] = course.start[0], course.start[1], 0.5
    x0 = MPPI(cfg).start_states(state)
    u = torch.rand(cfg.samples, cfg.horizon, 2, generator=torch.Generator().manual_seed(0)) * 2 - 1
    # M1 first, before the cost's path field and the learned models exist (as in
    # bench_models): what the process allocated before decides, under glibc's
    # defaults, how far its mmap threshold has been raised
    m1, terrain = BicycleSE3(), TerrainMap.from_course(course)
    result = {
        "M1 alone": statistics.median(
            interleaved_ms({"M1": lambda: m1.rollout(x0, u, terrain)}, repeats)["M1"]
        )
    }
    cost = PathCost.for_course(course, terrain)
    library = load_library()
    fns = {}
    for model in library:
        planner = MPPI(cfg)
        fns[f"{model.name} rollout"] = lambda m=model: m.rollout(x0, u, terrain)
        fns[f"{model.name} plan"] = lambda m=model, p=planner: p.plan(state, m, terrain, cost)
    result.update({k: statistics.median(v) for k, v in interleaved_ms(fns, repeats).items()})
    result["peak RSS MB"] = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    return result


def child(default_malloc: bool, repeats: int) -> dict:
    env = dict(os.environ)
    env.pop(MALLOC_ENV, None)
    if not default_malloc:
        env[MALLOC_ENV] = "keep"
    out = subprocess.run(
        [sys.executable, __file__, "--child", "--repeats", str(repeats)],
        env=env,
        capture_output=True,
        text=True,
        check=True,
    ).stdout
    return json.loads(out.splitlines()[-1])


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--rounds", type=positive_int, default=4)
    parser.add_argument("--repeats", type=positive_int, default=30)
    parser.add_argument("--child", action="store_true", help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.child:
        print(json.dumps(measure(args.repeats)))
        return
    runs = {"default": [], "kept": []}
    for _ in range(args.rounds):
        runs["default"].append(child(True, args.repeats))
        runs["kept"].append(child(False, args.repeats))
    print(
        f"torch {torch.__version__}; {args.rounds} rounds of two fresh processes; "
        f"paper preset 2000 x 30"
    )
    print(
        "| timed (ms, median over rounds) | glibc defaults | freed memory kept | kept / default |"
    )
    print("|---|---:|---:|---:|")
    for label in runs["kept"][0]:
        d = statistics.median(r[label] for r in runs["default"])
        k = statistics.median(r[label] for r in runs["kept"])
        ratio = statistics.median(
            b[label] / a[label] for a, b in zip(runs["default"], runs["kept"], strict=True)
        )
        print(f"| {label} | {d:.2f} | {k:.2f} | {ratio:.2f} |")


if __name__ == "__main__":
    cli_main(main)
