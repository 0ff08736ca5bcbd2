"""``ado-gym train-selector``: PPO or DQN selectors with stable-baselines3.

One run directory holds everything a run produces::

    OUT/
      model.zip           the final policy (load it as ``ppo:OUT/model.zip``)
      config.json         command, algorithm, env, seed, hyperparameters, timing
      best/best_model.zip the best policy by the evaluation callback
      checkpoints/        periodic snapshots (plain SB3 files: load them with trust=1)
      monitor/            Monitor CSVs of the training envs (episode return, length)
      eval/evaluations.npz the evaluation callback's results
      tb/                 TensorBoard logs
      learning_curve.png  episode return against env steps (``plot_learning_curve``)

Each training env lives in its own process (``SubprocVecEnv``, spawn start method:
torch and pybullet must not be forked) and uses one torch thread, so two envs fill
two cores without oversubscribing them. Log-replay envs (``ado_gym.REPLAY_ENV_IDS``,
offline training on a dataset) run in this process (``DummyVecEnv``): a step takes
microseconds, less than a pipe round trip.
"""

from __future__ import annotations

import contextlib
import dataclasses
import functools
import glob
import io
import json
import math
import os
import time
import warnings

import numpy as np

import ado_gym
from ado_gym.artifacts import check_array, corrupt, read_npz, require_file
from ado_gym.config import check_number, from_dict
from ado_gym.envs.config import EnvConfig
from ado_gym.envs.replay import ReplayConfig
from ado_gym.errors import ConfigError
from ado_gym.io import atomic_write_bytes, atomic_write_text, holds_out_lock
from ado_gym.policies.policy_file import add_description
from ado_gym.workers import interruptible

ALGOS = ("ppo", "dqn")

#: Hyperparameters per algorithm, chosen for short CPU runs on the fast variant
#: (episodes of 100-300 decisions); every key is a keyword of the SB3 class.
DEFAULT_HYPERPARAMS = {
    "ppo": {
        "n_steps": 256,
        "batch_size": 64,
        "n_epochs": 10,
        "learning_rate": 3e-4,
        "gamma": 0.99,
        "gae_lambda": 0.95,
        "ent_coef": 0.01,
        "clip_range": 0.2,
    },
    "dqn": {
        "buffer_size": 50_000,
        "learning_starts": 500,
        "batch_size": 64,
        "learning_rate": 5e-4,
        "gamma": 0.99,
        "train_freq": 4,
        "target_update_interval": 500,
        "exploration_fraction": 0.3,
        "exploration_final_eps": 0.05,
    },
}


