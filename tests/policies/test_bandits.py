"""Bandit and simple selectors on synthetic problems, plus one real-env episode each."""

import numpy as np
import pytest

from ado_gym.envs.ado_offroad import UNSCORED
from ado_gym.policies.bandits import (
    EpsilonGreedySelector,
    HedgeSelector,
    LinUCBSelector,
    ThompsonSelector,
    UCB1Selector,
    WindowOracleSelector,
)
from ado_gym.policies.base import make_selector

N, K = 3, 5
NEW_SELECTORS = ("random", "egreedy", "ucb1", "thompson", "linucb", "hedge", "oracle")


def fake_obs(terrain=None, cost=(0.1, 0.5, 0.9), active=0):
    """An observation with the env's keys and shapes (n = 3, K = 5)."""
    terrain = np.full(K, 1.0 / K) if terrain is None else terrain
    return {
        "active_model": np.eye(N, dtype=np.float32)[active],
        "terrain_now": np.asarray(terrain, np.float32),
        "competence": np.concatenate([np.full(N, 0.3), np.full(N, 0.01), cost]).astype(np.float32),
        "competence_map": np.zeros(2 * N * K, np.float32),
    }


def play(selector, means, steps, seed, noise=0.5):
    """Run ``selector`` on Gaussian arms; returns the actions taken.

    ``info["errors"]`` (for hedge and the oracle) is a noisy 1 - mean of every arm.
    """
    rng = np.random.default_rng(1000 + seed)
    selector.reset(seed)
    obs, info = fake_obs(), {"errors": np.full(N, UNSCORED)}
    actions = np.empty(steps, dtype=np.int64)
    for t in range(steps):
        a = selector.select(obs, info)
        next_info = {"errors": np.clip(1 - means + 0.1 * rng.standard_normal(N), 0, None)}
        selector.update(obs, a, means[a] + noise * rng.standard_normal(), obs, next_info)
        info = next_info
        actions[t] = a
    return actions


@pytest.mark.parametrize(
    "make",
    [
        lambda: EpsilonGreedySelector(0.1),
        lambda: UCB1Selector(1.0),
        lambda: ThompsonSelector(1.0, 0.25),
    ],
)
def test_bandits_estimate_the_means_and_pull_the_best_arm_most(make):
    means = np.array([0.2, 0.8, 0.5])
    selector = make()
    actions = play(selector, means, 3000, seed=0)
    counts = np.bincount(actions, minlength=N)
    assert counts.argmax() == 1 and counts[1] > 0.8 * len(actions)
    # each estimate within a few standard errors of the truth (the bandit decides how
    # often it samples the bad arms, so the tolerance follows its counts)
    tol = 4 * 0.5 / np.sqrt(counts) + 0.02
    assert np.all(np.abs(selector.means - means) < tol), (selector.means, counts)


def test_ucb1_regret_grows_sublinearly():
    means = np.array([0.3, 0.5, 0.7])
    gaps = means.max() - means
    ratios = []
    for seed in range(4):
        regret = np.cumsum(gaps[play(UCB1Selector(1.0), means, 8000, seed, noise=0.3)])
        ratios.append(regret[-1] / regret[999])
    assert np.mean(ratios) < 4.0, ratios


def test_linucb_learns_the_best_arm_per_terrain():
    # best arm differs by terrain cluster: 0, 1, 2, 0, 1
    means = np.array(
        [[1.0, 0.2, 0.4, 0.9, 0.1], [0.3, 1.0, 0.2, 0.4, 0.8], [0.1, 0.5, 1.0, 0.3, 0.2]]
    )
    selector = LinUCBSelector(alpha=0.5)
    selector.reset(0)
    rng = np.random.default_rng(7)
    hits = []
    steps = 3000
    for t in range(steps):
        k = int(rng.integers(K))
        obs = fake_obs(terrain=np.eye(K)[k])
        a = selector.select(obs, {})
        selector.update(obs, a, means[a, k] + 0.3 * rng.standard_normal(), obs, {})
        if t >= 2 * steps // 3:
            hits.append(a == means[:, k].argmax())
    assert np.mean(hits) > 0.9


@pytest.mark.parametrize("greedy", [0, 1])
def test_hedge_converges_to_the_lowest_loss_model(greedy):
    selector = HedgeSelector(eta=0.5, greedy=greedy)
    selector.reset(3)
    rng = np.random.default_rng(3)
    obs = fake_obs(cost=(0.1, 0.5, 0.9))
    # model 1's errors are lowest even after its compute cost; model 2 unscored at first
    true_errors = np.array([0.6, 0.3, 0.5])
    actions = []
    for t in range(400):
        errors = np.clip(true_errors + 0.1 * rng.standard_normal(N), 0, None)
        if t < 20:
            errors[2] = UNSCORED
        info = {"errors": errors}
        actions.append(selector.select(obs, info))
        selector.update(obs, actions[-1], 0.0, obs, info)
    assert selector.weights.argmax() == 1 and selector.weights[1] > 0.99
    assert np.mean(np.array(actions[-100:]) == 1) > 0.95


