"""``train-selector --seeds``: one run per seed, the shipped seed by rule, resuming."""

import glob
import json
import os
import shutil

import pytest

from ado_gym.cli import main
from ado_gym.errors import ConfigError
from ado_gym.io import LOCK_NAME
from ado_gym.training import seeds as seeds_mod
from ado_gym.training.seeds import select_seed, train_seeds
from ado_gym.training.train_selector import TrainConfig

#: The shipped dataset trains, the same dataset validates (what is held out is the
#: caller's choice; here only the plumbing is tested).
CFG = dict(
    algo="ppo",
    env_id="ADOOffroadReplay-v0",
    timesteps=512,
    n_envs=2,
    hyperparams={"n_steps": 128, "batch_size": 128, "n_epochs": 1},
    eval_freq=256,
    eval_episodes=2,
    checkpoint_freq=0,
    progress_bar=False,
    eval_env_kwargs={"reward": {"compute": 0.0}},  # a different validation env
)


def _evals(*returns):
    return {"evaluations": [{"timesteps": 1, "mean_return": r} for r in returns]}


def test_the_rule_takes_the_best_last_validation_return_ties_to_the_lower_seed():
    assert select_seed({0: _evals(9.0, 1.0), 1: _evals(0.0, 2.0), 2: _evals(5.0, 1.5)}) == 1
    assert select_seed({3: _evals(2.0), 1: _evals(2.0), 2: _evals(1.0)}) == 1
    with pytest.raises(ConfigError, match="no evaluations"):
        select_seed({0: {"evaluations": []}})


@pytest.fixture(scope="module")
def two_seeds(tmp_path_factory):
    out = str(tmp_path_factory.mktemp("seeds"))
    doc = train_seeds(TrainConfig(seed=3, **CFG), 2, out, command="test")
    return out, doc


def test_each_seed_is_a_full_run_and_the_chosen_one_ships(two_seeds):
    out, doc = two_seeds
    # the run's lock file stays (an flock on it is what refuses a second run)
    listing = sorted(n for n in os.listdir(out) if n != LOCK_NAME)
    assert listing == ["model.zip", "seed_003", "seed_004", "seeds.json"]
    finals = {int(s): v["final_validation_return"] for s, v in doc["seeds"].items()}
    assert doc["selected_seed"] == max(sorted(finals), key=finals.get)
    chosen = os.path.join(out, f"seed_{doc['selected_seed']:03d}", "model.zip")
    assert open(chosen, "rb").read() == open(os.path.join(out, "model.zip"), "rb").read()
    for s in (3, 4):
        meta = json.load(open(os.path.join(out, f"seed_{s:03d}", "config.json")))
        assert meta["seed"] == s and meta["eval_env_kwargs"] == CFG["eval_env_kwargs"]
        assert [e["mean_return"] for e in meta["evaluations"]] == doc["seeds"][str(s)][
            "validation_return"
        ]
    assert json.load(open(os.path.join(out, "seeds.json"))) == doc
    assert not glob.glob(os.path.join(out, ".tmp-*"))
    # seeds differ: different networks, different curves
    assert doc["seeds"]["3"]["validation_return"] != doc["seeds"]["4"]["validation_return"]


def test_a_rerun_trains_only_the_missing_seeds(two_seeds, monkeypatch):
    out, doc = two_seeds
    trained = []
    real = seeds_mod.run_tasks
    monkeypatch.setattr(
        seeds_mod,
        "run_tasks",
        lambda fn, tasks, *a, **k: trained.extend(t[1] for t in tasks) or real(fn, tasks, *a, **k),
    )
    assert train_seeds(TrainConfig(seed=3, **CFG), 2, out) == {**doc, "command": None}
    assert trained == []
    shutil.rmtree(os.path.join(out, "seed_004"))
    again = train_seeds(TrainConfig(seed=3, **CFG), 2, out)
    assert trained == [4]
    assert again["seeds"]["4"]["validation_return"] == doc["seeds"]["4"]["validation_return"]


def test_the_command_line_and_its_one_line_errors(two_seeds, tmp_path, capsys):
    out, doc = two_seeds
    assert main(["learning-curve", out, "--out", str(tmp_path / "c.png")]) == 0
    assert f"| {out} | ppo | 2 |" in capsys.readouterr().out
    assert os.path.getsize(tmp_path / "c.png") > 0
    base = [
        "train-selector",
        "--env",
        "ADOOffroadReplay-v0",
        "--seeds",
        "2",
        "--out",
        str(tmp_path),
    ]
    for extra, says in (
        (["--eval-freq", "0"], "--eval-freq > 0"),
        (["--eval-env-kwargs", '{"nope": 1}'], "--eval-env-kwargs"),
    ):
        with pytest.raises(SystemExit) as exc:  # refused while parsing
            main(base + extra)
        assert exc.value.code == 2
        assert says in capsys.readouterr().err
