"""The log-replay env on the shipped dataset: exact against the logs and against
``CompetenceMap``, both env checkers, determinism, bad datasets."""

import dataclasses
import json
import os
import shutil
import warnings

import gymnasium as gym
import minari
import numpy as np
import pytest

import ado_gym
from ado_gym.envs.config import RewardConfig
from ado_gym.envs.dataset_reader import DEFAULT_DATASET, SHIPPED_ROOT, resolve_dataset
from ado_gym.envs.observation import pack_competence
from ado_gym.errors import AdoGymError, ArtifactError, ConfigError
from ado_gym.orchestration.competence import CompetenceMap
from ado_gym.orchestration.schedule import due_models

REPLAY = ado_gym.REPLAY_ENV_IDS[0]
OBS_KEYS = ("competence", "competence_map", "terrain_now", "terrain_ahead", "vehicle")


@pytest.fixture(scope="module")
def shipped():
    return minari.MinariDataset(resolve_dataset(None))


def test_make_with_no_arguments_passes_both_env_checkers():
    from gymnasium.utils.env_checker import check_env
    from stable_baselines3.common.env_checker import check_env as sb3_check_env

    env = gym.make(REPLAY)
    assert env.unwrapped.data.dataset_id == DEFAULT_DATASET
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # a checker's warning fails the test too
        check_env(env.unwrapped, skip_render_check=True)
        sb3_check_env(env.unwrapped)


def test_logged_actions_reproduce_the_online_observations_rewards_and_ends(shipped):
    """Replaying what the recorded selector chose gives back, bit for bit, what the online
    env returned: the recomputed competence map is the online one."""
    env = gym.make(REPLAY)
    assert shipped.total_episodes >= 2
    for i, ep in enumerate(shipped.iterate_episodes()):
        obs, _ = env.reset(options={"episode": i})
        for key in OBS_KEYS:
            np.testing.assert_array_equal(obs[key], ep.observations[key][0])
        for t, a in enumerate(ep.actions):
            obs, reward, terminated, truncated, info = env.step(int(a))
            for key in (*OBS_KEYS, "active_model"):
                np.testing.assert_array_equal(obs[key], ep.observations[key][t + 1], err_msg=key)
            assert reward == ep.rewards[t]
            np.testing.assert_array_equal(info["errors"], ep.infos["errors"][t + 1])
            assert reward == pytest.approx(sum(info["reward_terms"].values()))
        assert (terminated, truncated) == (ep.terminations[-1], ep.truncations[-1])
        assert info["episode_metrics"]["decisions"] == len(ep.actions)


def _reference_competence(data, ep, actions):
    """The competence observations after each step, by ``CompetenceMap`` itself fed the
    dataset's per-cycle counterfactual errors on the online schedule."""
    b = data.block
    period = b["control_period_s"]
    cm = CompetenceMap(data.model_names, data.k, b["eta"])
    for i, ms in enumerate(b["model_latency_ms"]):
        cm.update_cost(i, ms / 1000 / period)
    cycle, out = 0, []
    for t, a in enumerate(actions):
        for j in range(int(ep.infos["cycles"][t + 1])):
            cm.update_cost(a, b["model_latency_ms"][a] / 1000 / period)
            p = ep.infos["window_terrain"][t + 1, j]
            if p.sum() > 0:  # the cycle ends a full window
                for i in due_models(a, cycle, data.n, b["inactive_every"]):
                    cm.update_error(i, ep.infos["counterfactual_errors"][t + 1, j, i], p)
            cycle += 1
        out.append(pack_competence(cm.E, cm.V, cm.C, *cm.estimates()))
    return out


def test_other_choices_recompute_the_competence_as_the_online_map_would(shipped):
    env = gym.make(REPLAY)
    data = env.unwrapped.data
    rng = np.random.default_rng(0)
    for i in (0, shipped.total_episodes - 1):
        ep = shipped[i]
        for actions in (rng.integers(data.n, size=len(ep.actions)), [2] * len(ep.actions)):
            env.reset(options={"episode": i})
            ref = _reference_competence(data, ep, [int(a) for a in actions])
            for t, a in enumerate(actions):
                obs = env.step(int(a))[0]
                for key in ("competence", "competence_map"):
                    np.testing.assert_allclose(obs[key], ref[t][key], rtol=1e-5, atol=1e-6)
            # a choice unlike the logged one changes what the agent sees
            assert not np.array_equal(obs["competence_map"], ep.observations["competence_map"][-1])


