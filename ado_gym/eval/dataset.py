"""``ado-gym dataset``: per-episode logs -> a Minari dataset for offline RL and the replay env.

One Minari episode per log (format 2, recorded with every model replayed on every
window, as ``ado-gym compare`` records them). Per episode of T decisions:

- ``observations``: the env's ``Dict`` observation, T + 1 of them (the last after the
  final decision); ``actions`` (T,) the model the recorded selector chose; ``rewards``,
  ``terminations``, ``truncations`` (T,) as the online env returned them;
- ``infos``: ``envs.dataset_reader.INFO_FIELDS``, T + 1 rows (row 0 is the reset): every
  model's counterfactual error on every control cycle's window, the window's terrain
  responsibilities, the replay schedule, latency, overhead, terrain class, progress and
  time (the per-cycle states and controls stay in the logs);
- episode metadata: selector, seed, course, outcome, success, failure, return, the log.

The dataset's metadata holds Minari's fields (``env_spec`` and ``eval_env_spec``: the
online env that recorded it) and an ``ado_gym`` block: the format, the recording env's
id, kwargs and the settings the replay needs (``decision_every``, ``inactive_every``,
``eta``, ``speed_limit_gain``, reward weights, each model's latency and charged replay
cost), the selectors and seeds, and the command that made it.

The dataset is built in a temp folder beside its destination and moved into place with
one rename: an interrupted run leaves nothing behind. Datasets are immutable, as
Minari's are: an existing id is refused (give a new version, ``-v1``, or delete it).
"""

from __future__ import annotations

import contextlib
import dataclasses
import json
import os
import shutil
import tempfile
import warnings

import numpy as np

import ado_gym
from ado_gym.config import SimConfig
from ado_gym.envs.ado_offroad import FAILURES, TERMINAL_OUTCOMES
from ado_gym.envs.config import EnvConfig
from ado_gym.envs.dataset_reader import DATASET_FORMAT, METADATA_KEY
from ado_gym.envs.observation import UNSCORED, observation_space
from ado_gym.errors import ArtifactError, ConfigError
from ado_gym.eval.logs import (
    CYCLE_KEYS_V2,
    OBS_KEYS,
    LogError,
    log_format,
    read_log,
    require_meta,
)
from ado_gym.eval.sweep.files import log_paths
from ado_gym.io import TMP_PREFIX, holds_out_lock
from ado_gym.orchestration.latency import latency_mode

#: How to record logs that a dataset can be made of.
HOW_TO_RECORD = (
    "record them with `ado-gym compare --env ENV --selectors ... --out DIR` (a log of "
    "an older format: delete it and rerun)"
)


def check_dataset_id(dataset_id: str) -> str:
    """``dataset_id`` if it follows Minari's ``(namespace/)name-vN`` scheme.

    Raises:
        ConfigError: a malformed id, naming the scheme.
    """
    from minari.dataset.minari_dataset import parse_dataset_id

    try:
        if not isinstance(dataset_id, str) or "-v" not in dataset_id:
            raise ValueError(dataset_id)
        parse_dataset_id(dataset_id)
    except (ValueError, TypeError):
        raise ConfigError(
            f"--id {dataset_id!r} is not a Minari dataset id: use namespace/name-vN, "
            "e.g. ado-gym/proving_ground/mixed-v1"
        ) from None
    return dataset_id


def _episode_cycles(arrays: dict, decision_every: int, path: str) -> np.ndarray:
    """(T,) control cycles per decision: ``decision_every``, fewer only in the last one."""
    T, C = len(arrays["action"]), len(arrays["states"])
    last = C - decision_every * (T - 1)
    if not 1 <= last <= decision_every:
        raise LogError(
            f"log {path}: {C} control cycles do not fit {T} decisions of {decision_every}; "
            "delete it and rerun the command to record it again"
        )
    return np.array([decision_every] * (T - 1) + [last])


