"""The shipped ``learned`` selector: the board's export, its card, and the package's copy."""

import hashlib
import json
import os
import shutil

import numpy as np
import pytest

from ado_gym import numerics
from ado_gym.errors import ArtifactError
from ado_gym.eval.leaderboard.protocol import PROTOCOLS
from ado_gym.eval.leaderboard.ship import export_learned
from ado_gym.policies import learned
from ado_gym.policies.base import make_selector
from ado_gym.policies.supervised import fit_supervised, save_supervised
from tests.policies.test_supervised import observation, training_logs


@pytest.fixture(scope="module")
def board(tmp_path_factory):
    """A board folder with a supervised file exported at threshold 0.3."""
    out = tmp_path_factory.mktemp("board")
    weights = out / "supervised.npz"
    save_supervised(weights, fit_supervised(training_logs(), horizon_s=3.0, seed=0))
    tuning = {"validation_successes": {"supervised-t0.3": 4, "supervised-t0.1": 3}}
    folder = export_learned(PROTOCOLS["smoke"], str(out), str(weights), 0.3, tuning)
    return out, folder


def use(monkeypatch, folder):
    monkeypatch.setattr(learned, "WEIGHTS", os.path.join(folder, "learned.npz"))
    monkeypatch.setattr(learned, "CARD", os.path.join(folder, "learned.json"))


def test_the_card_names_its_command_data_threshold_and_hash(board):
    out, folder = board
    with open(os.path.join(folder, "learned.json")) as fh:
        card = json.load(fh)
    with open(os.path.join(folder, "learned.npz"), "rb") as fh:
        data = fh.read()
    with open(out / "supervised.npz", "rb") as fh:
        assert data == fh.read()  # the exported weights are the board's bytes
    assert card["sha256"] == hashlib.sha256(data).hexdigest()
    fast = int(numerics.FAST_ROLLOUTS)  # the rollout path the board ran with, named
    assert (
        card["command"]
        == f"ADO_GYM_FAST_ROLLOUTS={fast} ado-gym leaderboard --protocol smoke --out {out}"
    )
    assert card["threshold"] == 0.3
    assert card["training_data"]["train_courses"] == list(PROTOCOLS["smoke"].train)
    assert card["training_data"]["episode_seeds"] == list(PROTOCOLS["smoke"].train)
    assert card["fit"]["horizon_s"] == 3.0 and card["fit"]["seed"] == 0
    assert card["tuned_on"]["validation_successes"]["supervised-t0.3"] == 4
    assert card["models"] == ["M1", "M2", "M3"]


def test_learned_plays_the_exported_selector_at_the_tuned_threshold(board, monkeypatch):
    _, folder = board
    use(monkeypatch, folder)
    sel = make_selector("learned")
    ref = make_selector(f"supervised:path={folder}/learned.npz,threshold=0.3")
    assert sel.name == "learned" and sel.threshold == 0.3
    for cluster in range(5):
        obs = observation(cluster)
        assert sel.select(obs, {}) == ref.select(obs, {})
        np.testing.assert_array_equal(sel.predict(obs), ref.predict(obs))
    # the fit strands M1 on cluster 2: learned avoids M1 there and plays it elsewhere
    assert sel.select(observation(2), {}) != 0 and sel.select(observation(0), {}) == 0
    assert make_selector("learned:threshold=1").threshold == 1.0


def test_weights_that_do_not_match_the_card_are_refused(board, monkeypatch, tmp_path):
    _, folder = board
    copy = tmp_path / "learned"
    shutil.copytree(folder, copy)
    with open(copy / "learned.npz", "ab") as fh:
        fh.write(b"\0")
    use(monkeypatch, str(copy))
    with pytest.raises(ArtifactError, match="do not match the SHA-256"):
        make_selector("learned")
    os.remove(copy / "learned.npz")
    with pytest.raises(ArtifactError, match="missing"):
        make_selector("learned")
    (copy / "learned.json").write_text("[1, 2]")
    with pytest.raises(ArtifactError, match="card must be an object"):
        make_selector("learned")


def test_the_package_ships_a_learned_selector_that_matches_its_card():
    card = learned.card()  # checks the SHA-256 of the shipped weights
    assert card["protocol"] == "standard" and card["env_id"] == "ADOOffroadProcedural-v0"
    assert card["training_data"]["train_courses"] == list(PROTOCOLS["standard"].train)
    sel = make_selector("learned")
    assert sel.threshold == card["threshold"] and sel.models == card["models"]
