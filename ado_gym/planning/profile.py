"""``ado-gym profile``: measure each model's MPPI planning time on this machine.

Writes ``{"median_ms": {"M1": ..., ...}, "preset": ..., ...}``, the format
``LatencyModel("profile:PATH")`` reads, so a run can charge the robot the
latencies this CPU really has instead of the paper's Jetson figures.
"""

from __future__ import annotations

import json
import platform
import statistics

import torch


def profile_models(preset: str = "paper", repeats: int = 20, course: str = "testbed") -> dict:
    """Median planning time (ms) per model of the shipped library."""
    from ado_gym.config import check_choice, check_number
    from ado_gym.dynamics.library import load_library
    from ado_gym.dynamics.terrain_map import TerrainMap
    from ado_gym.planning.costs import PathCost
    from ado_gym.planning.mppi import MPPI, PRESETS
    from ado_gym.terrain.courses import make_course

    check_choice("--preset", preset, tuple(PRESETS))
    check_number("--repeats", repeats, 1, 10_000, integer=True)
    c = make_course(course)
    terrain = TerrainMap.from_course(c)
    cost = PathCost.for_course(c, terrain)
    state = torch.zeros(12)
    state[0], state[1], state[5] = c.start
    out = {}
    library = load_library()
    for model in library:
        mppi = MPPI(PRESETS[preset]())
        times = [mppi.plan(state, model, terrain, cost).time_s for _ in range(repeats + 3)][3:]
        out[model.name] = round(1000 * statistics.median(times), 3)
    return {
        "median_ms": out,
        "overhead_ms": _overheads(c, library, repeats),
        "preset": preset,
        "repeats": repeats,
        "torch_threads": torch.get_num_threads(),
        "machine": platform.processor() or platform.machine(),
    }


def _overheads(course, library, repeats: int) -> dict:
    """Median ms of one perception frame and of one replay window per model."""
    import numpy as np

    from ado_gym.dynamics.terrain_map import TerrainMap
    from ado_gym.orchestration.counterfactual import CounterfactualReplay
    from ado_gym.orchestration.history import History
    from ado_gym.perception.pipeline import Perception
    from ado_gym.sim.world import World
    from ado_gym.training.explore import Explorer

    terrain = TerrainMap.from_course(course)
    replay = CounterfactualReplay(library)
    history = History(200, 5)
    perception = Perception()
    perception.reset(course.extent)
    frames = []
    with World(course) as world:
        explorer = Explorer(course, np.random.default_rng(0), 0.02)
        for i in range(150):
            s = world.state()
            u = explorer(s)
            history.record(world.time, s, world.time, np.asarray(u), np.full(5, 0.2))
            world.apply(*u)
            world.simulate(0.02)
            if i % 10 == 0:
                frame = world.capture()
                perception.update(frame)
                frames.append(perception.last_update_s)
    replays = {}
    for j, model in enumerate(library):
        times = []
        for _ in range(repeats):
            replay.evaluate(history, [j], terrain)
            times.append(replay.last_time_s)
        replays[model.name] = round(1000 * statistics.median(times), 3)
    return {"perception_frame": round(1000 * statistics.median(frames), 3), "replay": replays}


def write_profile(path: str, **kwargs) -> dict:
    from ado_gym.io import atomic_write_text

    result = profile_models(**kwargs)
    atomic_write_text(path, json.dumps(result, indent=2) + "\n")
    return result
