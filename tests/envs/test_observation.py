"""The observation layout shared by the env, the selectors and the tests."""

import numpy as np
import pytest

from ado_gym.envs.observation import (
    OBS_CLIP,
    VEHICLE_FIELDS,
    VEHICLE_HIGH,
    VEHICLE_LOW,
    observation_space,
    pack_competence,
    unpack_competence,
    vehicle_vector,
)


def test_pack_and_unpack_competence_round_trip_and_clip():
    rng = np.random.default_rng(0)
    n, k = 3, 5
    E, V, C = rng.uniform(0, 1, (3, n))
    E_k, V_k = rng.uniform(0, 1, (2, n, k))
    E[0] = 20.0  # beyond the bound: clipped
    obs = pack_competence(E, V, C, E_k, V_k)
    assert obs["competence"].dtype == np.float32 and obs["competence"].shape == (3 * n,)
    space = observation_space(n, k)
    assert space["competence"].contains(obs["competence"])
    assert space["competence_map"].contains(obs["competence_map"])
    back = unpack_competence(obs)
    assert back[0][0] == OBS_CLIP
    for got, want in zip(back[1:], (V, C, E_k, V_k), strict=True):
        np.testing.assert_allclose(got, want, rtol=1e-6)


def test_vehicle_vector_by_name_in_layout_order_and_bounded():
    fields = dict(zip(VEHICLE_FIELDS, range(len(VEHICLE_FIELDS)), strict=True))
    v = vehicle_vector(**{**fields, "speed_mps": 99.0})
    assert v.dtype == np.float32 and v[0] == VEHICLE_HIGH[0]
    assert np.all(v >= VEHICLE_LOW) and np.all(v <= VEHICLE_HIGH)
    with pytest.raises(ValueError, match="missing \\['throttle_max'\\]"):
        vehicle_vector(**{f: 0.0 for f in VEHICLE_FIELDS[:-1]})


def test_the_env_uses_this_layout():
    import gymnasium as gym

    import ado_gym  # noqa: F401

    env = gym.make("ADOOffroadFast-v0")
    try:
        assert env.observation_space == observation_space(3, env.unwrapped.k)
    finally:
        env.close()