def test_same_seed_same_episode_and_seeds_cover_the_dataset():
    env = gym.make(REPLAY)
    first = [env.reset(seed=s)[1]["dataset_episode"] for s in range(40)]
    again = [env.reset(seed=s)[1]["dataset_episode"] for s in range(40)]
    assert first == again
    assert len(set(first)) == env.unwrapped.data.episodes  # 40 draws hit all 10
    a = [env.reset(seed=3)[0]] + [env.step(1)[0] for _ in range(5)]
    b = [env.reset(seed=3)[0]] + [env.step(1)[0] for _ in range(5)]
    for x, y in zip(a, b, strict=True):
        for key in x:
            np.testing.assert_array_equal(x[key], y[key])


def test_reward_weights_and_terms():
    env = gym.make(REPLAY, reward={"compute": 1.0, "error": 0.0})
    assert env.unwrapped.reward_config == RewardConfig(compute=1.0, error=0.0)
    env.reset(seed=0)
    _, reward, _, _, info = env.step(2)
    terms = info["reward_terms"]
    assert set(terms) == {f.name for f in dataclasses.fields(RewardConfig)}
    assert terms["error"] == 0.0 and terms["compute"] < 0
    assert reward == pytest.approx(sum(terms.values()))
    with pytest.raises(ConfigError, match="reward"):
        gym.make(REPLAY, reward={"speed": 1.0})


def test_bad_actions_and_reset_options():
    env = gym.make(REPLAY).unwrapped
    env.reset(seed=0)
    for bad in (3, -1, 1.5, "m1", np.array([0, 1])):
        with pytest.raises(AdoGymError, match="action"):
            env.step(bad)
    env.step(np.int64(1))
    env.step(np.array([2]))
    with pytest.raises(ConfigError, match="episode"):
        env.reset(options={"episode": 10_000})
    with pytest.raises(ConfigError, match="unknown reset option"):
        env.reset(options={"course": "x"})


def _copy_shipped(tmp_path) -> str:
    dest = tmp_path / "ds"
    shutil.copytree(os.path.join(SHIPPED_ROOT, DEFAULT_DATASET), dest)
    return str(dest)