@dataclasses.dataclass
class TrainConfig:
    """What ``train_selector`` runs.

    Attributes:
        algo: ``ppo`` or ``dqn``. env_id: a registered id (``ado-gym`` registers them).
        timesteps: env steps (decisions) to train for, summed over envs.
        n_envs: parallel training envs (processes when > 1). seed: seeds envs and networks.
        env_kwargs: extra ``gym.make`` kwargs (JSON-friendly). hyperparams: overrides of
            ``DEFAULT_HYPERPARAMS[algo]``. eval_freq: env steps between evaluations (0: off).
        eval_env_kwargs: ``gym.make`` kwargs of the evaluation env (None: ``env_kwargs``),
            e.g. a replay env on held-out episodes: the validation env of ``--seeds``.
        eval_episodes: episodes per evaluation. checkpoint_freq: env steps between
            checkpoints (0: off). progress_bar: show SB3's progress bar.
        courses: hazard course seeds (of ``env_kwargs``' ``course_split``) the training
            envs drive in turn, one per reset, env i starting at the i-th
            (``training.course_cycle``); empty: the env draws its courses.
    """

    algo: str = "ppo"
    env_id: str = "ADOOffroadFast-v0"
    timesteps: int = 20_000
    n_envs: int = 2
    seed: int = 0
    env_kwargs: dict = dataclasses.field(default_factory=dict)
    hyperparams: dict = dataclasses.field(default_factory=dict)
    eval_freq: int = 2_000
    eval_episodes: int = 2
    checkpoint_freq: int = 5_000
    progress_bar: bool = True
    eval_env_kwargs: dict | None = None
    courses: tuple = ()

    def __post_init__(self) -> None:
        if self.algo not in ALGOS:
            raise ConfigError(f"algo: unknown algorithm {self.algo!r}; valid: {', '.join(ALGOS)}")
        valid = ado_gym.ENV_IDS + ado_gym.REPLAY_ENV_IDS
        if self.env_id not in valid:
            raise ConfigError(f"env: unknown env id {self.env_id!r}; valid: {', '.join(valid)}")
        for key, (low, high) in _COUNTS.items():
            check_number(key, getattr(self, key), low, high, integer=True)
        if self.eval_freq and self.eval_episodes < 1:
            raise ConfigError(
                "eval_episodes: must be >= 1 when eval_freq > 0 (use "
                "--eval-freq 0 to train without evaluations)"
            )
        for key in ("env_kwargs", "eval_env_kwargs"):
            value = getattr(self, key)
            if not isinstance(value, dict) and not (key == "eval_env_kwargs" and value is None):
                raise ConfigError(f"{key}: must be an object, got {value!r}")
        if is_replay(self.env_id):
            from_dict(ReplayConfig, self.env_kwargs)
            if self.eval_env_kwargs is not None:
                from_dict(ReplayConfig, self.eval_env_kwargs)
        else:
            if self.eval_env_kwargs is not None:
                EnvConfig.from_kwargs(**{**ado_gym.ENV_SPECS[self.env_id], **self.eval_env_kwargs})
            env_cfg = EnvConfig.from_kwargs(**{**ado_gym.ENV_SPECS[self.env_id], **self.env_kwargs})
            if self.courses:
                from ado_gym.envs.config import check_course_seed

                self.courses = tuple(self.courses)
                for c in self.courses:
                    check_course_seed(env_cfg.course, env_cfg.course_split, c)
            if self.algo == "dqn" and env_cfg.budgets is not None:
                # SB3's DQN takes Discrete actions only; the joint action is MultiDiscrete
                raise ConfigError(
                    f"algo: dqn needs a Discrete action, and {self.env_id} with budgets "
                    "has the joint action MultiDiscrete([models, budgets]); use --algo ppo"
                )
        if self.courses and is_replay(self.env_id):
            raise ConfigError("courses: a log-replay env has no courses to cycle through")
        if not isinstance(self.hyperparams, dict):
            raise ConfigError(f"hyperparams: must be an object, got {self.hyperparams!r}")
        unknown = sorted(set(self.hyperparams) - set(DEFAULT_HYPERPARAMS[self.algo]))
        if unknown:
            raise ConfigError(
                f"hyperparams: unknown key(s) {unknown} for {self.algo}; valid: "
                f"{', '.join(DEFAULT_HYPERPARAMS[self.algo])}"
            )
        for key, value in self.hyperparams.items():
            check_hyperparam(key, value, DEFAULT_HYPERPARAMS[self.algo][key])


#: Range of each count of ``TrainConfig``: a run longer than 10**9 decisions is weeks of
#: CPU, each env is a process (``SubprocVecEnv``), seeds are 32-bit (numpy, SB3).
_COUNTS = {
    "timesteps": (1, 10**9),
    "n_envs": (1, 256),
    "seed": (0, 2**32 - 1),
    "eval_freq": (0, 10**9),
    "eval_episodes": (0, 10_000),
    "checkpoint_freq": (0, 10**9),
}

#: Hyperparameters that are fractions in (0, 1] ([0, 1] for the final epsilon).
_FRACTIONS = ("gamma", "gae_lambda", "exploration_fraction", "exploration_final_eps")


