"""M2, bicycle + learned residual: the M1 prior corrected by a small MLP, step by step.

The MLP sees the previous step's predicted state (body velocities, roll,
pitch) and the step's control, and predicts the correction to the bicycle's
planar displacement. That dependence on its own previous output is what makes
M2 sequential over the horizon (the paper's "sequential time dependency"),
and what lets it capture the speed and steering transients M1 ignores.
"""

from __future__ import annotations

import os

import torch
from torch import nn

from ado_gym.config import DynamicsConfig
from ado_gym.dynamics.base import (
    N_STEP_FEATURES,
    PlaneFit,
    check_rollout_inputs,
    commanded_motion,
    mlp_forward,
    parts_of,
    planar_step,
    pose_basis,
    stack_parts,
    step_features,
)
from ado_gym.dynamics.terrain_map import TerrainMap
from ado_gym.dynamics.weights import WEIGHTS_DIR, header_int, load_into, read_weights

M2_WEIGHTS = os.path.join(WEIGHTS_DIR, "m2_residual.npz")


class ResidualMLP(nn.Module):
    """(K, 8) step features -> (K, 3) planar residual (scaled units, see ``planar_step``)."""

    def __init__(self, hidden: int = 48) -> None:
        super().__init__()
        self.hidden = hidden
        self.net = nn.Sequential(nn.Linear(N_STEP_FEATURES, hidden), nn.ReLU(),
                                 nn.Linear(hidden, hidden), nn.ReLU(), nn.Linear(hidden, 3))

    def forward(self, features: torch.Tensor) -> torch.Tensor:
        return mlp_forward(self.net, features)


class BicycleResidual(nn.Module):
    """M2."""

    name = "M2"
    description = ("bicycle + residual MLP (8-48-48-3): sequential over the horizon, one MLP "
                   "call and one 4-point plane fit per step")

    def __init__(self, config: DynamicsConfig | None = None, hidden: int = 48) -> None:
        super().__init__()
        self.config = config or DynamicsConfig()
        self.mlp = ResidualMLP(hidden)

    @classmethod
    def load(cls, path: str = M2_WEIGHTS) -> BicycleResidual:
        """The model with weights from ``path`` (default: the shipped ones)."""
        tensors, header = read_weights(path)
        model = cls(hidden=header_int(header, "hidden", path))
        load_into(model.mlp, tensors, path)
        model.header = header
        return model.eval()

    def rollout(self, x0: torch.Tensor, controls: torch.Tensor,
                terrain: TerrainMap) -> torch.Tensor:
        """x0 (K, 12), controls (K, H, 2) -> states (K, H + 1, 12)."""
        check_rollout_inputs(x0, controls)
        cfg = self.config
        plane = PlaneFit(terrain, cfg)
        v_cmd, r_cmd = commanded_motion(controls, cfg)  # (K, H) each, for all steps at once
        parts = parts_of(x0)
        history = [parts]
        for k in range(controls.shape[1]):
            v, r = v_cmd[:, k], r_cmd[:, k]
            residual = self.mlp(step_features(parts, controls[:, k], r, cfg))
            x, y, yaw, vx, vy, wz = planar_step(parts, v, r, residual, cfg)
            z, roll, pitch = plane.from_basis(pose_basis(x, y, yaw))
            parts = (x, y, z, roll, pitch, yaw, vx, vy, wz)
            history.append(parts)
        return stack_parts(history)
