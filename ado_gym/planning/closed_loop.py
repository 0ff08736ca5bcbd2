"""The closed loop: world + MPPI + a model of the library, one control cycle at a time.

``ado-gym drive`` runs this loop with a fixed model; the Gymnasium env wraps
the same loop and lets the agent pick the model. One cycle:

1. read the vehicle state;
2. plan with the chosen model (MPPI, warm-started);
3. the new command reaches the actuators after the planning latency: until
   then the previous command keeps acting; a latency above the control period
   stretches the cycle;
4. simulate to the end of the cycle.

The planner runs on ``MPPIConfig.device``: the loop keeps a copy of the map, the path
field and the library's models there for it (on the CPU, the same objects), while the
world, the camera and the counterfactual replays stay on the CPU.
"""

from __future__ import annotations

import dataclasses
from typing import NamedTuple

import numpy as np
import torch

from ado_gym.config import SimConfig
from ado_gym.dynamics.library import on_device
from ado_gym.dynamics.terrain_map import TerrainMap
from ado_gym.planning.budgets import BudgetedMPPI
from ado_gym.planning.costs import CostWeights, PathCost
from ado_gym.planning.mppi import MPPI, MPPIConfig, PlanResult
from ado_gym.planning.path import PathField, ReferencePath
from ado_gym.terrain.course import Course


class Track(NamedTuple):
    """Where the vehicle is along the reference path.

    Attributes:
        progress: arc-length progress, m. cross_track: distance to the path, m.
        tangent: the path's direction there, rad (world frame).
    """

    progress: float
    cross_track: float
    tangent: float


@dataclasses.dataclass
class Cycle:
    """What one control cycle did.

    Attributes:
        state: (12,) state at the start of the cycle. control: (2,) command planned.
        plan: the MPPI result. duration_s: simulated length of the cycle, s.
        latency_s: planning latency charged to this cycle, s.
    """

    state: np.ndarray
    control: np.ndarray
    plan: PlanResult
    duration_s: float
    latency_s: float


