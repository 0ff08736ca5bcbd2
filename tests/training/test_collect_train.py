"""``collect`` + ``train-models`` end to end on a tiny budget."""

import json

import numpy as np
import torch

from ado_gym.cli import main
from ado_gym.dynamics.library import load_library
from ado_gym.dynamics.terrain_map import TerrainMap
from ado_gym.dynamics.weights import read_weights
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
    # the command as a user runs it: episodes on each kind of course of the default plan
    # (three training courses: 5 s from random poses must meet some firm ground for M2)
    collect_cmd = [
        "collect",
        "--out",
        out,
        "--train-courses",
        "3",
        "--heldout-courses",
        "1",
        "--named-repeats",
        "1",
        "--seconds",
        "5",
        "--workers",
        "1",
    ]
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
        assert data["course_heights"].shape == (5, 241, 241)  # 12 m hazard courses at 5 cm
        assert list(data["course_split"]) == ["train"] * 3 + ["heldout"] * 2
        # training courses of the frozen train split; held out: validation and proving ground
        assert list(data["course_names"]) == [
            "hazards:0",
            "hazards:1",
            "hazards:2",
            "hazards:10000",
            "proving_ground",
        ]

    weights = tmp_path / "w"
    assert (
        main(
            [
                "train-models",
                "--data",
                out,
                "--out",
                str(weights),
                "--iters",
                "4",
                "--m3-iters",
                "4",
                "--ae-iters",
                "2",
            ]
        )
        == 0
    )
    assert "M1 / M3" in capsys.readouterr().out
    meta = json.loads((weights / "metadata.json").read_text())
    assert meta["command"].startswith("ado-gym train-models") and meta["seed"] == 0
    assert set(meta["heldout_error"]["all"]) >= {"M1", "M2", "M3"}
    # M2 is fitted on firm ground only: the concrete and grass of the courses' run-ups
    assert meta["m2_train_windows"]["classes"] == ["concrete", "grass"]
    assert 0 < meta["m2_train_windows"]["windows"] < meta["train_windows"]
    # same seed, same weights, bit for bit; another seed, other weights
    again, other = tmp_path / "w_again", tmp_path / "w_seed1"
    for folder, seed in ((again, "0"), (other, "1")):
        assert (
            main(
                [
                    "train-models",
                    "--data",
                    out,
                    "--out",
                    str(folder),
                    "--iters",
                    "4",
                    "--m3-iters",
                    "4",
                    "--ae-iters",
                    "2",
                    "--seed",
                    seed,
                ]
            )
            == 0
        )
    for name in ("m2_residual.npz", "m3_terrain.npz"):
        first, _ = read_weights(str(weights / name))
        same, _ = read_weights(str(again / name))
        differ, _ = read_weights(str(other / name))
        assert first.keys() == same.keys() == differ.keys()
        assert all(torch.equal(first[k], same[k]) for k in first)
        assert not all(torch.equal(first[k], differ[k]) for k in first)
    library = load_library(str(weights))
    x0 = torch.zeros(2, 12)
    out_states = library[2].rollout(
        x0, torch.zeros(2, 3, 2), TerrainMap.from_course(make_course("flat"))
    )
    assert out_states.shape == (2, 4, 12)


def test_autoencoder_pretraining_learns_to_reconstruct_the_patches():
    from ado_gym.dynamics.m3_terrain_net import TerrainNet
    from ado_gym.training.train_models import pretrain_autoencoder

    maps = [TerrainMap.from_course(make_course(name)) for name in ("flat", "rocky", "testbed")]
    torch.manual_seed(0)
    losses = pretrain_autoencoder(TerrainNet(), maps, seed=0, iters=40, progress=False)
    assert len(losses) == 40
    # about 0.17 at the start, under 0.05 after 40 steps here
    assert np.mean(losses[-5:]) < 0.5 * np.mean(losses[:5])
