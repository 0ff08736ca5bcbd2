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
from ado_gym.dynamics.base import (
    PITCH,
    ROLL,
    VX,
    VY,
    WZ,
    YAW,
    Z,
    bicycle_motion,
    check_rollout_inputs,
    plane_fit_attitude,
)
from ado_gym.dynamics.terrain_map import TerrainMap, wrap_angle
from ado_gym.numerics import recorded_by_autograd


class BicycleSE3:
    """M1. Stateless and parameter-free beyond ``DynamicsConfig``."""

    name = "M1"
    #: Reads the terrain heights (the plane fit), not its classes.
    reads_terrain = False
    description = (
        "SE(3) bicycle: horizon-parallel kinematics (lag filters as matrix products, "
        "cumulative sums) and one batched 4-point plane fit per pose; no learned "
        "parameters"
    )

    def __init__(self, config: DynamicsConfig | None = None) -> None:
        self.config = config or DynamicsConfig()

    def rollout(
        self, x0: torch.Tensor, controls: torch.Tensor, terrain: TerrainMap
    ) -> torch.Tensor:
        """x0 (K, 12), controls (K, H, 2) -> states (K, H + 1, 12)."""
        check_rollout_inputs(x0, controls)
        if recorded_by_autograd(x0, controls):
            raise ValueError(
                "M1's rollout is not differentiable (it writes into its output "
                "in place): pass tensors that do not require grad, or call it "
                "under torch.no_grad()"
            )
        cfg = self.config
        dt = cfg.dt
        k, h = controls.shape[:2]
        # The output is a (12, K, H + 1) buffer, returned as a permuted view: each channel's
        # steps 1..H are a (K, H) view (rows of H + 1) that its last op writes into (out=),
        # so nothing is copied into place at the end; only the unmodelled channels (vz, wx,
        # wy) are zeroed.
        out = x0.new_empty(12, k, h + 1)
        out[:, :, 0] = x0.T
        rows = out[:, :, 1:]  # (12, K, H): steps 1..H
        rows[8:11] = 0.0
        vx, vy, wz = bicycle_motion(
            x0,
            controls,
            cfg,  # (K, H) step means
            out=(rows[VX], rows[VY], rows[WZ]),
        )
        dyaw = wz * dt
        yaw_end = x0[:, YAW : YAW + 1] + torch.cumsum(dyaw, dim=1)  # heading after each step
        mid = yaw_end - 0.5 * dyaw  # midpoint-rule heading
        cos, sin = torch.cos(mid), torch.sin(mid)
        x = torch.add(x0[:, 0:1], torch.cumsum((cos * vx - sin * vy) * dt, dim=1), out=rows[0])
        y = torch.add(x0[:, 1:2], torch.cumsum((sin * vx + cos * vy) * dt, dim=1), out=rows[1])
        # one batched plane fit for all K x H poses: z, roll, pitch
        plane_fit_attitude(x, y, yaw_end, terrain, cfg, out=(rows[Z], rows[ROLL], rows[PITCH]))
        wrap_angle(yaw_end, out=rows[YAW])
        return out.permute(1, 2, 0)