#: Largest integer hyperparameter: SB3 allocates its rollout and replay buffers at their
#: full size up front (a 10**7-step DQN buffer of the 60-float observation is ~5 GB).
MAX_HYPERPARAM_INT = 1_000_000
#: Largest learning rate, entropy coefficient or clip range: beyond it training diverges.
MAX_HYPERPARAM_FLOAT = 100.0


def check_hyperparam(key: str, value, default) -> None:
    """A hyperparameter of the same kind as its default: an int in [1, ``MAX_HYPERPARAM_INT``]
    (``learning_starts`` from 0) or a finite number in [0, ``MAX_HYPERPARAM_FLOAT``]
    (fractions at most 1).

    Raises:
        ConfigError: naming the key.
    """
    name = f"hyperparams: {key}"
    if isinstance(default, int):
        low = 0 if key == "learning_starts" else 1
        check_number(name, value, low, MAX_HYPERPARAM_INT, integer=True)
    else:
        high = 1.0 if key in _FRACTIONS else MAX_HYPERPARAM_FLOAT
        check_number(name, value, 0.0, high)


def is_replay(env_id: str) -> bool:
    """Whether ``env_id`` is a log-replay env (offline training: no physics, in-process)."""
    return env_id in ado_gym.REPLAY_ENV_IDS


def make_env(
    env_id: str,
    env_kwargs: dict,
    monitor_path: str | None = None,
    courses: tuple = (),
    offset: int = 0,
):
    """One env for training or evaluation: one torch thread, wrapped in ``Monitor``, and
    in ``CourseCycle`` when ``courses`` are given (starting at index ``offset``).

    Module-level so ``SubprocVecEnv`` can pickle it under the spawn start method.
    """
    import gymnasium as gym
    import torch
    from stable_baselines3.common.monitor import Monitor

    from ado_gym.training.course_cycle import CourseCycle

    torch.set_num_threads(1)
    env = gym.make(env_id, **env_kwargs)
    if courses:
        env = CourseCycle(env, courses, offset)
    return Monitor(env, filename=monitor_path)


def _vec_env(
    cfg: TrainConfig, n: int, seed: int, monitor_dir: str | None, env_kwargs: dict | None = None
):
    """The training envs (``env_kwargs`` None: ``cfg``'s, cycling ``cfg.courses``), or
    an evaluation env on ``env_kwargs`` (drawing its courses)."""
    from stable_baselines3.common.vec_env import DummyVecEnv, SubprocVecEnv

    courses = cfg.courses if env_kwargs is None else ()
    fns = [
        functools.partial(
            make_env,
            cfg.env_id,
            cfg.env_kwargs if env_kwargs is None else env_kwargs,
            os.path.join(monitor_dir, str(i)) if monitor_dir else None,
            courses,
            i,
        )
        for i in range(n)
    ]
    # a replay env steps in microseconds: in-process, a subprocess's pipe would cost more
    parallel = n > 1 and not is_replay(cfg.env_id)
    vec = SubprocVecEnv(fns, start_method="spawn") if parallel else DummyVecEnv(fns)
    vec.seed(seed)
    return vec


def _write_json(path: str, data: dict) -> None:
    atomic_write_text(path, json.dumps(data, indent=2))


def save_model(model, path: str, algo: str) -> None:
    """Save an SB3 model to ``path`` (``.zip``) atomically (SB3 writes in place), with the
    description that lets ``ppo:PATH`` load it without unpickling (``policy_file``)."""
    tmp = path[: -len(".zip")] + ".tmp.zip" if path.endswith(".zip") else f"{path}.tmp.zip"
    model.save(tmp)
    add_description(tmp, algo, model)
    os.replace(tmp, path if path.endswith(".zip") else f"{path}.zip")


def _describe_best(algo: str, path: str):
    """An ``EvalCallback`` hook: describe ``best_model.zip`` right after SB3 saved it (the
    live model is then the best one)."""
    from stable_baselines3.common.callbacks import BaseCallback

    class DescribeBest(BaseCallback):
        def _on_step(self) -> bool:
            if os.path.exists(path):
                add_description(path, algo, self.model)
            return True

    return DescribeBest()


