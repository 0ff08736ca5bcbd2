"""The closed loop: world + MPPI + a model of the library, one control cycle at a time.

``ado-gym drive`` runs this loop with a fixed model; the Gymnasium env wraps
the same loop and lets the agent pick the model. One cycle:

1. read the vehicle state;
2. plan with the chosen model (MPPI, warm-started);
3. the new command reaches the actuators after the planning latency: until
   then the previous command keeps acting; a latency above the control period
   stretches the cycle;
4. simulate to the end of the cycle.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import torch

from ado_gym.config import SimConfig
from ado_gym.dynamics.terrain_map import TerrainMap
from ado_gym.planning.budgets import BudgetedMPPI
from ado_gym.planning.costs import CostWeights, PathCost
from ado_gym.planning.mppi import MPPI, MPPIConfig, PlanResult
from ado_gym.planning.path import PathField, ReferencePath
from ado_gym.terrain.course import Course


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
        library: sequence of ``KinodynamicModel``.
        mppi: planner config (``MPPIConfig.paper()`` or ``.fast()``).
        weights: cost weights.
        terrain: the map the models read (default: the privileged course map).
        budgets: (K, H) pairs: plan at the budget ``cycle`` names (``BudgetedMPPI``,
            the joint action) instead of at ``mppi``'s own K and H.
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
        self.cost = PathCost(PathField(self.path, course.extent), self.terrain, self.weights)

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
        self._s = self.progress()[0]
        return self.world.state()

    def get_state(self) -> dict:
        """What the next cycle depends on besides the world: the planner's state, the
        tracked progress (m) and the cost's progress origin (m)."""
        return {"planner": self.planner.get_state(), "s": self._s, "s0": self.cost.s0}

    def set_state(self, state: dict) -> None:
        """Back to a ``get_state`` reading (the world is restored on its own)."""
        self.planner.set_state(state["planner"])
        self._s, self.cost.s0 = state["s"], state["s0"]

    def cycle(self, model_index: int, latency=0.0, budget: int | None = None) -> Cycle:
        """Plan with model ``model_index`` and advance the world by one control cycle.

        Args:
            latency: time (s) between reading the state and the command taking effect,
                or a callable ``(model_index, plan_time_s) -> s`` (a ``LatencyModel.of``).
            budget: index of the (K, H) budget to plan at (with ``budgets`` only).
        """
        if not 0 <= model_index < len(self.library):
            raise ValueError(
                f"model index must be in [0, {len(self.library) - 1}], got {model_index!r}"
            )
        if budget is not None:
            if not isinstance(self.planner, BudgetedMPPI):
                raise ValueError("a budget needs a ClosedLoop built with budgets")
            self.planner.budget = budget
        state = self.world.state()
        self.cost.s0 = self.progress()[0]
        plan = self.planner.plan(
            torch.from_numpy(state).float(), self.library[model_index], self.terrain, self.cost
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

    def track(self) -> tuple[float, float, float]:
        """(arc-length progress m, cross-track error m, path tangent rad) now.

        Tracked: the projection searches only near the previous progress (1 m back, 3 m
        ahead), so a path that folds back on itself cannot make progress jump.
        """
        s, d, t = self.path.project(self.world.state()[:2], self._s - 1.0, self._s + 3.0)
        self._s = float(s)
        return float(s), float(d), float(t)

    def progress(self) -> tuple[float, float]:
        """(arc-length progress along the path in m, cross-track error in m) now."""
        return self.track()[:2]
