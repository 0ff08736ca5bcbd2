"""Rollout cost of each model of the library: median ms and ns per sample-step, ratio to M1.

The models are called in turn, a burst of rollouts each per round (3 by default):
"median ms" is the warm time, the last rollout of each burst, back to back (a lower
bound: inside the env other work runs between a model's rollouts, see ``bench_env``);
"first call" is the first of each burst, right after the other models' (see
``timing.py``). The ratio to M1 is the median of the per-round ratios of warm times.

Run: ``python benchmarks/bench_models.py [--repeats 30] [--burst 3] [--runs N]
[--interval S] [--accuracy FILE]``. With ``--runs`` > 1 the measurement is repeated,
``--interval`` seconds apart, and another table gives, per model, the spread of the
runs' medians and how many runs have their median within the goal: on this VM the
speed drifts by up to 1.5x within minutes, so runs spread over a longer time sample
more of it (the runs share one process). Sizes:
the paper's MPPI (K=2000, H=30) and the ``fast`` preset. Goal on a 2-core CPU:
M1 <= 3 ms, M2 <= 15 ms, M3 <= 30 ms at 2000 x 30, with cost order M1 < M2 < M3.

With ``--accuracy`` (the JSON of ``ado-gym eval-models --json``), a last table
puts each model's held-out error beside its paper-size rollout time and marks
the accuracy/efficiency Pareto front: the models no other model beats in both.
"""

from __future__ import annotations

import argparse
import itertools
import json
import statistics
import time

import timing
import torch

from ado_gym.dynamics.library import load_library
from ado_gym.dynamics.terrain_map import TerrainMap
from ado_gym.planning.mppi import PRESETS
from ado_gym.terrain.courses import make_course

#: (label, K, H) of the planner presets.
SIZES = tuple((name, make().samples, make().horizon) for name, make in PRESETS.items())
#: The issue's goals for a 2000 x 30 rollout on this 2-core CPU, ms.
GOALS_MS = {"M1": 3.0, "M2": 15.0, "M3": 30.0}


def measure(library, terrain, x0, u, repeats: int, burst: int) -> dict[str, tuple]:
    """{model name: (warm median ms, first-call median ms, warm ratio to the first model)}."""
    # the models in turn, a burst of rollouts each per round (see timing.py)
    firsts, times = timing.first_and_warm(
        timing.interleaved_bursts_ms(
            {m.name: (lambda m=m: m.rollout(x0, u, terrain)) for m in library}, repeats, burst=burst
        )
    )
    base = library[0].name
    return {
        m.name: (
            statistics.median(times[m.name]),
            statistics.median(firsts[m.name]),
            timing.paired_ratio(times[m.name], times[base]),
        )
        for m in library
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    timing.add_run_options(parser, repeats=30, calls="rollouts per model")
    parser.add_argument(
        "--accuracy",
        default=None,
        help="eval-models JSON (e.g. results/model_accuracy.json): Pareto table",
    )
    args = timing.parse_run_options(parser)
    accuracy = None
    if args.accuracy:
        with open(args.accuracy) as f:
            accuracy = json.load(f)["all"]
    terrain = TerrainMap.from_course(make_course("testbed"))
    library = load_library()
    gen = torch.Generator().manual_seed(0)
    inputs = {}
    for label, k, h in SIZES:
        x0 = torch.zeros(k, 12)
        x0[:, 0], x0[:, 1], x0[:, 6] = -3.0, -3.0, 1.0
        inputs[label] = (k, h, x0, torch.rand(k, h, 2, generator=gen) * 2 - 1)
    print(f"torch {torch.__version__}, {torch.get_num_threads()} threads")
    paper_runs = []
    start = time.monotonic()
    for results in timing.spaced_runs(
        lambda: {
            label: measure(library, terrain, x0, u, args.repeats, args.burst)
            for label, (k, h, x0, u) in inputs.items()
        },
        args.runs,
        args.interval,
    ):
        if not paper_runs:
            print_table(results, inputs)
        paper_runs.append(results["paper"])
    if args.runs > 1:
        k, h = inputs["paper"][:2]
        print_goals(paper_runs, f"{k} x {h}", time.monotonic() - start)
    if accuracy is not None:
        print_pareto({name: r[0] for name, r in paper_runs[0].items()}, accuracy)


def print_table(results: dict, inputs: dict) -> None:
    """One run: per preset and model, warm and first-call medians, ns per sample-step, ratio."""
    print("| preset | K x H | model | median ms | first call, ms | ns per sample-step | vs M1 |")
    print("|---|---|---|---:|---:|---:|---:|")
    for label, by_model in results.items():
        k, h = inputs[label][:2]
        for name, (ms, first_ms, ratio) in by_model.items():
            print(
                f"| {label} | {k} x {h} | {name} | {ms:.2f} | {first_ms:.2f} | "
                f"{1e6 * ms / (k * h):.0f} | {ratio:.1f} |"
            )


def print_goals(runs: list[dict], size: str, seconds: float) -> None:
    """The paper-size goals over several runs: the spread of the run medians, and how many
    runs' medians are within each goal. The cost order is the library's order."""
    n = len(runs)
    print(
        f"\nGoals at {size} over {n} runs in {seconds:.0f} s (each run's median; "
        "min / median / max):\n"
    )
    print(
        "| model | goal, ms | median ms | runs with the median within the goal | first call, ms |"
    )
    print("|---|---:|---:|---:|---:|")
    for name in runs[0]:
        warm = [r[name][0] for r in runs]
        goal = GOALS_MS.get(name)
        within = f"{sum(ms <= goal for ms in warm)} of {n}" if goal is not None else ""
        print(
            f"| {name} | {goal if goal is not None else ''} | {timing.spread(warm)} | "
            f"{within} | {timing.spread([r[name][1] for r in runs])} |"
        )
    names = list(runs[0])
    ordered = sum(all(r[a][0] < r[b][0] for a, b in itertools.pairwise(names)) for r in runs)
    print(f"\nCost order {' < '.join(names)} in {ordered} of {n} runs.")


def print_pareto(ms: dict[str, float], accuracy: dict) -> None:
    """Held-out error e against paper-size rollout ms, the front from ``eval.sweep``."""
    from ado_gym.eval.sweep import pareto_front

    names = list(ms)
    front = set(pareto_front([accuracy[n] for n in names], [ms[n] for n in names]).tolist())
    print()
    print(
        f"| model | held-out e ({accuracy['windows']} windows) | rollout ms, 2000 x 30 | "
        "on the Pareto front |"
    )
    print("|---|---:|---:|---|")
    for i, name in enumerate(names):
        print(
            f"| {name} | {accuracy[name]:.3f} | {ms[name]:.2f} | {'yes' if i in front else 'no'} |"
        )


if __name__ == "__main__":
    main()
