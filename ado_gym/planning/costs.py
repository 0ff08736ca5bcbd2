"""MPPI cost: follow the reference path, stay upright, make progress, keep moving as commanded,
stay on the map.

Running cost per step (averaged over the horizon) and a terminal cost on the
last predicted state, as in the paper's cost formulation. All terms are
batched over (K, H + 1, 12) predicted states.
"""

from __future__ import annotations

import dataclasses
import functools
from collections.abc import Callable

import torch

from ado_gym.config import DynamicsConfig, _check_positive, check_non_negative
from ado_gym.dynamics.terrain_map import TerrainMap
from ado_gym.numerics import recorded_by_autograd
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
        speed_loss: per m/s by which the predicted forward speed falls short of
            ``speed_kept`` times the commanded one, ``throttle * v_max`` (running). A model
            that foresees the crawler bogging down in sand or hanging on a rock makes such
            trajectories dear; a model that does not, cannot.
        speed_kept: share of the commanded speed below which a predicted speed counts as
            lost; the ordinary lag and slip of driving stay above it.
        stall: per m/s by which the predicted speed (forward or back) at the end of the
            horizon falls short of ``stall_speed`` (terminal), unless the goal is reached: the
            trajectory must end in a state the crawler can go on from, not bogged down in a
            bowl of sand or hung up on a rock. Only a model that foresees the stall makes
            such an ending dear.
        stall_speed: m/s.
    """

    path: float = 10.0
    heading: float = 1.0
    attitude: float = 30.0
    attitude_soft: float = 0.3
    rollover: float = 50.0
    rollover_limit: float = 0.75
    progress: float = 4.0
    goal: float = 1.0
    goal_reach: float = 20.0
    goal_radius: float = 0.4
    corridor: float = 20.0
    corridor_ahead: float = 6.0
    off_map: float = 100.0
    map_margin: float = 0.3
    reverse: float = 0.5
    speed_loss: float = 4.0
    speed_kept: float = 0.5
    stall: float = 40.0
    stall_speed: float = 0.25

    def __post_init__(self) -> None:
        check_non_negative(self, "CostWeights.")
        _check_positive(self, "rollover_limit")


class PathCost:
    """Evaluates the cost of sampled trajectories for one course.

    The cost runs where its inputs are: ``field`` and ``terrain`` on the planner's device
    (``PathField.to``, ``TerrainMap.to``).

    Args:
        field: the course's ``PathField``.
        terrain: the map (for the off-map test).
        weights: cost weights.
        v_max: forward speed at throttle 1 on firm flat ground, m/s (the models'
            ``DynamicsConfig.v_max``): the commanded speed of the speed-loss term.
    """

    def __init__(
        self,
        field: PathField,
        terrain: TerrainMap,
        weights: CostWeights | None = None,
        v_max: float | None = None,
    ) -> None:
        self.field = field
        self.terrain = terrain
        self.weights = weights or CostWeights()
        self.v_max = DynamicsConfig().v_max if v_max is None else float(v_max)
        self.goal = torch.tensor(field.path.goal, dtype=torch.float32, device=field.device)
        self.length = field.path.length

    @classmethod
    def for_course(
        cls, course, terrain: TerrainMap, weights: CostWeights | None = None
    ) -> PathCost:
        """The cost of following ``course``'s waypoints (a ``terrain.course.Course``)."""
        return cls(PathField(ReferencePath(course.waypoints), course.extent), terrain, weights)

    def at(self, progress: float) -> Callable[[torch.Tensor, torch.Tensor], torch.Tensor]:
        """The cost with the robot at arc-length ``progress`` (m), as a planner calls it:
        ``(states, controls) -> (K,)``."""
        return functools.partial(self, progress=progress)

    def __call__(
        self, states: torch.Tensor, controls: torch.Tensor, progress: float = 0.0
    ) -> torch.Tensor:
        """states (K, H + 1, 12), controls (K, H, 2) -> (K,) total cost.

        Args:
            progress: the robot's arc-length progress now, m: where the corridor and the
                progress term start.

        Raises:
            ValueError: autograd would record the call: the terms are summed in place,
                so the cost is not differentiable (sampling planners do not need it).
        """
        if recorded_by_autograd(states, controls):
            raise ValueError(
                "PathCost is computed in place and is not differentiable: call "
                "it under torch.no_grad() or torch.inference_mode() (as "
                "MPPI.plan does), or on detached states and controls"
            )
        w = self.weights
        # M2's and M3's states are a view of a step-major (H + 1, 12, K) buffer. For them
        # the terms run on (H, K) views, whose rows are contiguous, rather than on (K, H)
        # views that read every channel with a stride of 12 K and mix with the path
        # field's (K, H) reads element by element. The terms are elementwise, so their
        # values are the same either way, and the sums over the horizon below run on a
        # (K, H) tensor in both cases.
        step_major = states.shape[0] > 1 and states.stride(0) == 1
        steps = states[:, 1:].transpose(0, 1) if step_major else states[:, 1:]  # (H, K, 12)
        throttle = controls[..., 0].T if step_major else controls[..., 0]  # or (K, H, ...)
        xy, yaw = steps[..., :2], steps[..., 5]
        # Per channel and per angle rather than over trailing axes of size 2 or 4: the path
        # field's channels come out contiguous and no term reduces over a tiny last axis.
        # The terms are summed in place, in the order of the formula: the same values as
        # the expression with a fresh tensor per operation, with a working set of a few
        # tensors instead of about 25, which is what the planning call's memory traffic
        # (not its arithmetic) is made of.
        dist, s, tangent_cos, tangent_sin = self.field.sample_channels(xy)
        heading_err = torch.cos(yaw).mul_(tangent_cos).add_(torch.sin(yaw).mul_(tangent_sin))
        heading_err.neg_().add_(1.0)  # 1 - cos(yaw - tangent)
        roll, pitch = steps[..., 3].abs(), steps[..., 4].abs()
        rolled = (roll > w.rollover_limit).logical_or_(pitch > w.rollover_limit).float()
        excess_roll = roll.sub_(w.attitude_soft).clamp_(min=0.0)
        excess_pitch = pitch.sub_(w.attitude_soft).clamp_(min=0.0)
        attitude = excess_roll.mul_(excess_roll).add_(excess_pitch.mul_(excess_pitch))
        running = dist.mul(w.path).add_(heading_err.mul_(w.heading))
        running.add_(attitude.mul_(w.attitude)).add_(rolled.mul_(w.rollover))
        running.add_((~self.terrain.contains(xy, w.map_margin)).float().mul_(w.off_map))
        running.add_(throttle.neg().clamp_(min=0.0).mul_(w.reverse))
        if w.speed_loss > 0:  # commanded minus predicted forward speed, where positive
            wanted = throttle.mul(self.v_max * w.speed_kept)
            shortfall = torch.sub(wanted, steps[..., 6]).clamp_(min=0.0)
            # never more than was asked for: commanding a stop is not a loss of speed
            shortfall = torch.minimum(shortfall, wanted.clamp_(min=0.0), out=shortfall)
            running.add_(shortfall.mul_(w.speed_loss))
        inside = (s >= progress - 1.0).logical_and_(s <= progress + w.corridor_ahead)
        outside = ~inside
        running.add_(outside.float().mul_(w.corridor))
        # progress counts only along the corridor: the last in-corridor point of each sample
        s_in = s.masked_fill(outside, -1e9).amax(0 if step_major else 1)
        total = s_in.sub_(progress).clamp_(min=0.0, max=w.corridor_ahead).mul_(-w.progress)
        if step_major:
            running = running.T.contiguous()  # (K, H)
        end_speed = states[:, -1, 6].abs()  # backing off a rock is not stalling
        stalled = end_speed.neg_().add_(w.stall_speed).clamp_(min=0.0).mul_(w.stall)
        if self.length - progress <= w.corridor_ahead:
            to_goal = torch.linalg.vector_norm(states[:, 1:, :2] - self.goal, dim=-1)  # (K, H)
            reached = torch.cumsum((to_goal <= w.goal_radius).float(), dim=1) > 0
            running.mul_((~reached).float())  # episode over
            total = (
                total
                + w.goal * to_goal[:, -1] * (~reached[:, -1]).float()
                - w.goal_reach * reached[:, -1].float()
            )
            stalled.mul_((~reached[:, -1]).float())  # stopping at the goal is fine
        return running.mean(1) + total + stalled