def test_hedge_ignores_a_step_where_nothing_is_scored():
    selector = HedgeSelector()
    selector.reset(0)
    obs = fake_obs()
    selector.update(obs, 0, 0.0, obs, {"errors": np.full(N, UNSCORED)})
    assert np.allclose(selector.weights, 1 / N)


def test_oracle_picks_the_lowest_recent_error():
    oracle = WindowOracleSelector()
    oracle.reset(0)
    assert oracle.select(fake_obs(active=2), {"errors": np.full(N, UNSCORED)}) == 2
    assert oracle.select(fake_obs(), {"errors": np.array([0.4, UNSCORED, 0.3])}) == 2
    weighted = WindowOracleSelector(compute_weight=1.0)
    assert (
        weighted.select(fake_obs(cost=(0.1, 0.5, 0.9)), {"errors": np.array([0.4, 0.35, 0.3])}) == 0
    )


@pytest.mark.parametrize("name", NEW_SELECTORS)
def test_same_seed_same_actions_and_reset_forgets(name):
    means = np.array([0.2, 0.8, 0.5])
    selector = make_selector(name)
    first = play(selector, means, 200, seed=5)
    again = play(selector, means, 200, seed=5)
    np.testing.assert_array_equal(first, again)
    if name != "oracle":  # the oracle has no randomness of its own
        assert not np.array_equal(first, play(selector, means, 200, seed=6))


def test_n_from_constructor_or_observation():
    assert UCB1Selector(n=3).counts.shape == (3,)
    selector = UCB1Selector()
    selector.reset(0)
    selector.select(fake_obs(), {})
    assert selector.counts.shape == (3,)
    with pytest.raises(ValueError, match="observation has 3 models, selector has 4"):
        UCB1Selector(n=4).select(fake_obs(), {})


def test_make_selector_parameters_and_errors():
    assert make_selector("ucb1:c=2").c == 2.0
    hedge = make_selector("hedge:eta=0.1,greedy=1")
    assert hedge.eta == 0.1 and hedge.greedy
    with pytest.raises(
        ValueError,
        match="valid selectors: .*egreedy.*hedge.*linucb.*oracle.*random.*thompson.*ucb1",
    ):
        make_selector("ucb2")
    with pytest.raises(ValueError, match="no parameter 'alpha'; valid: c"):
        make_selector("ucb1:alpha=1")
    with pytest.raises(ValueError, match="valid: eta, error_weight, compute_weight, greedy"):
        make_selector("hedge:lr=1")
    with pytest.raises(ValueError, match=r"epsilon must be a finite number >= 0 and <= 1, got 1.5"):
        make_selector("egreedy:epsilon=1.5")
    with pytest.raises(ValueError, match=r"noise_var must be a finite number > 0, got 0"):
        make_selector("thompson:noise_var=0")
    with pytest.raises(ValueError, match=r"c must be a finite number >= 0, got 'x'"):
        make_selector("ucb1:c=x")
    with pytest.raises(ValueError, match=r"greedy must be an int >= 0 and <= 1, got 0.5"):
        make_selector("hedge:greedy=0.5")
    with pytest.raises(ValueError, match=r"reg must be a finite number > 0, got -1.0"):
        LinUCBSelector(reg=-1.0)


@pytest.fixture(scope="module")
def fast_env():
    import gymnasium as gym

    import ado_gym  # noqa: F401 - registers the envs

    # 2 s of driving (10 decisions): the first counterfactual scores arrive after about
    # 1.6 s, so hedge and the oracle see a few; longer only costs time
    env = gym.make("ADOOffroadFast-v0", max_seconds=2.0)
    yield env
    env.close()


@pytest.mark.parametrize("name", NEW_SELECTORS)
def test_one_real_episode(fast_env, name):
    from ado_gym.eval.runner import run_episode

    record = run_episode(fast_env, make_selector(name), seed=0)
    assert len(record.actions) >= 1
    assert np.all((record.actions >= 0) & (record.actions < 3))
    assert record.selector == name
    if name == "oracle":  # one window behind: it plays the argmin of the previous step
        for errors, action in zip(record.errors[:-1], record.actions[1:], strict=True):
            if np.any(errors != UNSCORED):
                assert action == np.argmin(np.where(errors == UNSCORED, np.inf, errors))