@pytest.mark.parametrize("damage", ["truncated", "metadata", "foreign", "format", "missing_key"])
def test_corrupt_datasets_raise_one_clear_line(tmp_path, damage):
    path = _copy_shipped(tmp_path)
    h5 = os.path.join(path, "data", "main_data.hdf5")
    meta_path = os.path.join(path, "data", "metadata.json")
    with open(meta_path) as fh:
        meta = json.load(fh)
    if damage == "truncated":
        with open(h5, "r+b") as fh:
            fh.truncate(os.path.getsize(h5) // 3)
    elif damage == "metadata":
        with open(meta_path, "w") as fh:
            fh.write("{not json")
    elif damage == "foreign":  # a Minari dataset of something else
        del meta["ado_gym"]
    elif damage == "format":
        meta["ado_gym"]["format"] = 99
    elif damage == "missing_key":
        del meta["ado_gym"]["eta"]
    if damage in ("foreign", "format", "missing_key"):
        with open(meta_path, "w") as fh:
            json.dump(meta, fh)
    with pytest.raises(ArtifactError) as exc:
        gym.make(REPLAY, dataset=path)
    message = str(exc.value)
    assert "\n" not in message and path in message
    assert "rebuild" in message or "ado-gym dataset" in message


#: A dataset's ado-gym block damaged key by key: (key, value, words of the message).
BAD_BLOCKS = [
    ("n_clusters", float("inf"), "n_clusters must be an int >= 1 and <= 1024, got inf"),
    ("n_clusters", 10**9, "n_clusters must be an int >= 1 and <= 1024, got 1000000000"),
    ("n_clusters", "5", "n_clusters must be an int"),
    ("decision_every", 0, "decision_every must be an int >= 1"),
    ("control_period_s", float("nan"), "control_period_s must be a finite number > 0"),
    ("eta", 2.0, "eta must be a finite number > 0 and <= 1"),
    ("model_names", {"M1": 1}, "model_names must be a list"),
    ("model_names", [], "model_names must be 1 to 127 names"),
    ("model_latency_ms", [1.0], "model_latency_ms has 1 values for 3 models"),
    ("charged_replay_ms", [0.5, 1e300, 1.0], "charged_replay_ms[1] must be a finite number"),
    ("reward", {"speed": 1.0}, "reward: unknown RewardConfig key"),
]


@pytest.mark.parametrize(
    ("key", "value", "words"), BAD_BLOCKS, ids=[f"{k}={v!r}" for k, v, _ in BAD_BLOCKS]
)
def test_a_bad_number_or_type_in_the_ado_gym_block_is_one_clear_line(tmp_path, key, value, words):
    path = _copy_shipped(tmp_path)
    meta_path = os.path.join(path, "data", "metadata.json")
    with open(meta_path) as fh:
        meta = json.load(fh)
    meta["ado_gym"][key] = value
    with open(meta_path, "w") as fh:
        json.dump(meta, fh)  # allow_nan: Infinity and NaN are what a crafted file holds
    with pytest.raises(ArtifactError) as exc:
        gym.make(REPLAY, dataset=path)
    message = str(exc.value)
    assert "\n" not in message and path in message and "rebuild it with" in message
    assert words in message


def test_metadata_nested_deep_or_not_a_regular_file_is_refused_unparsed(tmp_path):
    path = _copy_shipped(tmp_path)
    meta_path = os.path.join(path, "data", "metadata.json")
    with open(meta_path, "w") as fh:
        fh.write("[" * 100_000 + "]" * 100_000)  # the stdlib parser's recursion limit
    with pytest.raises(ArtifactError, match="nested deeper than 32 levels"):
        gym.make(REPLAY, dataset=path)
    os.remove(meta_path)
    os.mkfifo(meta_path)  # opening it for reading would block until a writer comes
    with pytest.raises(ArtifactError, match="is a FIFO, not a regular file"):
        gym.make(REPLAY, dataset=path)


def test_bad_dataset_paths(tmp_path):
    with pytest.raises(ArtifactError, match="not found"):
        gym.make(REPLAY, dataset=str(tmp_path / "nope"))
    a_file = tmp_path / "x.hdf5"
    a_file.write_bytes(b"")
    with pytest.raises(ArtifactError, match="is a file"):
        gym.make(REPLAY, dataset=str(a_file))
    with pytest.raises(ConfigError, match="dataset"):
        gym.make(REPLAY, dataset="")


def test_a_dataset_by_id_under_minari_datasets_path(tmp_path, monkeypatch):
    root = tmp_path / "root"
    shutil.copytree(SHIPPED_ROOT, root)
    monkeypatch.setenv("MINARI_DATASETS_PATH", str(root))
    env = gym.make(REPLAY, dataset=DEFAULT_DATASET)
    assert env.unwrapped.data.path.startswith(str(root))


def test_counterfactuals_change_nothing_but_the_infos():
    """``counterfactuals=True`` (what the batch runs record) replays the other models for
    the logs only: the same episode, and every model's error on every window."""
    online = next(e for e in ado_gym.ENV_IDS if "Fast" in e)
    runs = []
    for cf in (False, True):
        env = gym.make(online, max_seconds=3.0, counterfactuals=cf)
        env.reset(seed=5)
        runs.append([env.step(t % 3) for t in range(9)])  # windows from about 1.5 s
        env.close()
    seen = 0
    for (o0, r0, _, _, i0), (o1, r1, _, _, i1) in zip(*runs, strict=True):
        assert r0 == r1
        for key in o0:
            np.testing.assert_array_equal(o0[key], o1[key])
        windows = i1["cycle_p_start"].sum(axis=1) > 0
        seen += windows.sum()
        np.testing.assert_array_equal(i0["cycle_replayed"], i1["cycle_replayed"])
        assert (i1["cycle_errors"][windows] >= 0).all()
        # without: only the scheduled models have an error
        np.testing.assert_array_equal(i0["cycle_errors"] >= 0, i0["cycle_replayed"])
        np.testing.assert_array_equal(
            i1["cycle_errors"][i0["cycle_replayed"]], i0["cycle_errors"][i0["cycle_replayed"]]
        )
    assert seen > 0