class ClosedLoop:
    """Drives one course with MPPI over a library of models.

    Args:
        world: a ``sim.World`` on the course.
        library: sequence of ``KinodynamicModel`` on the CPU (``library`` keeps them for
            the replays; the planner gets them on its device, ``planner_library``).
        mppi: planner config (``MPPIConfig.paper()`` or ``.fast()``); its ``device`` is
            where the planner, the cost and ``planner_terrain`` live.
        weights: cost weights.
        terrain: the map the models read (default: the privileged course map), on the CPU.
        budgets: (K, H) pairs: plan at the budget ``cycle`` names (``BudgetedMPPI``,
            the joint action) instead of at ``mppi``'s own K and H.

    The loop tracks the vehicle's progress along the path between calls
    (``update_track``), so a path that folds back on itself cannot make it jump.
    """

    def __init__(
        self,
        world,
        library,
        mppi: MPPIConfig | None = None,
        weights: CostWeights | None = None,
        terrain: TerrainMap | None = None,
        budgets=None,
    ) -> None:
        self.world = world
        self.library = list(library)
        mppi = mppi or MPPIConfig.paper()
        self.device = mppi.device
        self.planner_library = [on_device(m, self.device) for m in self.library]
        self.planner = MPPI(mppi) if budgets is None else BudgetedMPPI(mppi, budgets)
        # the warm-start shift and the replay windows assume the planner's step is the models'
        for model in self.library:
            if model.config.dt != self.planner.config.model_dt:
                raise ValueError(
                    f"model {model.name} steps {model.config.dt} s but MPPIConfig.model_dt is "
                    f"{self.planner.config.model_dt} s: pass MPPIConfig(model_dt="
                    f"{model.config.dt}) or models built with DynamicsConfig(dt="
                    f"{self.planner.config.model_dt})"
                )
        self.weights = weights or CostWeights()
        self._build(world.course, terrain)

    def _build(self, course: Course, terrain: TerrainMap | None) -> None:
        self.course = course
        self.path = ReferencePath(course.waypoints)
        self.terrain = terrain or TerrainMap.from_course(course)
        # moved once per course: the map does not change during an episode
        self.planner_terrain = self.terrain.to(self.device)
        field = PathField(self.path, course.extent).to(self.device)
        self.cost = PathCost(field, self.planner_terrain, self.weights)

    @property
    def sim(self) -> SimConfig:
        return self.world.sim_config

    def reset(
        self,
        seed: int = 0,
        course: Course | None = None,
        terrain: TerrainMap | None = None,
        pose: tuple[float, float, float] | None = None,
    ) -> np.ndarray:
        """Restart the episode (optionally on a new course, from ``pose`` (x, y, yaw) instead
        of the course's start); returns the first state."""
        if course is not None and course is not self.course:
            self.world.reset(course=course, pose=pose)
            self._build(course, terrain)
        else:
            self.world.reset(pose=pose)
        self.planner.reset(seed)
        self._s = 0.0
        self.update_track()
        return self.world.state()

    def get_state(self) -> dict:
        """What the next cycle depends on besides the world: the planner's state and the
        tracked progress (m)."""
        return {"planner": self.planner.get_state(), "s": self._s}

    def set_state(self, state: dict) -> None:
        """Back to a ``get_state`` reading (the world is restored on its own)."""
        self.planner.set_state(state["planner"])
        self._s = state["s"]

    def cycle(
        self,
        model_index: int,
        latency=0.0,
        budget: int | None = None,
        throttle_max: float = 1.0,
    ) -> Cycle:
        """Plan with model ``model_index`` and advance the world by one control cycle (the
        tracked progress moves along, ``update_track``).

        Args:
            latency: time (s) between reading the state and the command taking effect,
                or a callable ``(model_index, plan_time_s) -> s`` (a ``LatencyModel.of``).
            budget: index of the (K, H) budget to plan at (with ``budgets`` only; None:
                ``BudgetedMPPI.default_budget``).
            throttle_max: cap on the planned throttle this cycle (the latency-scaled speed
                limit; ``MPPI.plan``).
        """
        if not 0 <= model_index < len(self.library):
            raise ValueError(
                f"model index must be in [0, {len(self.library) - 1}], got {model_index!r}"
            )
        at_budget = {}
        if budget is not None:
            if not isinstance(self.planner, BudgetedMPPI):
                raise ValueError("a budget needs a ClosedLoop built with budgets")
            at_budget = {"budget": budget}
        state = self.world.state()
        plan = self.planner.plan(
            torch.from_numpy(state).float(),
            self.planner_library[model_index],
            self.planner_terrain,
            self.cost.at(self.update_track().progress),
            throttle_max=throttle_max,
            **at_budget,
        )
        period = self.sim.control_period
        if callable(latency):
            latency = latency(model_index, plan.time_s)
        latency = max(0.0, float(latency))
        if latency > 0:  # the old command keeps acting while the planner computes
            self.world.simulate(latency)
        command = plan.u0.numpy().astype(np.float64)
        self.world.apply(float(command[0]), float(command[1]))
        rest = period - latency
        if rest > 0:
            self.world.simulate(rest)
        return Cycle(
            state=state,
            control=command,
            plan=plan,
            duration_s=max(period, latency),
            latency_s=latency,
        )

    # -- episode status -------------------------------------------------------------------

    def reached_goal(self, state: np.ndarray | None = None) -> bool:
        """Whether the chassis is within the goal radius (``state``: a fresh reading)."""
        xy = (self.world.state() if state is None else state)[:2]
        return bool(np.hypot(*(xy - np.asarray(self.course.goal))) <= self.course.goal_radius)

    def update_track(self) -> Track:
        """Move the tracked progress to the vehicle's place on the path now and return it.

        The projection searches only near the tracked progress (1 m back, 3 m ahead), so
        a path that folds back on itself cannot make progress jump; every call moves the
        tracked progress, so the next call searches from here.
        """
        s, d, t = self.path.project(self.world.state()[:2], self._s - 1.0, self._s + 3.0)
        self._s = float(s)
        return Track(float(s), float(d), float(t))