def _pad(rows: np.ndarray, cycles: np.ndarray, D: int, fill) -> np.ndarray:
    """Per-cycle ``rows`` (C, ...) -> (T + 1, D, ...) per step, row 0 (the reset) empty."""
    out = np.full((len(cycles) + 1, D, *rows.shape[1:]), fill, dtype=rows.dtype)
    start = 0
    for t, d in enumerate(cycles):
        out[t + 1, :d] = rows[start : start + d]
        start += d
    return out


#: The state at the reset, which every format 2 log holds (``logs.LogRecorder``).
START_KEYS = ("start_terrain_class", "start_progress_m", "start_time_s")


def episode_buffer(arrays: dict, meta: dict, decision_every: int, path: str):
    """One log as a Minari ``EpisodeBuffer`` and its episode metadata.

    Raises:
        LogError: a format 1 log, or one without every model's counterfactual errors.
    """
    from minari.data_collector import EpisodeBuffer

    needed = (*CYCLE_KEYS_V2, *(f"final_{k}" for k in OBS_KEYS), *START_KEYS)
    missing = [k for k in needed if k not in arrays]
    if log_format(arrays) < 2 or missing:
        raise LogError(
            f"log {path} has format {log_format(arrays)} without {missing or 'counterfactuals'}"
            f"; a dataset needs format 2 logs: {HOW_TO_RECORD}"
        )
    has_window = arrays["cycle_p_start"].sum(axis=1) > 0
    if (arrays["cycle_errors"][has_window] < 0).any():
        raise LogError(
            f"log {path} lacks some model's counterfactual error on a window (recorded "
            f"without counterfactuals=True); {HOW_TO_RECORD}"
        )
    actions = arrays["action"].astype(np.int64)
    T, n = len(actions), len(arrays["model_names"])
    cycles = _episode_cycles(arrays, decision_every, path)
    D = decision_every
    obs = {
        k: np.concatenate([arrays[k], arrays[f"final_{k}"][None]]).astype(np.float32)
        for k in OBS_KEYS
    }
    active = np.zeros((T + 1, n), np.float32)
    active[np.arange(T + 1), np.concatenate([[0], actions])] = 1.0  # reset: model 0
    obs["active_model"] = active

    def with_start(key: str, start) -> np.ndarray:
        return np.concatenate([[start], arrays[key]])

    infos = {
        "errors": np.concatenate([np.full((1, n), UNSCORED), arrays["errors"]]),
        "latency_ms": with_start("latency_ms", 0.0),
        "overhead_ms": with_start("overhead_ms", 0.0),
        "terrain_class": with_start("terrain_class", int(arrays["start_terrain_class"])),
        "progress_m": with_start("progress_m", float(arrays["start_progress_m"])),
        "time_s": with_start("time_s", float(arrays["start_time_s"])),
        "cycles": np.concatenate([[0], cycles]),
        "counterfactual_errors": _pad(arrays["cycle_errors"], cycles, D, UNSCORED),
        "window_terrain": _pad(arrays["cycle_p_start"], cycles, D, 0.0),
        "replayed": _pad(arrays["cycle_replayed"].astype(bool), cycles, D, False),
        "cycle_overhead_ms": _pad(arrays["cycle_overhead_ms"], cycles, D, 0.0),
    }
    metrics = meta["metrics"]
    outcome = str(metrics.get("outcome"))
    end = np.zeros(T, bool)
    end[-1] = True
    terminal = outcome in TERMINAL_OUTCOMES
    buffer = EpisodeBuffer(
        seed=int(meta.get("seed", 0)),
        observations=obs,
        actions=actions,
        rewards=arrays["reward"].astype(np.float64),
        terminations=end & terminal,
        truncations=end & (not terminal),  # stuck, timeout, or the recording's step limit
        infos=infos,
    )
    episode_meta = {
        "selector": str(meta.get("selector", "")),
        "course": str(meta.get("course", "")),
        "outcome": outcome,
        "success": bool(outcome == "success"),
        "failure": bool(outcome in FAILURES),
        "return": float(metrics.get("return", float(np.sum(arrays["reward"])))),
        "log": os.path.basename(os.path.dirname(path)) + "/" + os.path.basename(path),
    }
    return buffer, episode_meta


