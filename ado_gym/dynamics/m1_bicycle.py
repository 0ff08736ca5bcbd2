"""M1, the SE(3) bicycle: planar kinematics for the whole horizon at once + plane fit.

x, y, yaw follow the kinematic bicycle with commanded speed and steering;
because nothing depends on the previous step's *predicted* state except
through sums, the whole horizon is a few cumulative sums (no Python loop over
time). z, roll and pitch come from a plane fitted to the terrain under the four
wheel contact points (``base.plane_fit_attitude``), one batched lookup for all
K x H poses.
"""

from __future__ import annotations

import torch

from ado_gym.config import DynamicsConfig
from ado_gym.dynamics.base import check_rollout_inputs, commanded_motion, plane_fit_attitude
from ado_gym.dynamics.terrain_map import TerrainMap, wrap_angle


class BicycleSE3:
    """M1. Stateless and parameter-free beyond ``DynamicsConfig``."""

    name = "M1"
    description = ("SE(3) bicycle: horizon-parallel kinematics (cumulative sums) and one "
                   "batched 4-point plane fit per pose; no learned parameters")

    def __init__(self, config: DynamicsConfig | None = None) -> None:
        self.config = config or DynamicsConfig()

    def rollout(self, x0: torch.Tensor, controls: torch.Tensor,
                terrain: TerrainMap) -> torch.Tensor:
        """x0 (K, 12), controls (K, H, 2) -> states (K, H + 1, 12)."""
        check_rollout_inputs(x0, controls)
        cfg = self.config
        dt = cfg.dt
        v, yaw_rate = commanded_motion(controls, cfg)            # (K, H)
        dyaw = yaw_rate * dt
        yaw_end = x0[:, 5:6] + torch.cumsum(dyaw, dim=1)         # heading after each step
        mid = yaw_end - 0.5 * dyaw                               # midpoint-rule heading
        x = x0[:, 0:1] + torch.cumsum(v * torch.cos(mid) * dt, dim=1)
        y = x0[:, 1:2] + torch.cumsum(v * torch.sin(mid) * dt, dim=1)
        z, roll, pitch = plane_fit_attitude(x, y, yaw_end, terrain, cfg)  # one batched fit
        k, h = v.shape
        # Assemble as (12, K, H + 1) and return the permuted view: contiguous writes, and
        # only the unmodelled channels (vy, vz, wx, wy) zeroed instead of the whole buffer.
        out = x0.new_empty(12, k, h + 1)
        out[:, :, 0] = x0.T
        out[7:11, :, 1:] = 0.0
        for i, part in ((0, x), (1, y), (2, z), (3, roll), (4, pitch), (5, wrap_angle(yaw_end)),
                        (6, v), (11, yaw_rate)):
            out[i, :, 1:] = part
        return out.permute(1, 2, 0)
