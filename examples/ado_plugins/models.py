"""``SlipBicycle``: a fourth model for the library, the SE(3) bicycle with terrain slip.

M1 commands the speed ``throttle * v_max`` everywhere; on sand the crawler reaches 40 %
of it and uphill less. ``SlipBicycle`` keeps M1's kinematics and scales the commanded
speed per step by what the ground under the predicted pose allows: a per-class factor
(``speed_factor``, the class probabilities of the map's semantic layer blended) times a
grade factor ``1 - grade * sin(uphill pitch)``. The pose of each step comes from a first
M1 pass, so a rollout is two M1 rollouts and one read of the semantic layer: about twice
M1's cost, no learned parameters, and it reads the terrain classes.

Use it as ``ado_plugins.models:SlipBicycle`` (this folder's parent on ``PYTHONPATH``),
e.g. ``gym.make(ado_gym.ENV_IDS[0], models=["M1", "M2", "M3",
"ado_plugins.models:SlipBicycle"])``. Its coefficients are measured in the simulator by
``python -m ado_plugins.calibrate --out slip.json`` and given as
``ado_plugins.models:SlipBicycle:calibration=slip.json``; the defaults below are that
command's output on the v1 terrain physics (soil model).
"""

from __future__ import annotations

import json

import torch

from ado_gym.config import DynamicsConfig
from ado_gym.dynamics.base import PITCH, check_rollout_inputs
from ado_gym.dynamics.m1_bicycle import BicycleSE3
from ado_gym.dynamics.terrain_map import TerrainMap, bilinear_channels
from ado_gym.terrain.classes import CLASS_NAMES

#: Steady speed at full throttle per class over the concrete one, and the grade
#: coefficient (``python -m ado_plugins.calibrate`` on the v1 physics, 3 s drives).
DEFAULT_CALIBRATION = {
    "speed_factor": {
        "concrete": 1.0,
        "grass": 0.936,
        "sand": 0.613,
        "stone_dust": 0.892,
        "rock": 0.835,
    },
    "grade": 0.694,
}


class SlipBicycle:
    """M1 with the speed the terrain allows (see the module docstring).

    Args:
        calibration: a JSON file of ``{"speed_factor": {class: factor}, "grade": g}``
            (``python -m ado_plugins.calibrate``); default ``DEFAULT_CALIBRATION``.
        name: the model's label in the library (actions, tables, logs).
    """

    description = (
        "slip bicycle: M1's kinematics with the commanded speed scaled by the terrain "
        "class and uphill grade under each predicted pose (two M1 passes)"
    )
    #: Nominal planning time at K = 2000, H = 30 on the paper's Jetson: M1's 2.70 ms times
    #: the rollout-time ratio of this model to M1 here (docs/plugins.md: 2.2).
    latency_ms = 5.9
    #: Reads the semantic layer.
    reads_terrain = True

    def __init__(self, calibration: str | None = None, name: str = "M4") -> None:
        cal = DEFAULT_CALIBRATION
        if calibration:
            with open(calibration, encoding="utf-8") as fh:
                cal = json.load(fh)
        self.name = str(name)
        self.config = DynamicsConfig()
        self.bicycle = BicycleSE3(self.config)
        self.speed_factor = torch.tensor(
            [float(cal["speed_factor"][c]) for c in CLASS_NAMES], dtype=torch.float32
        )
        self.grade = float(cal["grade"])

    def rollout(
        self, x0: torch.Tensor, controls: torch.Tensor, terrain: TerrainMap
    ) -> torch.Tensor:
        """x0 (K, 12), controls (K, H, 2) -> states (K, H + 1, 12); states[:, 0] == x0."""
        check_rollout_inputs(x0, controls)
        first = self.bicycle.rollout(x0, controls, terrain)  # the poses to read the ground at
        poses = first[:, :-1]  # (K, H, 12): the state each step starts from
        classes = bilinear_channels(
            terrain.semantics, terrain.origin, terrain.resolution, poses[..., :2]
        )  # (C, K, H)
        factor = torch.tensordot(self.speed_factor, classes, dims=1)  # (K, H)
        uphill = (-poses[..., PITCH]).clamp(min=0.0)  # nose up is negative pitch
        factor = factor * (1.0 - self.grade * torch.sin(uphill)).clamp(min=0.1)
        scaled = controls.clone()
        scaled[..., 0] *= factor
        return self.bicycle.rollout(x0, scaled, terrain)
