"""One MPPI iteration per model and preset, and against pytorch_mppi's ``MPPI``.

Run: ``pip install pytorch-mppi`` (benchmark only, not a dependency), then
``python benchmarks/bench_mppi.py [--repeats 40] [--burst 3] [--runs N] [--interval S]
[--breakdown]``. Prints median ms per planning call for our MPPI (horizon-parallel M1,
sequential M2/M3) and for pytorch_mppi driving the same model one step at a time with
the same K, H and cost, and their speed ratio (the median over rounds of the ratio of
one warm call of each). The two planners alternate in bursts of calls (``timing.py``):
the medians and the ratio are of warm calls, the last of each burst, back to back (a
lower bound: in the env, physics, perception and replays run between plans, see
``bench_env``); ours is also given as the first call of each burst, right after
pytorch_mppi's (with ``--skip-reference``, after our own previous burst). The control
period at 50 Hz is 20 ms. With ``--runs`` > 1 the measurement is repeated,
``--interval`` seconds apart, and another table gives the spread of the runs' medians
and how many runs meet each goal with their median (this VM's speed drifts by up to
1.5x within minutes); the first table is the first run.
"""

from __future__ import annotations

import argparse
import statistics
import time

import timing
import torch

from ado_gym.dynamics.library import load_library
from ado_gym.dynamics.terrain_map import TerrainMap
from ado_gym.planning.costs import PathCost
from ado_gym.planning.mppi import MPPI, PRESETS
from ado_gym.terrain.courses import make_course


def pytorch_mppi_planner(model, terrain, cost, cfg):
    """pytorch_mppi.MPPI over the same model, stepping it one model step per call."""
    from pytorch_mppi import MPPI as TorchMPPI

    def dynamics(state, action):
        return model.rollout(state, action[:, None, :], terrain)[:, 1]

    def running_cost(state, action):
        return torch.zeros(state.shape[0])

    def terminal(states, actions):
        # states (1, K, H, 12): score the whole trajectory with our cost
        s = states[0]
        return cost(torch.cat([s[:, :1], s], dim=1), actions[0])

    return TorchMPPI(
        dynamics,
        running_cost,
        12,
        torch.diag(torch.tensor(cfg.sigma) ** 2),
        num_samples=cfg.samples,
        horizon=cfg.horizon,
        lambda_=cfg.temperature,
        u_min=torch.tensor(cfg.u_min),
        u_max=torch.tensor(cfg.u_max),
        terminal_state_cost=terminal,
    )


def phase_ms(planner: MPPI, state, model, terrain, cost, repeats: int) -> dict:
    """Median ms of each phase of ``planner.plan``, run as its parts (same work)."""
    names = ("sample", "rollout", "cost", "update")
    times = {n: [] for n in names}
    x0 = planner.start_states(state)
    with torch.inference_mode():
        for i in range(repeats + 3):
            t0 = time.perf_counter()
            controls = planner.sample_controls()
            t1 = time.perf_counter()
            states = model.rollout(x0, controls, terrain)
            t2 = time.perf_counter()
            costs = cost(states, controls)
            t3 = time.perf_counter()
            planner.update(controls, states, costs)
            t4 = time.perf_counter()
            if i >= 3:
                for n, dt in zip(names, (t1 - t0, t2 - t1, t3 - t2, t4 - t3), strict=True):
                    times[n].append(1000 * dt)
    return {n: statistics.median(t) for n, t in times.items()}


#: The issue's goals at the paper preset: speed-up over pytorch_mppi at least this much,
#: and the median call within the 20 ms control period.
MIN_SPEEDUP = {"M1": 3.0, "M2": 1.0, "M3": 1.0}
CONTROL_PERIOD_MS = 20.0


