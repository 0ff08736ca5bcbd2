"""MPPI cost: follow the reference path, stay upright, make progress, stay on the map.

Running cost per step (averaged over the horizon) and a terminal cost on the
last predicted state, as in the paper's cost formulation. All terms are
batched over (K, H + 1, 12) predicted states.
"""

from __future__ import annotations

import dataclasses

import torch

from ado_gym.config import _check_positive, check_non_negative
from ado_gym.dynamics.terrain_map import TerrainMap
from ado_gym.planning.path import PathField, ReferencePath


@dataclasses.dataclass(frozen=True)
class CostWeights:
    """Named weights of the MPPI cost.

    Attributes:
        path: per metre of distance to the reference path (running).
        heading: per unit of ``1 - cos(yaw - path tangent)`` (running).
        attitude: per rad^2 of roll and pitch beyond ``attitude_soft`` (running).
        attitude_soft: roll/pitch (rad) below which attitude costs nothing.
        rollover: added per step where |roll| or |pitch| exceeds ``rollover_limit``.
        rollover_limit: rad.
        progress: per metre of arc-length progress along the path (terminal, a reward).
        goal: per metre of terminal distance to the goal, once the goal is within the
            corridor ahead.
        goal_reach: reward for a trajectory that enters the goal circle; its costs after
            that point do not count (the episode ends there), so the planner does not
            shy away from goals near the map edge.
        goal_radius: m.
        corridor: added per step whose nearest path point lies outside the stretch
            [s0 - 1 m, s0 + corridor_ahead] ahead of the robot's progress s0: a point
            nearer to a later part of a folded path is a shortcut, not progress.
        corridor_ahead: m; about the distance a horizon can cover.
        off_map: added per step spent within ``map_margin`` m of the map edge or beyond.
        map_margin: m.
        reverse: per unit of negative throttle (running): the crawler should drive forward.
    """

    path: float = 10.0
    heading: float = 1.0
    attitude: float = 30.0
    attitude_soft: float = 0.3
    rollover: float = 50.0
    rollover_limit: float = 0.75
    progress: float = 2.0
    goal: float = 1.0
    goal_reach: float = 20.0
    goal_radius: float = 0.4
    corridor: float = 20.0
    corridor_ahead: float = 6.0
    off_map: float = 100.0
    map_margin: float = 0.3
    reverse: float = 0.5

    def __post_init__(self) -> None:
        check_non_negative(self, "CostWeights.")
        _check_positive(self, "rollover_limit")


class PathCost:
    """Evaluates the cost of sampled trajectories for one course.

    Args:
        field: the course's ``PathField``.
        terrain: the map (for the off-map test).
        weights: cost weights.
    """

    def __init__(self, field: PathField, terrain: TerrainMap,
                 weights: CostWeights | None = None) -> None:
        self.field = field
        self.terrain = terrain
        self.weights = weights or CostWeights()
        self.goal = torch.tensor(field.path.goal, dtype=torch.float32)
        self.length = field.path.length
        #: the robot's current arc-length progress, m; set by the closed loop each cycle
        self.s0 = 0.0

    @classmethod
    def for_course(cls, course, terrain: TerrainMap,
                   weights: CostWeights | None = None) -> PathCost:
        """The cost of following ``course``'s waypoints (a ``terrain.course.Course``)."""
        return cls(PathField(ReferencePath(course.waypoints), course.extent), terrain, weights)

    def __call__(self, states: torch.Tensor, controls: torch.Tensor) -> torch.Tensor:
        """states (K, H + 1, 12), controls (K, H, 2) -> (K,) total cost."""
        w = self.weights
        xy = states[:, 1:, :2]
        # Per channel and per angle rather than over trailing axes of size 2 or 4: the path
        # field's channels come out contiguous and no term reduces over a tiny last axis
        # (same values as the stacked form).
        dist, s, tangent_cos, tangent_sin = self.field.sample_channels(xy)    # 4 x (K, H)
        heading_err = 1.0 - (tangent_cos * torch.cos(states[:, 1:, 5])
                             + tangent_sin * torch.sin(states[:, 1:, 5]))
        roll, pitch = states[:, 1:, 3].abs(), states[:, 1:, 4].abs()
        excess_roll = (roll - w.attitude_soft).clamp(min=0.0)
        excess_pitch = (pitch - w.attitude_soft).clamp(min=0.0)
        rolled = (roll > w.rollover_limit) | (pitch > w.rollover_limit)
        running = (w.path * dist + w.heading * heading_err
                   + w.attitude * (excess_roll * excess_roll + excess_pitch * excess_pitch)
                   + w.rollover * rolled.float()
                   + w.off_map * (~self.terrain.contains(xy, w.map_margin)).float()
                   + w.reverse * (-controls[..., 0]).clamp(min=0.0))
        inside = (s >= self.s0 - 1.0) & (s <= self.s0 + w.corridor_ahead)
        running = running + w.corridor * (~inside).float()
        # progress counts only along the corridor: the last in-corridor point of each sample
        s_in = torch.where(inside, s, torch.full_like(s, -1e9)).amax(1)
        progress = (s_in - self.s0).clamp(min=0.0, max=w.corridor_ahead)
        total = -w.progress * progress
        if self.length - self.s0 <= w.corridor_ahead:
            to_goal = torch.linalg.vector_norm(xy - self.goal, dim=-1)      # (K, H)
            reached = torch.cumsum((to_goal <= w.goal_radius).float(), dim=1) > 0
            running = running * (~reached).float()                           # episode over
            total = (total + w.goal * to_goal[:, -1] * (~reached[:, -1]).float()
                     - w.goal_reach * reached[:, -1].float())
        return running.mean(1) + total
