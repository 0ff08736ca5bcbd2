"""``env.snapshot()`` / ``env.restore(snap)``, deep copies and the env's misuse errors.

One env on the small flat course, with the lite planner, serves the module (a reset is
the expensive part).
"""

import copy
import pickle

import gymnasium as gym
import numpy as np
import pytest

import ado_gym  # noqa: F401 - registers the ids
from ado_gym.errors import AdoGymError, ConfigError

#: The small flat course with the lite planner: the API under test is the same, at a
#: fraction of the fast preset's cost.
SMALL_ENV = {"course": "flat", "planner": "lite"}
#: A recorded line of actions: three decisions before the snapshot, five after.
BEFORE = (2, 1, 2)
AFTER = (0, 2, 1, 1, 2)
#: Bound on a fast restore's deviation from the recorded continuation over the five
#: decisions after the snapshot (1.0 s), m of position: a fast restore drifts by about a
#: millimetre over 1-2 s (docs/env.md, "Snapshots and restore").
FAST_DEVIATION_M = 0.01


@pytest.fixture(scope="module")
def env():
    env = gym.make("ADOOffroadFast-v0", **SMALL_ENV).unwrapped
    yield env
    env.close()


def _drive(env, actions):
    """Per decision: (observation, reward, the (d, 12) cycle states)."""
    out = []
    for a in actions:
        obs, reward, _, _, info = env.step(a)
        out.append((obs, reward, info["cycle_states"]))
    return out


def _assert_same_line(a, b):
    """Two ``_drive`` results are equal: rewards, cycle states and observations."""
    for (oa, ra, sa), (ob, rb, sb) in zip(a, b, strict=True):
        assert ra == rb
        np.testing.assert_array_equal(sa, sb)
        for key in oa:
            np.testing.assert_array_equal(oa[key], ob[key])


def _max_deviation_m(a, b) -> float:
    return max(
        float(np.abs(sa[2][:, :2] - sb[2][:, :2]).max()) for sa, sb in zip(a, b, strict=True)
    )


@pytest.fixture(scope="module")
def recorded(env):
    """The snapshot after BEFORE and the recorded continuation of AFTER from it."""
    env.reset(seed=5)
    _drive(env, BEFORE)
    snap = env.snapshot()
    return snap, _drive(env, AFTER)


def test_exact_restore_replays_the_recorded_trajectory_bit_for_bit(env, recorded):
    snap, line = recorded
    env.restore(snap)
    assert env._loop.world.time == snap.time_s
    _assert_same_line(line, _drive(env, AFTER))


def test_fast_restore_is_deterministic_and_close_to_the_recorded_line(env, recorded):
    snap, line = recorded
    env.restore(snap)  # exact first: a fast restore needs the snapshot's episode
    env.restore(snap, exact=False)
    first = _drive(env, AFTER)
    env.restore(snap, exact=False)
    _assert_same_line(first, _drive(env, AFTER))
    deviation = _max_deviation_m(line, first)
    assert 0 < deviation < FAST_DEVIATION_M  # not the saved world's continuation, but close
    # a line restored fast cannot be re-simulated, so it is refused an exact restore
    with pytest.raises(AdoGymError, match="exact=False"):
        env.restore(env.snapshot())
    with pytest.raises(AdoGymError, match="exact=False"):
        copy.deepcopy(env)


def test_restore_refuses_foreign_and_stale_snapshots(env, recorded):
    snap, _ = recorded
    with pytest.raises(AdoGymError, match="snapshot taken by this env"):
        env.restore("not a snapshot")
    env.reset(seed=6)
    with pytest.raises(AdoGymError, match="episode"):
        env.restore(snap, exact=False)  # its Bullet state is of an episode that is gone
    env.restore(snap)  # re-simulation needs no Bullet state
    assert env._loop.world.time == snap.time_s


def test_a_deep_copy_has_its_own_simulation(env):
    env.reset(seed=8)
    _drive(env, BEFORE)
    other = copy.deepcopy(env)
    try:
        assert other._loop.world.client is not env._loop.world.client
        np.testing.assert_array_equal(other._loop.world.state(), env._loop.world.state())
        mine, theirs = _drive(env, AFTER[:2]), _drive(other, AFTER[:2])
        for (oa, _, sa), (ob, _, sb) in zip(mine, theirs, strict=True):
            np.testing.assert_array_equal(sa, sb)
            np.testing.assert_array_equal(oa["competence"], ob["competence"])
    finally:
        other.close()
    env.step(0)  # closing the copy leaves the original running


def test_misuse_raises_the_packages_error(env):
    with pytest.raises(AdoGymError, match="cannot be pickled"):
        pickle.dumps(env)
    for bad in (5, "", ["hazards-train"]):
        with pytest.raises(ConfigError, match="competence_prior"):
            env.reset(seed=0, options={"competence_prior": bad})
    fresh = gym.make("ADOOffroadFast-v0", **SMALL_ENV).unwrapped
    with pytest.raises(AdoGymError, match="reset"):
        fresh.snapshot()
    with pytest.raises(AdoGymError, match="reset"):
        fresh.step(0)
    fresh.close()
    for call in (lambda: fresh.step(0), lambda: fresh.reset(seed=0), fresh.snapshot):
        with pytest.raises(AdoGymError, match="closed"):
            call()
