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
from ado_gym.eval.leaderboard.ship import chosen_on_curves, export_best, export_learned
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
    assert card["threshold"] == 0.3 and card["params"] == {"threshold": 0.3}
    assert card["kind"] == "supervised" and card["weights"] == "learned.npz"
    assert card["env_kwargs"] == {}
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
    with pytest.raises(ArtifactError, match="does not match the SHA-256"):
        make_selector("learned")
    os.remove(copy / "learned.npz")
    with pytest.raises(ArtifactError, match="missing"):
        make_selector("learned")
    (copy / "learned.json").write_text("[1, 2]")
    with pytest.raises(ArtifactError, match="card must be an object"):
        make_selector("learned")


def test_the_package_ships_a_learned_selector_that_matches_its_card():
    card = learned.card()  # checks the SHA-256 of the shipped file
    assert card["protocol"] == "standard" and card["env_id"] == "ADOOffroadProcedural-v0"
    assert card["training_data"]["train_courses"] == list(PROTOCOLS["standard"].train)
    sel = make_selector("learned")
    assert sel.name == "learned" and sel.path == card["weights"]
    if card["kind"] == "supervised":
        assert sel.threshold == card["params"]["threshold"] and sel.models == card["models"]
    else:  # chosen on the curves: the card says on what
        assert card["learner"] in card["chosen_on"]["largest_budget"]


def test_the_best_learned_row_on_validation_ships_as_its_slim_file(tmp_path, monkeypatch):
    """``export_best`` of a PPO row of the joint action: the slim policy file, the card's
    kind, env kwargs (the board's prior left out) and validation table; ``learned``
    plays it, refuses a threshold, and names the env kwargs on the wrong env."""
    import zipfile

    from stable_baselines3 import PPO

    from ado_gym.errors import ConfigError
    from ado_gym.eval.leaderboard.ship import export_best
    from ado_gym.policies import policy_file
    from ado_gym.policies.sb3 import SB3Selector
    from ado_gym.training.train_selector import save_model
    from tests.reliability.test_safe_io import _TinyEnv

    model = PPO("MultiInputPolicy", _TinyEnv(), seed=0, device="cpu", n_steps=64)
    path = str(tmp_path / "model.zip")
    save_model(model, path, "ppo")
    run = {"command": None, "algo": "ppo", "env_id": "X-v0", "seed": 3, "timesteps": 64}
    (tmp_path / "config.json").write_text(json.dumps(run))  # as train_run writes it
    point = {"budget": 64, "successes": 2, "courses": 2, "inference_ms": 5.0}
    curves = {
        "curves": {
            "ppo-joint": {"unit": "online env steps", "points": [point]},
            "supervised": {"unit": "recorded episodes", "points": [dict(point, successes=1)]},
        },
        "best": {
            "learner": "ppo-joint",
            "unit": "online env steps",
            **point,
            "spec": f"ppo:{path}",
            "env_kwargs": {"budgets": "default", "competence_prior": "/b/prior.npz", "eta": 0.002},
        },
    }
    out = tmp_path / "board"
    (out / "learned").mkdir(parents=True)
    (out / "learned" / "learned.npz").write_bytes(b"an earlier supervised export")
    folder = export_best(PROTOCOLS["smoke"], str(out), curves, "last")
    assert sorted(os.listdir(folder)) == ["learned.json", "learned.zip"]  # the stale one gone
    with zipfile.ZipFile(os.path.join(folder, "learned.zip")) as zf:
        assert sorted(zf.namelist()) == sorted([policy_file.DESCRIPTION, policy_file.WEIGHTS])
    with open(os.path.join(folder, "learned.json")) as fh:
        card = json.load(fh)
    assert (card["kind"], card["weights"], card["params"]) == ("ppo", "learned.zip", {})
    assert card["env_kwargs"] == {"budgets": "default"}
    assert card["validated_with"]["competence_prior"] == "/b/prior.npz"
    assert card["command"].endswith(f"--protocol smoke --out {out} --curves last")
    assert card["chosen_on"]["largest_budget"]["supervised"]["successes"] == 1
    assert card["training"] == {"algo": "ppo", "env_id": "X-v0", "seed": 3, "timesteps": 64}
    assert card["training_data"]["role"] == "competence prior"
    use(monkeypatch, folder)
    sel = make_selector("learned")
    ref = SB3Selector("ppo", path)
    space = ref.observation_space
    space.seed(0)
    for _ in range(20):
        obs = space.sample()
        assert sel.select(obs, {}) == ref.select(obs, {})
    assert sel.name == "learned" and sel.path == os.path.join(folder, "learned.zip")
    with pytest.raises(ConfigError, match="has no threshold"):
        make_selector("learned:threshold=0.2")
    other = _TinyEnv().observation_space
    other.spaces.pop("competence")
    with pytest.raises(ConfigError, match="learned is driven with env kwargs") as err:
        sel.check_space(other)
    needs = json.dumps(card["env_kwargs"])
    assert f"pass --env-kwargs '{needs}'" in str(err.value) and "\n" not in str(err.value)
    # a card that sets trust, or names a file elsewhere, is refused
    for bad in ({"params": {"trust": 1}}, {"weights": "../learned.zip"}):
        with open(os.path.join(folder, "learned.json"), "w") as fh:
            json.dump({**card, **bad}, fh)
        with pytest.raises(ArtifactError, match="may not set trust|not a file beside it"):
            make_selector("learned")
    # a run without its settings is not shipped: the card could not say how to train it
    os.remove(tmp_path / "config.json")
    with pytest.raises(ConfigError, match="config.json is missing; delete .* and rerun"):
        export_best(PROTOCOLS["smoke"], str(out), curves, "last")
    (tmp_path / "config.json").write_text("[" * 40 + "]" * 40)  # deeper than JSON is read
    with pytest.raises(ConfigError, match="config.json is corrupt or not a valid file"):
        export_best(PROTOCOLS["smoke"], str(out), curves, "last")
    (tmp_path / "config.json").write_text("[1, 2]")
    with pytest.raises(ConfigError, match="config.json is not a JSON object"):
        export_best(PROTOCOLS["smoke"], str(out), curves, "last")
    os.remove(tmp_path / "config.json")
    os.mkdir(tmp_path / "config.json")
    with pytest.raises(ConfigError, match="config.json is a folder, not a file"):
        export_best(PROTOCOLS["smoke"], str(out), curves, "last")


