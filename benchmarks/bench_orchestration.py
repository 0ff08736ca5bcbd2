"""Cost per control cycle of ADO's overheads: counterfactual replay and perception.

Run: ``python benchmarks/bench_orchestration.py [--cycles 200]``. Drives the
testbed with M1 (fast planner) to fill a history, then times, per cycle, the
replay of each model on the latest window, the scheduled replay (active every
cycle, inactive every ``inactive_every``) one window at a time and batched per
decision of 10 cycles as the env runs it, and one camera frame through the
perception pipeline (features, GMM, semantic map), as a share of the 20 ms
control period. The camera runs at 10 Hz, so its per-cycle cost is a fifth of
a frame's.
"""

from __future__ import annotations

import argparse
import statistics
import time

import numpy as np

from ado_gym.dynamics.library import load_library
from ado_gym.orchestration.counterfactual import CounterfactualReplay
from ado_gym.orchestration.history import History
from ado_gym.perception.pipeline import Perception
from ado_gym.planning.closed_loop import ClosedLoop
from ado_gym.planning.mppi import MPPIConfig
from ado_gym.sim.world import World
from ado_gym.terrain.courses import make_course


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--cycles", type=int, default=200)
    args = parser.parse_args()
    library = load_library()
    replay = CounterfactualReplay(library)
    batch = 10  # cycles per decision of the fast variant
    # the replays are timed once the history spans a window, the batched ones per `batch`
    need = int(np.ceil((replay.span_s + 0.05) / 0.02)) + batch
    if args.cycles < need:
        parser.error(f"--cycles must be at least {need} (a replay window plus {batch} cycles)")
    course = make_course("testbed")
    world = World(course)
    loop = ClosedLoop(world, library, MPPIConfig.fast())
    loop.reset(0)
    history = History(int(np.ceil(replay.span_s / 0.02)) + 8 + batch, 5)
    perception = Perception()
    perception.reset(course.extent)
    frames, per_model, scheduled = [], {m.name: [] for m in library}, []
    batched, requests = [], []
    for i in range(args.cycles):
        cycle = loop.cycle(0)
        history.record(
            world.time - 0.02, cycle.state, world.time - 0.02, cycle.control, np.full(5, 0.2)
        )
        if i % 5 == 0:
            frame = world.capture()
            start = time.perf_counter()
            perception.update(frame)
            frames.append(time.perf_counter() - start)
        if history.size * 0.02 < replay.span_s + 0.05:
            continue
        for j, model in enumerate(library):
            replay.evaluate(history, [j], loop.terrain)
            per_model[model.name].append(replay.last_time_s)
        replay.evaluate(history, replay.due(0, i), loop.terrain)
        scheduled.append(replay.last_time_s)
        requests.append((history.newest_time(), replay.due(0, i)))
        if len(requests) == batch:
            replay.evaluate_many(history, requests, loop.terrain)
            batched += [replay.last_time_s / batch] * batch
            requests = []
    world.close()
    period_ms = 20.0
    print("| overhead | median ms | share of the 20 ms period |")
    print("|---|---:|---:|")
    for name, times in per_model.items():
        ms = 1000 * statistics.median(times)
        print(f"| replay of {name} on one window (N=10) | {ms:.2f} | {ms / period_ms:.1%} |")
    ms = 1000 * statistics.mean(scheduled)
    print(
        f"| scheduled replay per cycle (active M1 + inactive every 5), mean | {ms:.2f} | "
        f"{ms / period_ms:.1%} |"
    )
    mb = 1000 * statistics.mean(batched)
    print(
        f"| the same, batched per decision of {batch} cycles (the env), mean | {mb:.2f} | "
        f"{mb / period_ms:.1%} |"
    )
    print(f"| batched / one window at a time | {mb / ms:.2f} | |")
    fm = 1000 * statistics.median(frames)
    print(f"| perception, one 96x72 frame | {fm:.2f} | {fm / period_ms:.1%} |")
    print(f"| perception per cycle at 10 Hz | {fm / 5:.2f} | {fm / 5 / period_ms:.1%} |")


if __name__ == "__main__":
    main()