#: Env kwargs that say which course an episode drove rather than how the env is set up:
#: episodes of one split's courses (a board's training courses) are one setting.
PER_EPISODE_KWARGS = ("course_seed",)


def _env_settings(read: list, paths: list) -> tuple[str, dict, EnvConfig]:
    """The one env setting of all logs: (env id, kwargs, resolved config); the kwargs
    leave out ``PER_EPISODE_KWARGS``.

    Raises:
        ArtifactError: logs of different settings, from a competence prior, or with
            measured latencies (not reproducible per model).
    """
    groups = {}
    for (_, meta), path in zip(read, paths, strict=True):
        kwargs = meta.get("env_kwargs", {})
        if isinstance(kwargs, dict):
            kwargs = {k: v for k, v in kwargs.items() if k not in PER_EPISODE_KWARGS}
        key = json.dumps([meta.get("env_id"), kwargs], sort_keys=True)
        groups.setdefault(key, path)
        if meta.get("options", {}).get("competence_prior"):
            raise ArtifactError(
                f"log {path} starts from a competence prior; the replay env starts from an "
                "empty map: make datasets of logs recorded without competence_prior"
            )
    if len(groups) > 1:
        a, b = list(groups.values())[:2]
        raise ArtifactError(
            f"logs {a} and {b} come from different env settings (id or kwargs); one "
            "dataset holds one setting"
        )
    env_id, kwargs = json.loads(next(iter(groups)))
    if env_id not in ado_gym.ENV_SPECS:
        raise ArtifactError(f"log {paths[0]} was recorded on unknown env {env_id!r}")
    cfg = EnvConfig.from_kwargs(**{**ado_gym.ENV_SPECS[env_id], **kwargs})
    if not latency_mode(cfg.latency).reproducible or cfg.competence_prior:
        raise ArtifactError(
            f"logs such as {paths[0]} use latency=measured or a competence_prior: the "
            "replay needs every model's latency and an empty start (record with "
            "latency=jetson or profile:PATH)"
        )
    return env_id, kwargs, cfg


def _env_spec(env_id: str, kwargs: dict):
    """The Gymnasium ``EnvSpec`` of the recording env (Minari's ``env_spec``)."""
    import gymnasium as gym

    spec = gym.spec(env_id)
    return dataclasses.replace(spec, kwargs={**spec.kwargs, **kwargs})


@contextlib.contextmanager
def _minari_root(root: str):
    """Minari writes under ``MINARI_DATASETS_PATH``: point it at ``root`` meanwhile."""
    old = os.environ.get("MINARI_DATASETS_PATH")
    os.environ["MINARI_DATASETS_PATH"] = root
    try:
        yield
    finally:
        if old is None:
            del os.environ["MINARI_DATASETS_PATH"]
        else:
            os.environ["MINARI_DATASETS_PATH"] = old


