import numpy as np
import pytest
import torch

from ado_gym.dynamics.m2_residual import M2_WEIGHTS, BicycleResidual
from ado_gym.dynamics.m3_terrain_net import M3_WEIGHTS, TerrainNet
from ado_gym.dynamics.weights import WeightsError, read_weights, save_weights


def test_shipped_weights_load_without_pickle():
    for path in (M2_WEIGHTS, M3_WEIGHTS):
        with np.load(path, allow_pickle=False) as data:
            assert "__header__" in data.files
    assert BicycleResidual.load().header["model"] == "M2"
    assert TerrainNet.load().header["model"] == "M3"


def test_round_trip(tmp_path):
    model = BicycleResidual()
    path = str(tmp_path / "m2.npz")
    save_weights(path, model.mlp, {"model": "M2", "hidden": model.mlp.hidden})
    loaded = BicycleResidual.load(path)
    for a, b in zip(model.mlp.state_dict().values(), loaded.mlp.state_dict().values(), strict=True):
        torch.testing.assert_close(a, b)


def test_missing_file_names_the_file_and_the_fix(tmp_path):
    path = str(tmp_path / "nope.npz")
    with pytest.raises(WeightsError, match="nope.npz is missing.*ado-gym train-models"):
        BicycleResidual.load(path)


def test_corrupt_file_is_a_clear_error(tmp_path):
    path = tmp_path / "bad.npz"
    path.write_bytes(b"PK\x03\x04 this is not a zip")
    with pytest.raises(WeightsError, match="bad.npz is corrupt.*ado-gym train-models"):
        read_weights(str(path))


def test_wrong_shape_is_a_clear_error(tmp_path):
    path = str(tmp_path / "m2.npz")
    small = BicycleResidual(hidden=16)
    save_weights(path, small.mlp, {"model": "M2", "hidden": 32})  # header lies about the size
    with pytest.raises(
        WeightsError, match="m2.npz does not fit.*wrong shape.*ado-gym train-models"
    ):
        BicycleResidual.load(path)
    save_weights(path, small.mlp, {"model": "M2"})
    with pytest.raises(WeightsError, match="header"):
        BicycleResidual.load(path)


def test_m3_truncated_or_foreign_file_is_a_clear_error(tmp_path):
    truncated = tmp_path / "m3.npz"
    data = open(M3_WEIGHTS, "rb").read()
    truncated.write_bytes(data[: len(data) // 2])  # an interrupted copy
    with pytest.raises(WeightsError, match="m3.npz is corrupt.*ado-gym train-models"):
        TerrainNet.load(str(truncated))
    # M2's file where M3's should be: named, with the fix
    with pytest.raises(WeightsError, match="m2_residual.npz.*ado-gym train-models"):
        TerrainNet.load(M2_WEIGHTS)
