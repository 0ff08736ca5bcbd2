"""``ado-gym dataset`` and ``ado-gym ope`` end to end on two short recorded episodes."""

import json
import os
import shutil

import gymnasium as gym
import minari
import numpy as np
import pytest

import ado_gym
from ado_gym.cli import main
from ado_gym.errors import ArtifactError, ConfigError
from ado_gym.eval.compare import compare
from ado_gym.eval.dataset import write_dataset
from ado_gym.eval.logs import CYCLE_KEYS_V2, LOG_FORMAT, read_log
from ado_gym.eval.ope import ope
from ado_gym.eval.sweep.files import log_paths
from ado_gym.io import TMP_PREFIX

#: The fast online variant (no camera), whichever version is registered.
ONLINE = next(e for e in ado_gym.ENV_IDS if "Fast" in e)
REPLAY = ado_gym.REPLAY_ENV_IDS[0]
SELECTORS = ["fixed-m1", "random"]
DATASET_ID = "ado-gym/test/short-v0"


@pytest.fixture(scope="module")
def recorded(tmp_path_factory):
    """Logs of two selectors, one 3 s episode each, and the dataset made of them."""
    out = str(tmp_path_factory.mktemp("rec"))
    kwargs = {"max_seconds": 3.0, "course": "flat"}
    compare(ONLINE, SELECTORS, 1, out, workers=1, env_kwargs=kwargs, progress=False)
    root = os.path.join(out, "datasets")
    assert main(["dataset", os.path.join(out, "logs"), "--out", root, "--id", DATASET_ID]) == 0
    return out, root


def test_batch_logs_are_format_2_with_every_models_counterfactuals(recorded):
    out, _ = recorded
    for path in log_paths([os.path.join(out, "logs")]):
        arrays, _ = read_log(path)
        assert int(arrays["format_version"]) == LOG_FORMAT == 2
        windows = arrays["cycle_p_start"].sum(axis=1) > 0
        assert windows.any() and (arrays["cycle_errors"][windows] >= 0).all()
        assert np.allclose(arrays["cycle_p_start"][windows].sum(axis=1), 1.0, atol=1e-4)
        # the schedule replayed fewer models than the counterfactuals cover
        assert arrays["cycle_replayed"][windows].sum() < arrays["cycle_errors"][windows].size


def test_minari_reads_the_dataset_back(recorded, monkeypatch):
    out, root = recorded
    monkeypatch.setenv("MINARI_DATASETS_PATH", root)
    ds = minari.load_dataset(DATASET_ID)
    assert ds.total_episodes == len(SELECTORS)
    assert ds.spec.env_spec.id == ONLINE
    meta = ds.storage.metadata["ado_gym"]
    assert meta["env_id"] == ONLINE and meta["selectors"] == sorted(SELECTORS)
    assert meta["command"].startswith("ado-gym dataset")
    n = len(meta["model_names"])
    for ep, em in zip(
        ds.iterate_episodes(), ds.storage.get_episode_metadata(range(2)), strict=True
    ):
        T = len(ep.actions)
        assert ep.observations["competence"].shape == (T + 1, 3 * n)
        assert ep.infos["counterfactual_errors"].shape[0] == T + 1
        assert ep.infos["counterfactual_errors"].shape[2] == n
        assert ep.terminations[-1] or ep.truncations[-1]
        assert em["selector"] in SELECTORS
        # the rewards are the online ones: the log's
        arrays, _ = read_log(os.path.join(out, "logs", em["log"]))
        np.testing.assert_array_equal(ep.rewards, arrays["reward"])
    leftovers = [f for f in os.listdir(root) if f.startswith(TMP_PREFIX)]
    assert not leftovers


def test_the_replay_env_reproduces_the_recorded_episodes(recorded):
    _, root = recorded
    path = os.path.join(root, DATASET_ID)
    env = gym.make(REPLAY, dataset=path)
    ds = minari.MinariDataset(os.path.join(path, "data"))
    for i, ep in enumerate(ds.iterate_episodes()):
        env.reset(options={"episode": i})
        rewards = [env.step(int(a))[1] for a in ep.actions]
        np.testing.assert_array_equal(rewards, ep.rewards)