@holds_out_lock("another ado-gym train-selector")
def train_selector(cfg: TrainConfig, out: str, command: str | None = None) -> dict:
    """Train, evaluate and save a selector; returns the run's ``config.json`` content.

    One run per ``out`` (``holds_out_lock``): a second run on it is refused before it
    starts, so two runs never write one monitor file; a full disk removes a new ``out``.
    """
    import torch
    from stable_baselines3 import DQN, PPO
    from stable_baselines3.common.callbacks import CheckpointCallback, EvalCallback

    torch.set_num_threads(1)
    torch.manual_seed(cfg.seed)
    monitor_dir = os.path.join(out, "monitor")
    os.makedirs(monitor_dir, exist_ok=True)
    env = _vec_env(cfg, cfg.n_envs, cfg.seed, monitor_dir)
    callbacks = []
    eval_env = None
    if cfg.eval_freq:
        eval_env = _vec_env(cfg, 1, cfg.seed + 10_000, None, cfg.eval_env_kwargs)
        callbacks.append(
            EvalCallback(
                eval_env,
                n_eval_episodes=cfg.eval_episodes,
                eval_freq=max(cfg.eval_freq // cfg.n_envs, 1),
                deterministic=True,
                best_model_save_path=os.path.join(out, "best"),
                callback_on_new_best=_describe_best(
                    cfg.algo, os.path.join(out, "best", "best_model.zip")
                ),
                log_path=os.path.join(out, "eval"),
                verbose=0,
            )
        )
    if cfg.checkpoint_freq:
        callbacks.append(
            CheckpointCallback(
                max(cfg.checkpoint_freq // cfg.n_envs, 1),
                os.path.join(out, "checkpoints"),
                name_prefix=cfg.algo,
            )
        )
    hyper = {**DEFAULT_HYPERPARAMS[cfg.algo], **cfg.hyperparams}
    cls = PPO if cfg.algo == "ppo" else DQN
    model = cls(
        "MultiInputPolicy",
        env,
        seed=cfg.seed,
        device="cpu",
        verbose=0,
        tensorboard_log=os.path.join(out, "tb"),
        **hyper,
    )
    t0 = time.perf_counter()
    # the eval env runs in this process while training envs are subprocesses: same envs
    warnings.filterwarnings("ignore", message="Training and eval env are not of the same type")
    try:
        with interruptible("train-selector", resumable=False):
            model.learn(
                cfg.timesteps,
                callback=callbacks,
                progress_bar=cfg.progress_bar,
                tb_log_name=cfg.algo,
            )
    finally:
        # after Ctrl-C the env workers have already left (SB3 ends them on SIGINT)
        for vec in (env, eval_env):
            with contextlib.suppress(BrokenPipeError, EOFError, ConnectionError):
                if vec is not None:
                    vec.close()
    seconds = time.perf_counter() - t0
    save_model(model, os.path.join(out, "model.zip"), cfg.algo)
    meta = {
        "command": command,
        "algo": cfg.algo,
        "env_id": cfg.env_id,
        "env_kwargs": cfg.env_kwargs,
        "eval_env_kwargs": cfg.eval_env_kwargs,
        "courses": [int(c) for c in cfg.courses],
        "timesteps": int(model.num_timesteps),
        "n_envs": cfg.n_envs,
        "seed": cfg.seed,
        "hyperparams": hyper,
        "train_seconds": round(seconds, 1),
        "steps_per_second": round(model.num_timesteps / seconds, 2),
        "torch": torch.__version__,
        "evaluations": _evaluations(out),
    }
    _write_json(os.path.join(out, "config.json"), meta)
    if monitor_episodes(out):
        plot_learning_curve(out, os.path.join(out, "learning_curve.png"))
    return meta


#: Told when a file of a training run cannot be used.
RUN_REBUILD = "it is written by `ado-gym train-selector`: rerun the training"
#: Largest monitor file read, bytes (a line per episode: ~30 bytes; a run of 10**6
#: episodes is ~30 MB).
MAX_MONITOR_BYTES = 256 << 20


def _evaluations(out: str) -> list[dict]:
    """The ``EvalCallback`` evaluations of a run (none if it kept no ``evaluations.npz``).

    Raises:
        ArtifactError: the file is not a regular file (a FIFO is never opened) or corrupt.
    """
    path = os.path.join(out, "eval", "evaluations.npz")
    if not os.path.lexists(path):
        return []
    what = "evaluations file"
    data = read_npz(path, what, RUN_REBUILD, required=("timesteps", "results"))
    steps = check_array(data["timesteps"], "timesteps", path, what, RUN_REBUILD, (None,), "iu")
    results = check_array(data["results"], "results", path, what, RUN_REBUILD, (len(steps), None))
    return [
        {"timesteps": int(t), "mean_return": float(np.mean(r)), "std_return": float(np.std(r))}
        for t, r in zip(steps, results, strict=True)
    ]


def monitor_episodes(run_dir: str) -> list[tuple[float, float, int]]:
    """(wall time s, return, length) of every training episode in ``run_dir/monitor``.

    Raises:
        ArtifactError: a monitor file that is not a regular file (a FIFO is refused from
            ``lstat``, never opened), larger than ``MAX_MONITOR_BYTES`` or not SB3's CSV.
    """
    what = "monitor file"
    rows = []
    for path in sorted(glob.glob(os.path.join(run_dir, "monitor", "*.monitor.csv"))):
        path = require_file(path, what, RUN_REBUILD)
        if os.path.getsize(path) > MAX_MONITOR_BYTES:
            raise corrupt(path, what, RUN_REBUILD, f"larger than {MAX_MONITOR_BYTES} bytes")
        try:
            with open(path, encoding="utf-8") as fh:
                lines = [ln for ln in fh.read().splitlines()[2:] if ln]  # JSON line + header
            for ln in lines:
                r, length, t = ln.split(",")[:3]
                row = (float(t), float(r), int(length))
                if not all(math.isfinite(v) for v in row) or row[2] < 0:
                    raise ValueError(f"row {ln[:40]!r}")
                rows.append(row)
        except (OSError, UnicodeDecodeError, ValueError) as exc:
            raise corrupt(path, what, RUN_REBUILD, f"{type(exc).__name__}: {exc}") from exc
    rows.sort()
    return rows


def plot_learning_curve(run_dir: str, out_png: str) -> None:
    """Episode return against cumulative env steps, with a running mean and evaluations."""
    _, ext = os.path.splitext(out_png)
    if ext.lower() != ".png":
        raise ValueError(f"learning curve file must end in .png, got {out_png!r}")
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    rows = monitor_episodes(run_dir)
    steps = np.cumsum([r[2] for r in rows])
    returns = np.array([r[1] for r in rows])
    fig, ax = plt.subplots(figsize=(6, 3.5))
    ax.plot(steps, returns, ".", alpha=0.35, label="training episodes")
    w = min(10, len(returns))
    if w > 1:
        run = np.convolve(returns, np.ones(w) / w, mode="valid")
        ax.plot(steps[w - 1 :], run, "-", label=f"running mean ({w})")
    evals = _evaluations(run_dir)
    if evals:
        ax.errorbar(
            [e["timesteps"] for e in evals],
            [e["mean_return"] for e in evals],
            [e["std_return"] for e in evals],
            fmt="s-",
            capsize=3,
            label="evaluation (deterministic)",
        )
    ax.set_xlabel("env steps (decisions)")
    ax.set_ylabel("episode return")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=120)
    plt.close(fig)
    atomic_write_bytes(out_png, buf.getvalue())  # never over a device or FIFO
