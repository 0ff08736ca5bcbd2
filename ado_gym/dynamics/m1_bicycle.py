"""M1, the SE(3) bicycle: planar kinematics for the whole horizon at once + plane fit.

x, y, yaw follow the kinematic bicycle at the chassis centre (sideslip
included), with speed and curvature lagging throttle and steer
(``base.bicycle_motion``). Nothing depends on the previous step's *predicted*
state except through linear filters and sums, so the whole horizon is a few
matrix products and cumulative sums (no Python loop over time). z, roll and
pitch come from a plane fitted to the terrain under the four wheel contact
points (``base.plane_fit_attitude``), one batched lookup for all K x H poses.
"""

from __future__ import annotations

import torch

from ado_gym.config import DynamicsConfig
from ado_gym.dynamics.base import bicycle_motion, check_rollout_inputs, plane_fit_attitude
from ado_gym.dynamics.terrain_map import TerrainMap, wrap_angle


class BicycleSE3:
    """M1. Stateless and parameter-free beyond ``DynamicsConfig``."""

    name = "M1"
    description = ("SE(3) bicycle: horizon-parallel kinematics (lag filters as matrix products, "
                   "cumulative sums) and one batched 4-point plane fit per pose; no learned "
                   "parameters")

    def __init__(self, config: DynamicsConfig | None = None) -> None:
        self.config = config or DynamicsConfig()

    def rollout(self, x0: torch.Tensor, controls: torch.Tensor,
                terrain: TerrainMap) -> torch.Tensor:
        """x0 (K, 12), controls (K, H, 2) -> states (K, H + 1, 12)."""
        check_rollout_inputs(x0, controls)
        cfg = self.config
        dt = cfg.dt
        vx, vy, wz = bicycle_motion(x0, controls, cfg)           # (K, H) step means
        dyaw = wz * dt
        yaw_end = x0[:, 5:6] + torch.cumsum(dyaw, dim=1)         # heading after each step
        mid = yaw_end - 0.5 * dyaw                               # midpoint-rule heading
        cos, sin = torch.cos(mid), torch.sin(mid)
        x = x0[:, 0:1] + torch.cumsum((cos * vx - sin * vy) * dt, dim=1)
        y = x0[:, 1:2] + torch.cumsum((sin * vx + cos * vy) * dt, dim=1)
        z, roll, pitch = plane_fit_attitude(x, y, yaw_end, terrain, cfg)  # one batched fit
        k, h = vx.shape
        # Assemble as (12, K, H + 1) and return the permuted view: contiguous writes, and
        # only the unmodelled channels (vz, wx, wy) zeroed instead of the whole buffer.
        out = x0.new_empty(12, k, h + 1)
        out[:, :, 0] = x0.T
        out[8:11, :, 1:] = 0.0
        for i, part in ((0, x), (1, y), (2, z), (3, roll), (4, pitch), (5, wrap_angle(yaw_end)),
                        (6, vx), (7, vy), (11, wz)):
            out[i, :, 1:] = part
        return out.permute(1, 2, 0)