def test_dataset_refuses_bad_input(recorded, tmp_path):
    out, root = recorded
    logs = os.path.join(out, "logs")
    with pytest.raises(ConfigError, match="exists"):
        write_dataset([logs], root, DATASET_ID)
    with pytest.raises(ConfigError, match="namespace/name-vN"):
        write_dataset([logs], str(tmp_path), "no version")
    with pytest.raises(ArtifactError, match="no logs"):
        write_dataset([str(tmp_path)], str(tmp_path / "o"), "ado-gym/test/bad-v0")
    # a format 1 log (no per-cycle counterfactuals)
    arrays, meta = read_log(log_paths([logs])[0])
    v2 = (*CYCLE_KEYS_V2, "format_version", "final_", "start_")
    old = {k: v for k, v in arrays.items() if not k.startswith(v2)}
    bad = tmp_path / "old"
    bad.mkdir()
    np.savez(bad / "seed_000.npz", meta=json.dumps(meta), **old)
    with pytest.raises(ValueError, match="format 2"):
        write_dataset([str(bad)], str(tmp_path / "o"), "ado-gym/test/bad-v0")
    assert not os.path.exists(tmp_path / "o" / "ado-gym")


@pytest.mark.parametrize("n_clusters", [float("inf"), 10**9])
def test_ope_on_a_dataset_with_absurd_n_clusters_exits_2_in_one_line(
    recorded, tmp_path, capsys, n_clusters
):
    out, root = recorded
    dataset = os.path.join(root, DATASET_ID)
    bad = tmp_path / "bad"
    shutil.copytree(dataset, bad)
    meta_path = bad / "data" / "metadata.json"
    meta = json.loads(meta_path.read_text())
    meta["ado_gym"]["n_clusters"] = n_clusters
    meta_path.write_text(json.dumps(meta))
    argv = ["ope", os.path.join(out, "logs"), "--dataset", str(bad), "--out", str(tmp_path / "o")]
    assert main(argv) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "n_clusters must be an int >= 1 and <= 1024" in err
    assert not os.path.exists(tmp_path / "o" / "ope.json")


def test_ope_table_ranks_and_spearman(recorded, capsys):
    out, root = recorded
    dataset = os.path.join(root, DATASET_ID)
    res = ope([os.path.join(out, "logs")], dataset, os.path.join(out, "ope"))
    rows = {r["selector"]: r for r in res["rows"]}
    assert set(rows) == set(SELECTORS)
    for r in rows.values():
        assert np.isfinite(r["online_return"]) and np.isfinite(r["replay_return"])
        assert r["replay_episodes"] == 2 and r["online_episodes"] == 1
    # fixed-m1 drove one of the two replayed episodes with the same choices: its replay
    # return there is its online return
    env = gym.make(REPLAY, dataset=dataset)
    ep = env.unwrapped.data.selectors.index("fixed-m1")
    env.reset(options={"episode": ep})
    total, done = 0.0, False
    while not done:
        _, r, term, trunc, _ = env.step(0)
        total, done = total + r, term or trunc
    assert total == pytest.approx(rows["fixed-m1"]["online_return"])
    assert np.isnan(res["spearman"])  # two selectors: no rank correlation
    assert os.path.isfile(os.path.join(out, "ope", "ope.md"))
    assert main(["ope", os.path.join(out, "logs"), "--dataset", dataset, "--out", str(out)]) == 0
    assert "Spearman" in capsys.readouterr().out
    with pytest.raises(ConfigError, match="no online logs"):
        ope([os.path.join(out, "logs")], dataset, out, selectors=["fixed-m3"])


def test_logs_of_different_courses_of_one_split_are_one_setting(recorded, tmp_path):
    """A board's training courses differ in ``course_seed`` only: one dataset; any other
    kwarg difference is refused."""
    out, _ = recorded
    paths = log_paths([os.path.join(out, "logs")])
    for i, extra in enumerate(({"course_seed": 3}, {"course_seed": 5})):
        path = paths[i]
        arrays, meta = read_log(path)
        meta = dict(meta, env_kwargs={**meta["env_kwargs"], **extra})
        folder = tmp_path / "courses" / f"s{i}"
        folder.mkdir(parents=True)
        np.savez(folder / "seed_000.npz", meta=json.dumps(meta), **arrays)
    root = tmp_path / "ds"
    write_dataset([str(tmp_path / "courses")], str(root), "ado-gym/test/courses-v0")
    with open(root / "ado-gym" / "test" / "courses-v0" / "data" / "metadata.json") as fh:
        assert "course_seed" not in json.dumps(json.load(fh).get("env_spec", ""))
    arrays, meta = read_log(paths[0])
    meta = dict(meta, env_kwargs={**meta["env_kwargs"], "max_seconds": 4.0})
    np.savez(tmp_path / "courses" / "s0" / "seed_000.npz", meta=json.dumps(meta), **arrays)
    with pytest.raises(ArtifactError, match="different env settings"):
        write_dataset([str(tmp_path / "courses")], str(tmp_path / "o"), "ado-gym/test/c-v0")
