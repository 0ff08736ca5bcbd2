"""PPO and DQN trained offline on the log-replay env (tiny budgets), then run as
selectors on the online env's observations."""

import json
import os

import gymnasium as gym
import pytest

import ado_gym
from ado_gym.cli import main
from ado_gym.eval.runner import run_episode
from ado_gym.policies.base import make_selector
from ado_gym.training.train_selector import TrainConfig, train_selector

REPLAY = ado_gym.REPLAY_ENV_IDS[0]


@pytest.mark.parametrize("algo", ["ppo", "dqn"])
def test_trains_on_the_replay_env_and_selects_in_it(tmp_path, algo):
    hyper = (
        {"n_steps": 64, "batch_size": 32, "n_epochs": 2}
        if algo == "ppo"
        else {"learning_starts": 32, "buffer_size": 1000}
    )
    cfg = TrainConfig(
        algo=algo,
        env_id=REPLAY,
        timesteps=256,
        n_envs=2,
        hyperparams=hyper,
        eval_freq=128,
        eval_episodes=1,
        checkpoint_freq=0,
        progress_bar=False,
    )
    out = str(tmp_path / algo)
    meta = train_selector(cfg, out, command="test")
    assert meta["env_id"] == REPLAY and meta["timesteps"] >= 256
    assert len(meta["evaluations"]) == 2
    with open(os.path.join(out, "config.json")) as fh:
        assert json.load(fh)["env_id"] == REPLAY
    selector = make_selector(f"{algo}:{out}/model.zip")
    env = gym.make(REPLAY)
    record = run_episode(env, selector, seed=0)
    assert record.metrics["decisions"] == len(record.actions) > 0
    assert set(record.actions.tolist()) <= set(range(env.unwrapped.n))


def test_replay_kwargs_are_checked(tmp_path, capsys):
    with pytest.raises(ValueError, match="ReplayConfig"):
        TrainConfig(env_id=REPLAY, env_kwargs={"course": "testbed"})
    argv = ["train-selector", "--env", REPLAY, "--env-kwargs", '{"course": "x"}']
    with pytest.raises(SystemExit) as exc:
        main([*argv, "--out", str(tmp_path)])
    assert exc.value.code == 2
    assert "ReplayConfig" in capsys.readouterr().err