def measure(
    library, terrain, cost, state, repeats: int, burst: int, reference: bool
) -> dict[tuple[str, str], tuple]:
    """{(preset, model): (ours warm ms, ours first-call ms, pytorch_mppi warm ms or None,
    speed-up or None)}, medians over ``repeats`` rounds."""
    out = {}
    for preset, make in PRESETS.items():
        cfg = make()
        for model in library:
            ours = MPPI(cfg)
            fns = {"ours": lambda o=ours, m=model: o.plan(state, m, terrain, cost)}
            if reference:
                theirs = pytorch_mppi_planner(model, terrain, cost, cfg)
                fns["theirs"] = lambda t=theirs: t.command(state)
            # alternate the two planners, a burst of calls each (see timing.py)
            bursts = timing.interleaved_bursts_ms(fns, repeats, burst=burst)
            firsts, times = timing.first_and_warm(bursts)
            ref = ratio = None
            if reference:
                ref = statistics.median(times["theirs"])
                ratio = timing.paired_ratio(times["theirs"], times["ours"])
            out[preset, model.name] = (
                statistics.median(times["ours"]),
                statistics.median(firsts["ours"]),
                ref,
                ratio,
            )
    return out


def print_goals(runs: list[dict], seconds: float) -> None:
    """Paper-preset goals over several runs: the spread of the run medians, and how many
    runs' medians meet each goal."""
    n = len(runs)
    print(
        f"\nGoals at the paper preset over {n} runs in {seconds:.0f} s (each run's median; "
        "min / median / max):\n"
    )
    print(
        f"| model | ours: median ms | runs with the median within {CONTROL_PERIOD_MS:g} ms | "
        "speed-up | runs meeting the speed-up goal |"
    )
    print("|---|---:|---:|---:|---:|")
    for preset, name in runs[0]:
        if preset != "paper":
            continue
        ms = [r[preset, name][0] for r in runs]
        cells = [
            timing.spread(ms, digits=1),
            f"{sum(v <= CONTROL_PERIOD_MS for v in ms)} of {n}",
            "",
            "",
        ]
        ratios = [r[preset, name][3] for r in runs]
        goal = MIN_SPEEDUP.get(name)
        if ratios[0] is not None and goal is not None:
            cells[2] = f"{timing.spread(ratios)}x"
            cells[3] = f"{sum(v >= goal for v in ratios)} of {n} (>= {goal:g}x)"
        print(f"| {name} | " + " | ".join(cells) + " |")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    timing.add_run_options(parser, repeats=40, calls="calls per planner")
    parser.add_argument(
        "--skip-reference",
        action="store_true",
        help="do not run pytorch_mppi (if it is not installed)",
    )
    parser.add_argument(
        "--breakdown",
        action="store_true",
        help="also time the phases of our call: sampling (shift, noise, "
        "clamp), rollout, cost, update (weights, nominal, trajectory)",
    )
    args = timing.parse_run_options(parser)
    course = make_course("testbed")
    terrain = TerrainMap.from_course(course)
    cost = PathCost.for_course(course, terrain)
    state = torch.zeros(12)
    state[0], state[1], state[6] = course.start[0], course.start[1], 0.5
    library = load_library()
    print(f"torch {torch.__version__}, {torch.get_num_threads()} threads; control period 20 ms")
    start = time.monotonic()
    runs = list(
        timing.spaced_runs(
            lambda: measure(
                library, terrain, cost, state, args.repeats, args.burst, not args.skip_reference
            ),
            args.runs,
            args.interval,
        )
    )
    seconds = time.monotonic() - start
    print(
        "| preset | K x H | model | ours: median ms | ours: first call, ms | "
        "pytorch_mppi: median ms | speed-up |"
    )
    print("|---|---|---|---:|---:|---:|---:|")
    for (preset, name), (ms, first_ms, ref, ratio) in runs[0].items():
        cfg = PRESETS[preset]()
        ref_cell = "" if ref is None else f"{ref:.1f}"
        ratio_cell = "" if ratio is None else f"{ratio:.1f}x"
        print(
            f"| {preset} | {cfg.samples} x {cfg.horizon} | {name} | {ms:.1f} | "
            f"{first_ms:.1f} | {ref_cell} | {ratio_cell} |"
        )
    if args.runs > 1:
        print_goals(runs, seconds)

    if args.breakdown:
        print("\n| preset | model | sample ms | rollout ms | cost ms | update ms | sum ms |")
        print("|---|---|---:|---:|---:|---:|---:|")
        for preset, make in PRESETS.items():
            for model in library:
                ms = phase_ms(MPPI(make()), state, model, terrain, cost, args.repeats)
                cells = " | ".join(f"{v:.2f}" for v in ms.values())
                print(f"| {preset} | {model.name} | {cells} | {sum(ms.values()):.2f} |")


if __name__ == "__main__":
    main()
