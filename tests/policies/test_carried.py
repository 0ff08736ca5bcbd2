"""CarriedSelector: bandit statistics that survive reset, saved and loaded bit for bit."""

import numpy as np
import pytest

from ado_gym.errors import AdoGymError, ArtifactError, ConfigError
from ado_gym.policies.bandits import UCB1Selector
from ado_gym.policies.base import make_selector
from ado_gym.policies.carried import CARRIABLE, CarriedSelector

N, K = 3, 5
MEANS = np.array([0.2, 0.8, 0.5])


def obs(rng=None):
    """An observation with every key the carriable bandits read (n = 3, K = 5)."""
    rng = rng or np.random.default_rng(0)
    return {
        "active_model": np.eye(N, dtype=np.float32)[0],
        "terrain_now": rng.dirichlet(np.ones(K)).astype(np.float32),
        "terrain_ahead": rng.dirichlet(np.ones(K)).astype(np.float32),
        "competence": np.concatenate([np.full(N, 0.3), np.full(N, 0.01), [0.1, 0.5, 0.9]]).astype(
            np.float32
        ),
        "competence_map": np.zeros(2 * N * K, np.float32),
    }


def episode(selector, seed, steps=30):
    """One synthetic episode on Gaussian arms; returns the actions taken."""
    rng = np.random.default_rng(100 + seed)
    selector.reset(seed)
    o, info = obs(rng), {"errors": np.full(N, -1.0)}
    actions = []
    for _ in range(steps):
        a = selector.select(o, info)
        nxt, next_info = (
            obs(rng),
            {"errors": np.clip(1 - MEANS + 0.1 * rng.standard_normal(N), 0, None)},
        )
        selector.update(o, a, MEANS[a] + 0.3 * rng.standard_normal(), nxt, next_info)
        o, info = nxt, next_info
        actions.append(a)
    return np.array(actions)


def test_the_statistics_survive_reset_where_the_bare_bandit_forgets():
    carried, bare = CarriedSelector("ucb1"), UCB1Selector()
    episode(carried, 0)
    episode(bare, 0)
    np.testing.assert_array_equal(carried.inner.counts, bare.counts)  # same first episode
    episode(carried, 1)
    episode(bare, 1)
    assert carried.inner.counts.sum() == 60 and bare.counts.sum() == 30
    counts = carried.inner.counts.copy()
    carried.reset(7)
    np.testing.assert_array_equal(carried.inner.counts, counts)
    assert carried.name == "carried-ucb1"


def test_later_resets_reseed_the_inner_rng():
    a, b = CarriedSelector("thompson"), CarriedSelector("thompson")
    for s in (0, 1):
        episode(a, s)
        episode(b, s)
    np.testing.assert_array_equal(episode(a, 5), episode(b, 5))
    assert not np.array_equal(episode(a, 6), episode(b, 8))


@pytest.mark.parametrize("inner", CARRIABLE)
def test_state_round_trips_bit_for_bit_and_plays_on_identically(inner, tmp_path):
    trained = make_selector(f"carried:inner={inner}")
    for s in range(3):
        episode(trained, s)
    path = tmp_path / "state.npz"
    trained.save_state(path)
    loaded = make_selector(f"carried:inner={inner},state={path}")
    before, after = trained.state(), loaded.state()
    assert before.keys() == after.keys()
    assert int(after["n"]) == N and len(after) > 1 or inner == "random"
    for key in before:
        assert before[key].dtype == after[key].dtype, key
        np.testing.assert_array_equal(before[key], after[key], err_msg=key)
    # the first reset of a loaded selector keeps the state, so both play on the same
    np.testing.assert_array_equal(episode(trained, 9), episode(loaded, 9))
    for key, value in trained.state().items():
        np.testing.assert_array_equal(value, loaded.state()[key], err_msg=key)


def test_the_state_names_what_reset_and_allocate_create():
    def keys(spec):
        sel = CarriedSelector(spec)
        episode(sel, 0, steps=3)
        return set(sel.state())

    assert keys("ucb1") == keys("egreedy") == keys("thompson") == {"n", "counts", "sums"}
    assert keys("linucb") == keys("linucb-ahead") == {"n", "A_inv", "b"}
    assert keys("hedge") == {"n", "log_w", "cum_loss"}
    assert keys("random") == {"n"}


def test_an_untrained_state_round_trips(tmp_path):
    fresh = CarriedSelector("linucb")
    fresh.save_state(tmp_path / "s.npz")
    loaded = CarriedSelector("linucb", state=str(tmp_path / "s.npz"))
    assert int(loaded.state()["n"]) == -1 and loaded.inner.A_inv is None
    np.testing.assert_array_equal(episode(fresh, 2), episode(loaded, 2))


def test_learn_0_freezes_the_statistics(tmp_path):
    trained = CarriedSelector("hedge")
    episode(trained, 0)
    trained.save_state(tmp_path / "s.npz")
    frozen = make_selector(f"carried:inner=hedge,state={tmp_path / 's.npz'},learn=0")
    assert not frozen.learn
    frozen_state = frozen.state()
    for s in range(2):
        episode(frozen, s)
    for key, value in frozen.state().items():
        np.testing.assert_array_equal(value, frozen_state[key], err_msg=key)
    episode(trained, 1)  # learning still moves the same state
    assert not np.array_equal(trained.state()["log_w"], frozen_state["log_w"])


