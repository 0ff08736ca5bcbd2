"""Same seed, same episode, on every registered id."""

import numpy as np
import pytest

from ado_gym import ENV_IDS
from tests.envs.checked_envs import checked


def _rollout(env_id, seed, steps=20):
    # the joint ids with two small budgets: their default ones plan up to K = 2000, H = 30,
    # which costs most of the test's time and none of what determinism depends on
    small = {"budgets": [[64, 10], [128, 15]]} if "Joint" in env_id else {}
    env = checked(env_id, **small)
    out = []
    try:
        obs, info = env.reset(seed=seed)
        out.append((obs, 0.0, info))
        rng = np.random.default_rng(0)
        for _ in range(steps):
            obs, reward, term, trunc, info = env.step(int(rng.integers(3)))
            out.append((obs, reward, info))
            if term or trunc:
                break
    finally:
        env.close()
    return out


def _assert_same(a, b):
    assert len(a) == len(b)
    for (oa, ra, ia), (ob, rb, ib) in zip(a, b, strict=True):
        for k in oa:
            np.testing.assert_array_equal(oa[k], ob[k])
        assert ra == rb
        np.testing.assert_array_equal(ia["errors"], ib["errors"])
        assert ia["reward_terms"] == ib["reward_terms"]


@pytest.mark.parametrize("env_id", ENV_IDS)
def test_same_seed_same_episode(env_id):
    _assert_same(_rollout(env_id, 7), _rollout(env_id, 7))
