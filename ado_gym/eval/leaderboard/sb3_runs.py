"""The board's stable-baselines3 runs that train in a folder of their own: the
``ppo-joint`` row and the PPO and DQN learning curves.

``train_run`` trains with ``training.train_selector`` in a temp folder beside the
destination and renames it into place when training has finished, so a run that was
killed leaves no half folder (the next board run removes its temp folder and trains
again) and a folder that is there is complete. It also writes ``budget.json``: the
training's env steps, episodes (the Monitor's) and CPU seconds (``time.process_time``
of this process: with one training env the env steps here, one torch thread).

``ppo-joint`` is PPO on the joint (model, MPPI budget) action (``budgets="default"``,
docs/joint.md), trained online on the protocol's training courses in turn
(``training.course_cycle``), with the board's prior in its observation. A log of
recorded episodes holds one budget, so log replay cannot say what another budget would
have done: this row trains online.
"""

from __future__ import annotations

import json
import math
import os
import shutil
import tempfile
import time

from ado_gym.eval.leaderboard.protocol import Protocol
from ado_gym.io import TMP_PREFIX, atomic_write_text, clean_stale_temps

#: The joint-action row's label (its folder under ``OUT/train/``).
JOINT = "ppo-joint"
#: The joint action the row trains and is tested with (``planning.config.DEFAULT_BUDGETS``).
JOINT_ENV = {"budgets": "default"}
#: ``budget.json`` in a run folder: env steps, episodes, CPU seconds.
BUDGET = "budget.json"


def train_run(cfg, dest: str, finish=None) -> str:
    """Train ``cfg`` (a ``TrainConfig``) into ``dest`` unless ``dest`` exists; returns the
    absolute path of ``dest/model.zip``. ``finish(folder)``, if given, runs on the
    finished run's folder before it takes its place (files it writes are part of it)."""
    from ado_gym.training.train_selector import monitor_episodes, train_selector

    dest = os.path.abspath(dest)
    model = os.path.join(dest, "model.zip")
    if os.path.isdir(dest):
        return model
    parent, name = os.path.split(dest)
    os.makedirs(parent, exist_ok=True)
    clean_stale_temps(parent, min_age_s=0)  # the board holds OUT's lock: none is live
    tmp = tempfile.mkdtemp(dir=parent, prefix=TMP_PREFIX, suffix=f"-{name}")
    try:
        cpu0 = time.process_time()
        meta = train_selector(cfg, tmp)
        budget = {
            "env_steps": int(meta["timesteps"]),
            "episodes": len(monitor_episodes(tmp)),
            "cpu_s": time.process_time() - cpu0,
            "wall_s": float(meta["train_seconds"]),
        }
        atomic_write_text(os.path.join(tmp, BUDGET), json.dumps(budget, indent=1) + "\n")
        if finish is not None:
            finish(tmp)
        mask = os.umask(0)
        os.umask(mask)
        os.chmod(tmp, 0o777 & ~mask)  # mkdtemp makes 0700; give the usual permissions
        os.rename(tmp, dest)
    finally:
        if os.path.isdir(tmp):
            shutil.rmtree(tmp, ignore_errors=True)
    return model


def checkpoint_path(run: str, algo: str, steps: int) -> str:
    """The slim policy file (``policy_file.export``) of ``algo``'s checkpoint at ``steps``
    in run folder ``run`` (``export_checkpoints``)."""
    return os.path.abspath(os.path.join(run, f"{algo}_{steps}_steps.zip"))


def export_checkpoints(algo: str, steps):
    """A ``train_run`` hook: the SB3 checkpoints at ``steps`` of a finished run as slim,
    pickle-free policy files beside them (``checkpoint_path``; the run's own files, just
    written, are the only ones unpickled)."""

    def export(folder: str) -> None:
        from stable_baselines3 import DQN, PPO

        from ado_gym.policies.policy_file import export as export_policy

        cls = PPO if algo == "ppo" else DQN
        for n in steps:
            raw = os.path.join(folder, "checkpoints", f"{algo}_{n}_steps.zip")
            export_policy(algo, cls.load(raw, device="cpu"), checkpoint_path(folder, algo, n))

    return export


def joint_config(p: Protocol, prior: str):
    """The ``TrainConfig`` of the ``ppo-joint`` row: PPO with the default hyperparameters,
    seed 0, one env cycling the training courses, ``p.joint_timesteps`` env steps, no
    evaluation (the row is chosen on nothing), a checkpoint every gcd of
    ``p.joint_curve_steps`` (its learning curve's points)."""
    from ado_gym.training.train_selector import DEFAULT_HYPERPARAMS, TrainConfig

    env = {
        **p.course_kwargs("train", p.train[0]),
        "competence_prior": prior,
        "eta": p.eta,
        **JOINT_ENV,
    }
    del env["course_seed"]  # the cycle names each reset's course
    # PPO's rollout is n_steps long: a budget shorter than the default rollout (a smoke
    # protocol) gets a rollout of its length, so it trains for what it asks
    default = DEFAULT_HYPERPARAMS["ppo"]
    hyper = {}
    if p.joint_timesteps < default["n_steps"]:
        n = p.joint_timesteps
        hyper = {"n_steps": n, "batch_size": min(default["batch_size"], n)}
    return TrainConfig(
        algo="ppo",
        env_id=p.env_id,
        env_kwargs=env,
        courses=tuple(p.train),
        timesteps=p.joint_timesteps,
        hyperparams=hyper,
        n_envs=1,
        seed=0,
        eval_freq=0,
        checkpoint_freq=math.gcd(*p.joint_curve_steps),
        progress_bar=False,
    )


def train_joint(p: Protocol, out: str, prior: str) -> str:
    """The ``ppo-joint`` row's policy, trained into ``OUT/train/ppo-joint/`` unless it is
    there; returns its ``model.zip``."""
    steps = [n for n in sorted(set(p.joint_curve_steps)) if n <= p.joint_timesteps]
    hook = export_checkpoints("ppo", steps)
    return train_run(joint_config(p, prior), os.path.join(out, "train", JOINT), hook)


def run_budget(folder: str) -> dict:
    """A run's ``budget.json`` (``train_run``)."""
    with open(os.path.join(folder, BUDGET)) as fh:
        return json.load(fh)
