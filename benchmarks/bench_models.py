"""Rollout cost of each model of the library: median ms and ns per sample-step, ratio to M1.

The models are called in turn, a burst of rollouts each per round (3 by default):
"median ms" is the warm time, the last rollout of each burst, as a planner calling one
model every cycle sees it; "first call" is the first of each burst, right after the
other models' (see ``timing.py``). The ratio to M1 is the median of the per-round
ratios of warm times.

Run: ``python benchmarks/bench_models.py [--repeats 30] [--burst 3] [--accuracy FILE]``. Sizes:
the paper's MPPI (K=2000, H=30) and the ``fast`` preset. Goal on a 2-core CPU:
M1 <= 3 ms, M2 <= 15 ms, M3 <= 30 ms at 2000 x 30, with cost order M1 < M2 < M3.

With ``--accuracy`` (the JSON of ``ado-gym eval-models --json``), a second table
puts each model's held-out error beside its paper-size rollout time and marks
the accuracy/efficiency Pareto front: the models no other model beats in both.
"""

from __future__ import annotations

import argparse
import json
import statistics

import torch
from timing import first_and_warm, interleaved_bursts_ms, paired_ratio

from ado_gym.dynamics.library import load_library
from ado_gym.dynamics.terrain_map import TerrainMap
from ado_gym.planning.mppi import PRESETS
from ado_gym.terrain.courses import make_course

#: (label, K, H) of the planner presets.
SIZES = tuple((name, make().samples, make().horizon) for name, make in PRESETS.items())


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=30)
    parser.add_argument("--burst", type=int, default=3,
                        help="rollouts per model per round; the last one is timed warm")
    parser.add_argument("--accuracy", default=None,
                        help="eval-models JSON (e.g. results/model_accuracy.json): Pareto table")
    args = parser.parse_args()
    accuracy = None
    if args.accuracy:
        with open(args.accuracy) as f:
            accuracy = json.load(f)["all"]
    terrain = TerrainMap.from_course(make_course("testbed"))
    library = load_library()
    gen = torch.Generator().manual_seed(0)
    print(f"torch {torch.__version__}, {torch.get_num_threads()} threads")
    print("| preset | K x H | model | median ms | first call, ms | ns per sample-step | vs M1 |")
    print("|---|---|---|---:|---:|---:|---:|")
    paper_ms = {}
    for label, k, h in SIZES:
        x0 = torch.zeros(k, 12)
        x0[:, 0], x0[:, 1], x0[:, 6] = -3.0, -3.0, 1.0
        u = torch.rand(k, h, 2, generator=gen) * 2 - 1
        # the models in turn, a burst of rollouts each per round (see timing.py)
        firsts, times = first_and_warm(interleaved_bursts_ms(
            {m.name: (lambda m=m, x0=x0, u=u: m.rollout(x0, u, terrain)) for m in library},
            args.repeats, args.burst))
        first = library[0].name
        for model in library:
            ms = statistics.median(times[model.name])
            ratio = paired_ratio(times[model.name], times[first])
            print(f"| {label} | {k} x {h} | {model.name} | {ms:.2f} | "
                  f"{statistics.median(firsts[model.name]):.2f} | {1e6 * ms / (k * h):.0f} | "
                  f"{ratio:.1f} |")
            if label == "paper":
                paper_ms[model.name] = ms
    if accuracy is not None:
        print_pareto(paper_ms, accuracy)


def print_pareto(ms: dict[str, float], accuracy: dict) -> None:
    """Held-out error e against paper-size rollout ms, the front from ``eval.sweep``."""
    from ado_gym.eval.sweep import pareto_front

    names = list(ms)
    front = set(pareto_front([accuracy[n] for n in names], [ms[n] for n in names]).tolist())
    print()
    print(f"| model | held-out e ({accuracy['windows']} windows) | rollout ms, 2000 x 30 | "
          "on the Pareto front |")
    print("|---|---:|---:|---|")
    for i, name in enumerate(names):
        print(f"| {name} | {accuracy[name]:.3f} | {ms[name]:.2f} | "
              f"{'yes' if i in front else 'no'} |")


if __name__ == "__main__":
    main()