def test_a_state_of_another_bandit_or_parameters_is_refused(tmp_path):
    path = tmp_path / "ucb1.npz"
    sel = CarriedSelector("ucb1")
    episode(sel, 0)
    sel.save_state(path)
    with pytest.raises(ArtifactError, match="saved for inner 'ucb1'.*wraps 'thompson'"):
        CarriedSelector("thompson", state=str(path))
    with pytest.raises(ArtifactError, match="wraps 'ucb1:c=2'"):
        CarriedSelector("ucb1:c=2", state=str(path))
    with pytest.raises(ArtifactError, match="n is 3, expected 4"):
        CarriedSelector("ucb1:n=4", state=str(path))
    assert CarriedSelector("ucb1:c=1.0", state=str(path)).inner.counts.sum() == 30


def _rewrite(src, dest, **changes):
    arrays = dict(np.load(src))
    arrays.update(changes)
    arrays = {k: v for k, v in arrays.items() if v is not None}
    np.savez(dest, **arrays)
    return str(dest)


def test_bad_state_files_are_refused_in_one_line(tmp_path):
    good = tmp_path / "good.npz"
    sel = CarriedSelector("linucb")
    episode(sel, 0)
    sel.save_state(good)
    (tmp_path / "junk.npz").write_bytes(b"not a zip file")
    cases = {
        str(tmp_path / "missing.npz"): "is missing",
        str(tmp_path / "junk.npz"): "corrupt",
        _rewrite(good, tmp_path / "b.npz", b=np.zeros((3, 4))): r"disagree on their width",
        _rewrite(good, tmp_path / "c.npz", A_inv=np.zeros((2, 6, 6))): "expected n = 3 rows",
        _rewrite(good, tmp_path / "d.npz", counts=np.zeros(3)): "holds counts",
        _rewrite(good, tmp_path / "e.npz", __header__=np.asarray("{}")): "not of format 1",
        _rewrite(good, tmp_path / "f.npz", n=np.asarray(0)): "n is 0",
        _rewrite(good, tmp_path / "g.npz", b=np.full((3, 6), np.nan)): "NaN",
    }
    for path, message in cases.items():
        with pytest.raises(ArtifactError, match=message) as exc:
            CarriedSelector("linucb", state=path)
        assert "\n" not in str(exc.value)
    ucb = tmp_path / "ucb.npz"
    u = CarriedSelector("ucb1")
    episode(u, 0)
    u.save_state(ucb)
    with pytest.raises(ArtifactError, match=r"counts has shape \(4,\), expected \(3,\)"):
        CarriedSelector("ucb1", state=_rewrite(ucb, tmp_path / "h.npz", counts=np.zeros(4, int)))
    with pytest.raises(ArtifactError, match="lacks sums"):
        CarriedSelector("ucb1", state=_rewrite(ucb, tmp_path / "i.npz", sums=None))


def test_a_refused_load_leaves_the_selector_as_it_was(tmp_path):
    sel = CarriedSelector("ucb1")
    episode(sel, 0)
    counts = sel.inner.counts.copy()
    other = CarriedSelector("ucb1")
    other.save_state(tmp_path / "s.npz")
    _rewrite(tmp_path / "s.npz", tmp_path / "bad.npz", n=np.asarray(3), counts=np.zeros(2, int))
    with pytest.raises(ArtifactError):
        sel.load_state(tmp_path / "bad.npz")
    np.testing.assert_array_equal(sel.inner.counts, counts)


@pytest.mark.parametrize(
    "spec, message",
    [
        ("carried:inner=oracle", "inner must be one of random, egreedy"),
        ("carried:inner=carried", "inner must be one of"),
        ("carried:inner=0", "inner must be one of"),
        ("carried:learn=2", "learn must be an int >= 0 and <= 1"),
        ("carried:state=3", "state must be a file path"),
        ("carried:name=1", "name must be a string"),
    ],
)
def test_bad_parameters_are_config_errors(spec, message):
    with pytest.raises(ConfigError, match=message):
        make_selector(spec)


def test_name_passes_through_and_spec_parameters_reach_the_inner():
    sel = CarriedSelector("ucb1:c=2", name="mine")
    assert sel.name == "mine" and sel.inner.c == 2.0
    assert make_selector("carried:inner=thompson").name == "carried-thompson"
    one = make_selector("carried:inner=ucb1:c=3,learn=0")
    assert one.inner.c == 3.0 and not one.learn
    two = CarriedSelector("thompson:prior_var=2,noise_var=3")
    assert (two.inner.prior_var, two.inner.noise_var) == (2.0, 3.0)
    assert isinstance(make_selector("carried"), CarriedSelector)
    assert issubclass(ConfigError, AdoGymError)


def test_a_batch_run_tells_state_files_apart(tmp_path):
    from ado_gym.eval.batch import selector_identity

    sel = CarriedSelector("ucb1")
    assert sel.path is None and selector_identity(sel) == "carried-ucb1"
    sel.save_state(tmp_path / "a.npz")
    episode(sel, 0)
    sel.save_state(tmp_path / "b.npz")
    a = selector_identity(CarriedSelector("ucb1", state=str(tmp_path / "a.npz")))
    b = selector_identity(CarriedSelector("ucb1", state=str(tmp_path / "b.npz")))
    assert a.startswith("carried-ucb1 sha256:") and a != b
