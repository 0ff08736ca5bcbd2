"""linucb-ahead: LinUCB whose context is [terrain_ahead, terrain_now, 1]."""

import numpy as np
import pytest

from ado_gym.errors import ConfigError
from ado_gym.policies.bandits import LinUCBAheadSelector, LinUCBSelector
from ado_gym.policies.base import make_selector

K = 3


def obs(ahead, now=(1.0, 0.0, 0.0)):
    return {
        "active_model": np.eye(2, dtype=np.float32)[0],
        "terrain_ahead": np.asarray(ahead, np.float32),
        "terrain_now": np.asarray(now, np.float32),
    }


def test_the_context_is_ahead_now_and_a_bias():
    x = LinUCBAheadSelector.context(obs([0.2, 0.3, 0.5], [0.6, 0.4, 0.0]))
    np.testing.assert_allclose(x, [0.2, 0.3, 0.5, 0.6, 0.4, 0.0, 1.0], rtol=1e-6)
    sel = make_selector("linucb-ahead:alpha=0.5")
    assert isinstance(sel, LinUCBAheadSelector) and sel.name == "linucb-ahead"
    assert sel.alpha == 0.5


def train(selector, steps=200, seed=0):
    """Same terrain under the robot throughout; model 1 pays off only when cluster 2 lies
    ahead, model 0 otherwise."""
    rng = np.random.default_rng(seed)
    selector.reset(seed)
    for _ in range(steps):
        hazard = rng.random() < 0.5
        o = obs([0.0, 0.0, 1.0] if hazard else [1.0, 0.0, 0.0])
        a = selector.select(o, {})
        reward = float(a == (1 if hazard else 0)) + 0.05 * rng.standard_normal()
        selector.update(o, a, reward, o, {})
    return selector


def test_it_tells_the_terrain_ahead_apart_where_linucb_cannot():
    ahead, plain = train(LinUCBAheadSelector(alpha=0.1)), train(LinUCBSelector(alpha=0.1))
    hazard, clear = obs([0.0, 0.0, 1.0]), obs([1.0, 0.0, 0.0])
    assert ahead.A_inv.shape == (2, 2 * K + 1, 2 * K + 1)
    assert plain.A_inv.shape == (2, K + 1, K + 1)
    assert ahead.select(hazard, {}) == 1 and ahead.select(clear, {}) == 0
    # LinUCB sees the same context in both: the same upper bounds, whatever lies ahead
    np.testing.assert_array_equal(plain.ucb(hazard), plain.ucb(clear))
    assert not np.allclose(ahead.ucb(hazard), ahead.ucb(clear))


def test_an_observation_without_the_terrain_ahead_is_refused():
    sel = LinUCBAheadSelector()
    with pytest.raises(ConfigError, match="the observation has no 'terrain_ahead'"):
        sel.select({k: v for k, v in obs([1, 0, 0]).items() if k != "terrain_ahead"}, {})
