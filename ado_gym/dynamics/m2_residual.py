"""M2, bicycle + learned residual: the bicycle prior corrected by a small MLP, step by step.

The MLP sees the previous step's predicted state (body velocities, roll,
pitch) and the step's control, and predicts the correction to the steady-state
bicycle's mean velocities over the step (vx, vy, wz). That dependence on its own
previous output is what makes M2 sequential over the horizon (the paper's
"sequential time dependency"), and what lets it capture the speed and steering
transients of the vehicle.
It is fitted on firm ground only (``training.train_models.M2_CLASSES``) and
sees no terrain: like M1 it cannot express slip on sand or rock (the paper's
split between M2 and M3).
"""

from __future__ import annotations

import os

import torch
from torch import nn

from ado_gym.config import DynamicsConfig
from ado_gym.dynamics.sequential import N_STEP_FEATURES, linear_layers, sequential_rollout
from ado_gym.dynamics.terrain_map import TerrainMap
from ado_gym.dynamics.weights import WEIGHTS_DIR, header_int, load_into, read_weights

M2_WEIGHTS = os.path.join(WEIGHTS_DIR, "m2_residual.npz")


class ResidualMLP(nn.Module):
    """8 step features -> 3 planar residual rows (units: see ``dynamics.sequential``)."""

    def __init__(self, hidden: int = 48) -> None:
        super().__init__()
        self.hidden = hidden
        self.net = nn.Sequential(
            nn.Linear(N_STEP_FEATURES, hidden),
            nn.ReLU(),
            nn.Linear(hidden, hidden),
            nn.ReLU(),
            nn.Linear(hidden, 3),
        )

    def forward(self, features: torch.Tensor) -> torch.Tensor:
        """(N, 8) -> (N, 3); rollouts run the same layers in row layout (``sequential``)."""
        return self.net(features)


class BicycleResidual(nn.Module):
    """M2."""

    name = "M2"
    #: Reads the terrain heights (the plane fit), not its classes.
    reads_terrain = False
    description = (
        "bicycle + residual MLP (8-48-48-3): sequential over the horizon, one MLP "
        "call and one 4-point plane fit per step"
    )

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

    def rollout(
        self, x0: torch.Tensor, controls: torch.Tensor, terrain: TerrainMap
    ) -> torch.Tensor:
        """x0 (K, 12), controls (K, H, 2) -> states (K, H + 1, 12)."""
        return sequential_rollout(x0, controls, terrain, self.config, linear_layers(self.mlp.net))
