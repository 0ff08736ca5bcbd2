"""``ado-gym profile``: measure each model's MPPI planning time on this machine.

Writes ``{"median_ms": {"M1": ..., ...}, "preset": ..., ...}``, the format
``LatencyModel("profile:PATH")`` reads, so a run can charge the robot the
latencies this CPU really has instead of the paper's Jetson figures. ``models`` profiles
another library (plug-ins included); ``budgets`` adds the median per (K, H) budget
(``budget_ms``, keys ``"KxH"``) and the fixed share of ``latency.budget_scale`` fitted to
them (``fixed_share``), for the joint action.
"""

from __future__ import annotations

import dataclasses
import json
import platform
import statistics

import numpy as np
import torch

from ado_gym.config import check_choice, check_number
from ado_gym.dynamics.base import YAW, X, Y
from ado_gym.dynamics.library import DEFAULT_MODELS, load_library
from ado_gym.dynamics.terrain_map import TerrainMap
from ado_gym.io import atomic_write_text
from ado_gym.orchestration.counterfactual import CounterfactualReplay
from ado_gym.orchestration.history import History
from ado_gym.orchestration.latency import budget_key, fit_fixed_share
from ado_gym.perception.pipeline import Perception
from ado_gym.planning.closed_loop import ClosedLoop
from ado_gym.planning.config import check_budgets
from ado_gym.planning.costs import PathCost
from ado_gym.planning.mppi import MPPI, PRESETS, MPPIConfig
from ado_gym.sim.world import World
from ado_gym.terrain.courses import make_course


def profile_models(
    preset: str = "paper",
    repeats: int = 20,
    course: str = "testbed",
    models=DEFAULT_MODELS,
    budgets=None,
) -> dict:
    """Median planning time (ms) per model of a library, and ADO's overheads.

    Args:
        models: model specs (``dynamics.library``), default M1, M2, M3.
        budgets: (K, H) pairs or ``"default"`` (the joint action's) to time as well; the
            preset's own budget is always among them.

    Raises:
        ConfigError: an unknown preset, ``repeats`` outside 1 .. 10000, bad budgets or a
            bad model (before any timing).
    """
    check_choice("--preset", preset, tuple(PRESETS))
    check_number("--repeats", repeats, 1, 10_000, integer=True)
    config = PRESETS[preset]()
    reference = (config.samples, config.horizon)
    if budgets is not None:
        budgets = tuple(dict.fromkeys((*check_budgets(budgets), reference)))
    library = load_library(models=models)
    c = make_course(course)
    terrain = TerrainMap.from_course(c)
    cost = PathCost.for_course(c, terrain)
    state = torch.zeros(12)
    state[X], state[Y], state[YAW] = c.start

    def median_ms(model, mppi_config) -> float:
        mppi = MPPI(mppi_config)
        times = [mppi.plan(state, model, terrain, cost).time_s for _ in range(repeats + 3)][3:]
        return round(1000 * statistics.median(times), 3)

    out = {"median_ms": {model.name: median_ms(model, config) for model in library}}
    if budgets is not None:
        out["budget_ms"] = {
            budget_key(b): {
                m.name: (
                    out["median_ms"][m.name]
                    if b == reference
                    else median_ms(m, dataclasses.replace(config, samples=b[0], horizon=b[1]))
                )
                for m in library
            }
            for b in budgets
        }
        out["fixed_share"] = round(fit_fixed_share(out["budget_ms"], reference), 4)
    return {
        **out,
        "overhead_ms": _overheads(c, library, repeats),
        "preset": preset,
        "repeats": repeats,
        "torch_threads": torch.get_num_threads(),
        "machine": platform.processor() or platform.machine(),
    }


def _overheads(course, library, repeats: int) -> dict:
    """Median ms of one perception frame and of one replay window per model.

    The robot drives 3 s along the course's path (MPPI with M1, fast preset), taking a
    camera frame every 10th cycle and recording the executed cycles for the replays.
    """
    terrain = TerrainMap.from_course(course)
    replay = CounterfactualReplay(library)
    perception = Perception()
    perception.reset(course.extent)
    history = History(200, perception.k)
    uniform = np.full(perception.k, 1.0 / perception.k)
    frames = []
    with World(course) as world:
        loop = ClosedLoop(world, library, MPPIConfig.fast(), terrain=terrain)
        loop.reset(0)
        for i in range(150):
            t = world.time
            cycle = loop.cycle(0)
            history.record(t, cycle.state, t, cycle.control, uniform)
            if i % 10 == 0:
                perception.update(world.capture())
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
    """``profile_models(**kwargs)``, written as JSON to ``path`` (atomic); returns it."""
    result = profile_models(**kwargs)
    atomic_write_text(path, json.dumps(result, indent=2) + "\n")
    return result
