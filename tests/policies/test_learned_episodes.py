"""The learned selectors on the real env's observations: carried linucb-ahead over two
episodes, and the supervised selector driving from a file of the env's sizes."""

import numpy as np
import pytest

from ado_gym.eval.runner import run_episode
from ado_gym.policies.base import make_selector
from ado_gym.policies.supervised import SupervisedSelector, feature_names, save_supervised

K = 5  # terrain clusters of the fast env


@pytest.fixture(scope="module")
def fast_env():
    import gymnasium as gym

    import ado_gym  # noqa: F401 - registers the envs

    env = gym.make("ADOOffroadFast-v0", max_seconds=1.0, course="flat")
    env.reset(seed=0)  # the first reset builds the world: pay it here, once
    yield env
    env.close()


def test_carried_linucb_ahead_learns_across_real_episodes(fast_env):
    sel = make_selector("carried:inner=linucb-ahead")
    run_episode(fast_env, sel, seed=0, max_steps=2)
    after_one = sel.state()
    assert after_one["A_inv"].shape == (3, 2 * K + 1, 2 * K + 1)  # ahead, now, a bias
    run_episode(fast_env, sel, seed=1, max_steps=2)
    # every update shrinks the trace of the played arm's A_inv: the state carried on
    trace = np.trace(sel.inner.A_inv, axis1=1, axis2=2).sum()
    assert trace < np.trace(after_one["A_inv"], axis1=1, axis2=2).sum()


def test_supervised_drives_on_the_real_observation(fast_env, tmp_path):
    coef = np.zeros((3, 2 * K + 1))
    coef[0, -1] = 50.0  # M1 strands as soon as the robot moves; M2 never
    params = {
        "coef": coef,
        "intercept": np.array([-1.0, -np.inf, -np.inf]),
        "features": np.asarray(feature_names(K)),
        "models": np.array(["M1", "M2", "M3"]),
        "positives": np.array([5, 0, 0]),
        "negatives": np.array([5, 10, 10]),
        "episodes": np.array([1, 1, 1]),
    }
    save_supervised(tmp_path / "sup.npz", params)
    record = run_episode(
        fast_env, SupervisedSelector(str(tmp_path / "sup.npz")), seed=3, max_steps=3
    )
    # at rest P(M1) = sigmoid(-1) = 0.27 > 0.2: M2 first; M1 stays unsafe once moving
    np.testing.assert_array_equal(record.actions, [1, 1, 1])