@holds_out_lock("another ado-gym dataset")
def write_dataset(
    logs,
    out: str,
    dataset_id: str,
    *,
    description: str | None = None,
    command: str | None = None,
) -> str:
    """Make the Minari dataset ``dataset_id`` under the datasets root ``out``.

    Args:
        logs: log files or folders of logs (searched recursively).
        out: a Minari datasets root (``MINARI_DATASETS_PATH=out`` then finds the id).
        dataset_id: ``namespace/name-vN``, e.g. ``ado-gym/proving_ground/mixed-v1``.
        description: the dataset's description (default: says what recorded it).
        command: the command line that made it, kept in the metadata.

    Returns:
        The dataset's folder, ``out/<dataset_id>``.

    Raises:
        ConfigError, ArtifactError: a malformed id, an existing dataset, no logs,
            unreadable or unsuitable logs (the message names the log).
    """
    import minari

    check_dataset_id(dataset_id)
    out = os.path.abspath(out)  # minari resolves paths under its root
    dest = os.path.join(out, dataset_id)
    if os.path.exists(dest):
        raise ConfigError(
            f"dataset {dest} exists; datasets are immutable: give a new version "
            "(-v1, ...) or delete it"
        )
    paths = log_paths(logs)
    if not paths:
        raise ArtifactError(f"no logs in {' '.join(map(str, logs))}; {HOW_TO_RECORD}")
    # every episode is labelled by its selector and seed in the dataset's metadata
    read = [read_log(p) for p in paths]
    for (_, meta), path in zip(read, paths, strict=True):
        require_meta(meta, path, "selector", "seed")
    env_id, kwargs, cfg = _env_settings(read, paths)
    buffers, episode_meta = [], []
    for (arrays, meta), path in zip(read, paths, strict=True):
        buffer, em = episode_buffer(arrays, meta, cfg.decision_every, path)
        buffers.append(buffer)
        episode_meta.append(em)
    arrays0 = read[0][0]
    n = len(arrays0["model_names"])
    k = arrays0["terrain_now"].shape[1]
    charged = (
        np.zeros(n)
        if not latency_mode(cfg.latency).charges_overhead
        else np.asarray(arrays0["replay_ms"])
    )
    selectors = sorted({em["selector"] for em in episode_meta})
    block = {
        "format": DATASET_FORMAT,
        "env_id": env_id,
        "env_kwargs": kwargs,
        "model_names": [str(m) for m in arrays0["model_names"]],
        "model_latency_ms": [float(v) for v in arrays0["model_latency_ms"]],
        "charged_replay_ms": [float(v) for v in charged],
        "n_clusters": int(k),
        "decision_every": cfg.decision_every,
        "inactive_every": cfg.inactive_every,
        "control_period_s": SimConfig().control_period,
        "eta": cfg.eta,
        "speed_limit_gain": cfg.speed_limit_gain,
        "reward": dataclasses.asdict(cfg.reward),
        "selectors": selectors,
        "seeds": sorted({int(m["seed"]) for _, m in read}),
        "logs": len(paths),
        "ado_gym_version": ado_gym.__version__,
        "command": command,
    }
    spec = _env_spec(env_id, kwargs)
    text = description or (
        f"{len(paths)} episodes of {', '.join(selectors)} on {env_id} ({cfg.course}), with "
        "every model's counterfactual error on every control cycle's window"
    )
    os.makedirs(out, exist_ok=True)
    tmp = tempfile.mkdtemp(prefix=TMP_PREFIX, suffix="-dataset", dir=out)
    try:
        with _minari_root(tmp), warnings.catch_warnings():
            # minari asks for an e-mail and a permalink; the command is in the metadata
            warnings.filterwarnings("ignore", message=".*(author_email|code_permalink).*")
            dataset = minari.create_dataset_from_buffers(
                dataset_id,
                buffers,
                env=spec,
                eval_env=spec,
                algorithm_name=f"recorded selectors: {', '.join(selectors)}",
                author="ado-gym",
                description=text,
                observation_space=observation_space(n, k),
                action_space=_action_space(n),
            )
            dataset.storage.update_episode_metadata(episode_meta)
            dataset.storage.update_metadata({METADATA_KEY: block})
        _move_into(tmp, out, dataset_id)
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    return dest


def _action_space(n: int):
    from gymnasium import spaces

    return spaces.Discrete(n)


def _move_into(tmp: str, out: str, dataset_id: str) -> None:
    """Rename the finished dataset from the temp root into ``out``, with the namespace
    metadata files Minari keeps at each level (those already in ``out`` are kept)."""
    parts = dataset_id.split("/")
    for depth in range(1, len(parts)):
        rel = os.path.join(*parts[:depth], "namespace_metadata.json")
        src, dst = os.path.join(tmp, rel), os.path.join(out, rel)
        if os.path.exists(src) and not os.path.exists(dst):
            os.makedirs(os.path.dirname(dst), exist_ok=True)
            shutil.copyfile(src, dst)
    dest = os.path.join(out, dataset_id)
    os.makedirs(os.path.dirname(dest), exist_ok=True)
    os.rename(os.path.join(tmp, dataset_id), dest)
