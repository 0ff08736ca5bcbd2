"""The model library M1, M2, M3 with the shipped (or given) weights."""

from __future__ import annotations

import os

from ado_gym.dynamics.m1_bicycle import BicycleSE3
from ado_gym.dynamics.m2_residual import M2_WEIGHTS, BicycleResidual
from ado_gym.dynamics.m3_terrain_net import M3_WEIGHTS, TerrainNet

#: Library order: index i of the env's action is MODEL_NAMES[i].
MODEL_NAMES = ("M1", "M2", "M3")


def load_library(weights_dir: str | None = None) -> list:
    """[M1, M2, M3], the learned ones loaded from ``weights_dir`` (default: shipped weights).

    Raises:
        WeightsError: a weights file is missing, corrupt or of the wrong shape.
    """
    m2_path, m3_path = M2_WEIGHTS, M3_WEIGHTS
    if weights_dir is not None:
        m2_path = os.path.join(weights_dir, os.path.basename(M2_WEIGHTS))
        m3_path = os.path.join(weights_dir, os.path.basename(M3_WEIGHTS))
    return [BicycleSE3(), BicycleResidual.load(m2_path), TerrainNet.load(m3_path)]
