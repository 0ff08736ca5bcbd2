"""``collect`` + ``train-models`` end to end on a tiny budget."""

import json

import numpy as np
import torch

from ado_gym.cli import main
from ado_gym.dynamics.library import load_library
from ado_gym.dynamics.terrain_map import TerrainMap
from ado_gym.terrain.courses import make_course
from ado_gym.training.collect import Episode, run_episode


def test_episode_recording_is_deterministic():
    ep = Episode("flat", None, "train", 3, 1.0)
    a, b = run_episode(ep), run_episode(ep)
    assert a["states"].shape == (50, 12) and a["controls"].shape == (50, 2)
    np.testing.assert_array_equal(a["states"], b["states"])
    assert np.abs(a["controls"]).max() <= 1.0


def test_collect_resumes_and_train_models_writes_loadable_weights(tmp_path, capsys):
    out = str(tmp_path / "d.npz")
    # the command as a user runs it: one episode per kind of course of the default plan
    collect_cmd = ["collect", "--out", out, "--train-courses", "1", "--heldout-courses", "1",
                   "--named-repeats", "1", "--seconds", "3", "--workers", "1"]
    assert main(collect_cmd) == 0
    summary = json.loads(capsys.readouterr().out)
    assert summary["episodes"] == 5 and summary["courses"] == {"train": 3, "heldout": 2}
    shards = sorted((tmp_path / "d.npz.parts").glob("*.npz"))
    assert len(shards) == 5
    stamps = [shard.stat().st_mtime_ns for shard in shards]
    assert main(collect_cmd) == 0  # resume: nothing is re-driven
    capsys.readouterr()
    assert [shard.stat().st_mtime_ns for shard in shards] == stamps
    with np.load(out, allow_pickle=False) as data:
        assert data["course_heights"].shape[0] == 5
        assert list(data["course_split"]) == ["train"] * 3 + ["heldout"] * 2
        assert {"flat", "rocky", "testbed"} <= set(data["course_names"].tolist())

    weights = tmp_path / "w"
    assert main(["train-models", "--data", out, "--out", str(weights), "--iters", "4",
                 "--m3-iters", "4", "--ae-iters", "2"]) == 0
    assert "M1 / M3" in capsys.readouterr().out
    meta = json.loads((weights / "metadata.json").read_text())
    assert meta["command"].startswith("ado-gym train-models") and meta["seed"] == 0
    assert set(meta["heldout_error"]["all"]) >= {"M1", "M2", "M3"}
    # M2 is fitted on firm ground only: the flat course's concrete, not the procedural mix
    assert meta["m2_train_windows"]["classes"] == ["concrete", "grass"]
    assert 0 < meta["m2_train_windows"]["windows"] < meta["train_windows"]
    library = load_library(str(weights))
    x0 = torch.zeros(2, 12)
    out_states = library[2].rollout(x0, torch.zeros(2, 3, 2),
                                    TerrainMap.from_course(make_course("flat")))
    assert out_states.shape == (2, 4, 12)