def _curves_best(learner: str, spec: str) -> dict:
    """A curves doc whose best row is ``learner`` playing ``spec``."""
    point = {"budget": 8, "successes": 1, "courses": 1, "inference_ms": 4.0}
    return {
        "curves": {learner: {"unit": "online episodes", "points": [point]}},
        "best": {
            "learner": learner,
            "unit": "online episodes",
            **point,
            "spec": spec,
            "env_kwargs": {"competence_prior": "/b/prior.npz", "eta": 0.002},
        },
    }


def test_a_carried_or_supervised_best_ships_its_npz_and_parameters(board, tmp_path, monkeypatch):
    from tests.policies.test_carried import episode

    out, folder = board
    trained = make_selector("carried:inner=ucb1")
    for s in range(2):
        episode(trained, s)
    state = tmp_path / "ucb1.npz"
    trained.save_state(state)
    board_dir = tmp_path / "b"
    spec = f"carried:inner=ucb1,state={state}"
    got = export_best(PROTOCOLS["smoke"], str(board_dir), _curves_best("ucb1-carried", spec), "all")
    with open(os.path.join(got, "learned.json")) as fh:
        card = json.load(fh)
    assert (card["kind"], card["weights"], card["params"]) == (
        "carried",
        "learned.npz",
        {"inner": "ucb1"},
    )
    assert (board_dir / "learned" / "learned.npz").read_bytes() == state.read_bytes()
    assert card["training_data"]["role"] == "competence prior"
    use(monkeypatch, got)
    sel = make_selector("learned")
    ref = make_selector(spec)
    for key, value in ref.state().items():
        np.testing.assert_array_equal(value, sel.state()[key], err_msg=key)
    assert chosen_on_curves(str(board_dir)) and not chosen_on_curves(str(out))
    # the supervised row at its threshold
    sup = f"supervised:path={folder}/learned.npz,threshold=0.25"
    got = export_best(
        PROTOCOLS["smoke"], str(tmp_path / "c"), _curves_best("supervised", sup), "last"
    )
    use(monkeypatch, got)
    assert make_selector("learned").threshold == 0.25
    assert make_selector("learned:threshold=0.5").threshold == 0.5
    # a card whose params the selector does not take is refused in one line
    with open(os.path.join(got, "learned.json")) as fh:
        card = json.load(fh)
    assert card["training_data"]["role"] == "fit" and "training" not in card
    with open(os.path.join(got, "learned.json"), "w") as fh:
        json.dump({**card, "params": {"gamma": 1}}, fh)
    with pytest.raises(ArtifactError, match="params do not fit supervised"):
        make_selector("learned")


def test_an_sb3_file_without_a_description_is_refused_even_when_pickles_are_trusted(
    board, tmp_path, monkeypatch
):
    from stable_baselines3 import PPO

    from tests.reliability.test_safe_io import _TinyEnv

    path = tmp_path / "learned.zip"
    PPO("MultiInputPolicy", _TinyEnv(), seed=0, device="cpu", n_steps=64).save(path)
    card = {
        "selector": "learned",
        "kind": "ppo",
        "weights": "learned.zip",
        "params": {},
        "env_kwargs": {},
        "sha256": hashlib.sha256(path.read_bytes()).hexdigest(),
    }
    (tmp_path / "learned.json").write_text(json.dumps(card))
    use(monkeypatch, str(tmp_path))
    monkeypatch.setenv("ADO_GYM_TRUST_PICKLE", "1")
    with pytest.raises(ArtifactError, match="not a described ppo policy file"):
        make_selector("learned")
