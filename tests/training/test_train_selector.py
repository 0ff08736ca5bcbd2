"""SB3 selector training end to end on tiny budgets, saving and loading."""

import json
import os

import gymnasium as gym
import pytest

import ado_gym  # noqa: F401
from ado_gym.eval.runner import run_episode
from ado_gym.policies.base import make_selector
from ado_gym.training.train_selector import TrainConfig, train_selector

#: Short episodes on the small flat course: these tests are about the SB3 plumbing, and
#: the proving ground's 12 x 12 m world costs seconds per reset to build.
SHORT = {"max_seconds": 2.0, "course": "flat"}
#: The joint action (model, budget) on the fast variant, with two cheap budgets.
JOINT = "ADOOffroadJointFast-v0"
JOINT_KWARGS = {**SHORT, "budgets": [[64, 10], [128, 15]]}


@pytest.fixture(scope="module")
def ppo_run(tmp_path_factory):
    out = str(tmp_path_factory.mktemp("ppo"))
    cfg = TrainConfig(
        algo="ppo",
        timesteps=48,
        n_envs=1,
        seed=0,
        env_kwargs=SHORT,
        # two rollouts of 24 steps, each followed by an update, an evaluation and a
        # checkpoint: every artefact of a run, at the fewest real env steps
        hyperparams={"n_steps": 24, "batch_size": 8, "n_epochs": 2},
        eval_freq=24,
        eval_episodes=1,
        checkpoint_freq=24,
        progress_bar=False,
    )
    meta = train_selector(cfg, out, command="test")
    return out, meta


def test_ppo_trains_saves_and_loads_as_a_selector(ppo_run):
    out, meta = ppo_run
    assert meta["timesteps"] >= 48 and meta["steps_per_second"] > 0
    for name in (
        "model.zip",
        "config.json",
        "learning_curve.png",
        "best/best_model.zip",
        "eval/evaluations.npz",
    ):
        assert os.path.exists(os.path.join(out, name)), name
    assert os.listdir(os.path.join(out, "checkpoints"))
    assert os.listdir(os.path.join(out, "tb"))
    assert json.load(open(os.path.join(out, "config.json")))["evaluations"]
    env = gym.make("ADOOffroadFast-v0", **SHORT)
    try:
        sel = make_selector(f"ppo:{out}/model.zip")
        sel.check_space(env.observation_space)
        rec = run_episode(env, sel, seed=0)
        assert len(rec.actions) > 0 and set(rec.actions) <= {0, 1, 2}
        # deterministic policy: same episode again
        assert (run_episode(env, sel, seed=0).actions == rec.actions).all()
    finally:
        env.close()


def test_dqn_trains_a_few_steps(tmp_path):
    cfg = TrainConfig(
        algo="dqn",
        timesteps=32,
        n_envs=1,
        env_kwargs=SHORT,
        hyperparams={"learning_starts": 8, "buffer_size": 1000},
        eval_freq=0,
        checkpoint_freq=0,
        progress_bar=False,
    )
    train_selector(cfg, str(tmp_path))
    sel = make_selector(f"dqn:path={tmp_path}/model.zip")
    assert sel.name.startswith("dqn")


def test_bad_configs_and_files_are_reported(tmp_path):
    with pytest.raises(ValueError, match="valid: ppo, dqn"):
        TrainConfig(algo="a2c")
    with pytest.raises(ValueError, match="unknown env id"):
        TrainConfig(env_id="CartPole-v1")
    with pytest.raises(ValueError, match="n_stepz"):
        TrainConfig(hyperparams={"n_stepz": 3})
    with pytest.raises(ValueError, match="timesteps"):
        TrainConfig(timesteps=0)
    # courses to cycle through: of the env's split, and only on a simulated env
    hazards = {"course": "hazards", "course_split": "train"}
    assert TrainConfig(env_kwargs=hazards, courses=[3, 1]).courses == (3, 1)
    with pytest.raises(ValueError, match="course_seed 20005 is not in the 'train' split"):
        TrainConfig(env_kwargs=hazards, courses=(3, 20005))
    with pytest.raises(ValueError, match="names a course of a frozen split"):
        TrainConfig(env_kwargs=SHORT, courses=(3,))
    with pytest.raises(ValueError, match="a log-replay env has no courses"):
        TrainConfig(env_id="ADOOffroadReplay-v0", env_kwargs={"dataset": "x"}, courses=(3,))
    bad = tmp_path / "model.zip"
    bad.write_bytes(b"garbage")
    with pytest.raises(ValueError, match="model.zip"):
        make_selector(f"ppo:{bad}")
    with pytest.raises(ValueError, match="missing.zip is missing"):
        make_selector(f"ppo:{tmp_path}/missing.zip")
    with pytest.raises(ValueError, match="no dqn selector ships"):
        make_selector("dqn")


def test_a_policy_for_other_observations_is_refused(ppo_run):
    out, _ = ppo_run
    sel = make_selector(f"ppo:{out}/model.zip")
    env = gym.make("ADOOffroadFast-v0", image_obs=True, **SHORT)
    try:
        with pytest.raises(ValueError, match="trained on observations"):
            sel.check_space(env.observation_space)
    finally:
        env.close()
    # the joint action's budget keys are the extra keys a model-only policy may ignore
    env = gym.make(JOINT, **JOINT_KWARGS)
    try:
        sel.check_space(env.observation_space)
        obs, info = env.reset(seed=0)
        assert sel.select(obs, info) in (0, 1, 2)
    finally:
        env.close()


def test_ppo_trains_on_the_joint_action_from_the_command_line(tmp_path, capsys):
    from ado_gym.cli import main

    out = str(tmp_path / "joint")
    args = ["train-selector", "--env", JOINT, "--timesteps", "32", "--n-envs", "1"]
    args += ["--env-kwargs", json.dumps(JOINT_KWARGS), "--eval-freq", "0"]
    args += ["--hyperparams", json.dumps({"n_steps": 16, "batch_size": 8, "n_epochs": 1})]
    args += ["--checkpoint-freq", "0", "--no-progress", "--out", out]
    assert main(args) == 0
    assert f"ppo on {JOINT}: 32 steps" in capsys.readouterr().out
    env = gym.make(JOINT, **JOINT_KWARGS)
    try:
        assert env.action_space == gym.spaces.MultiDiscrete([3, 2])
        sel = make_selector(f"ppo:{out}/model.zip")
        sel.check_space(env.observation_space)
        obs, info = env.reset(seed=0)
        action = sel.select(obs, info)
        assert action.shape == (2,) and env.action_space.contains(action)
        rec = run_episode(env, sel, seed=0)
        assert set(rec.actions) <= {0, 1, 2} and set(rec.budgets) <= {0, 1}
        assert len(rec.budgets) == len(rec.actions) > 0
    finally:
        env.close()


def test_dqn_refuses_the_joint_action_in_one_line(capsys):
    from ado_gym.cli import main

    args = ["train-selector", "--algo", "dqn", "--env", JOINT, "--timesteps", "8"]
    assert main([*args, "--env-kwargs", json.dumps(JOINT_KWARGS), "--no-progress"]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "dqn needs a Discrete action" in err and "ppo" in err
