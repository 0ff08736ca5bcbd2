"""Finding and reading the datasets of the log-replay env, every problem one ``ArtifactError``.

A dataset is a Minari dataset (``minari.load_dataset`` reads it) written by
``ado-gym dataset`` from per-episode logs (``eval.logs``, format 2). Its id follows
Minari's ``namespace/name-vN`` scheme, ``ado-gym/<course>/<selectors>-v<N>``, e.g.
``ado-gym/proving_ground/mixed-v1``; the version goes up when the recording env or the fields
change. Besides Minari's own fields (observations, actions, rewards, terminations,
truncations, infos; ``env_spec`` is the online env that recorded it) the dataset's
metadata holds an ``ado_gym`` block (``DATASET_FORMAT``, the recording env's settings,
model names and latencies) and every step's ``infos`` the counterfactuals (see
``INFO_FIELDS``).

The metadata is read through ``artifacts.read_json`` (bounded size and nesting) and every
number of the block checked with ``config.check_number`` (``read_settings``) before
anything is sized by it. A missing, foreign or corrupt dataset raises one
``ArtifactError`` that names the file and the command that rebuilds it.
"""

from __future__ import annotations

import dataclasses
import os

import numpy as np

from ado_gym.artifacts import json_type, read_json
from ado_gym.config import check_number, from_dict
from ado_gym.dynamics.library import MAX_MODELS
from ado_gym.envs.config import MAX_CYCLES, RewardConfig
from ado_gym.errors import ArtifactError, ConfigError
from ado_gym.orchestration.competence import MAX_CLUSTERS
from ado_gym.orchestration.latency import MAX_MS

#: Version of the ``ado_gym`` metadata block and of ``INFO_FIELDS``.
DATASET_FORMAT = 1
#: Key of the ado-gym block in a dataset's Minari metadata.
METADATA_KEY = "ado_gym"
#: The folder of the datasets that ship with the package (a Minari datasets root).
SHIPPED_ROOT = os.path.join(os.path.dirname(__file__), "datasets")
#: The dataset ``gym.make("ADOOffroadReplay-v0")`` replays (shipped).
DEFAULT_DATASET = "ado-gym/proving_ground/mixed-v1"
#: Told to the user when a dataset cannot be used (and no recorded command is known).
HOW_TO_REBUILD = "rebuild it with `ado-gym dataset LOGS... --out DIR --id NAME`"

#: Per-step ``infos`` of a dataset: name -> what it holds. n models, K clusters, D =
#: ``decision_every`` control cycles (a shorter last step is padded with -1 / 0 / False).
#: Index 0 is the reset, index t + 1 the step t.
INFO_FIELDS = {
    "errors": "(n,) every model's latest counterfactual error e_i after the step, -1 unscored",
    "latency_ms": "planning latency of the active model per cycle, ms",
    "overhead_ms": "perception + replay overhead per cycle, mean over the step, ms",
    "terrain_class": "terrain class under the robot (index into terrain.classes)",
    "progress_m": "arc length reached along the reference path, m",
    "time_s": "simulated time, s",
    "cycles": "control cycles in the step (D but at the end of an episode)",
    "counterfactual_errors": "(D, n) every model's residual error e on each cycle's window, "
    "-1 without a window",
    "window_terrain": "(D, K) P(k | xi) at each window's start (weights of E_k, V_k), "
    "0 without a window",
    "replayed": "(D, n) bool, the models the online schedule replayed (active + due)",
    "cycle_overhead_ms": "(D,) the charged overhead of each cycle, ms",
}


def resolve_dataset(spec: str | os.PathLike | None) -> str:
    """The data folder (with ``metadata.json``) of a dataset given by id or path.

    ``None`` is ``DEFAULT_DATASET``, shipped. A path may be the dataset's folder or its
    ``data`` folder. An id is looked up under ``MINARI_DATASETS_PATH`` (Minari's local
    root), then among the shipped datasets.

    Raises:
        ArtifactError: no such dataset.
    """
    if spec is None:
        return os.path.join(SHIPPED_ROOT, DEFAULT_DATASET, "data")
    if not isinstance(spec, (str, os.PathLike)) or not os.fspath(spec):
        raise ArtifactError(f"dataset must be a dataset id or a folder, got {spec!r}")
    spec = os.fspath(spec)
    candidates = [spec, os.path.join(spec, "data")]
    if not os.path.isabs(spec):
        roots = [os.environ.get("MINARI_DATASETS_PATH"), SHIPPED_ROOT]
        candidates += [os.path.join(r, spec, "data") for r in roots if r]
    for path in candidates:
        # exists, not isfile: a FIFO or a folder there is refused by name when it is read
        if os.path.exists(os.path.join(path, "metadata.json")):
            return path
    if os.path.isfile(spec):
        raise ArtifactError(
            f"dataset {spec} is a file; give the dataset's folder (it holds data/metadata.json)"
        )
    raise ArtifactError(
        f"dataset {spec} not found: not a folder with data/metadata.json, nor a dataset id "
        f"under MINARI_DATASETS_PATH or {SHIPPED_ROOT}; {HOW_TO_REBUILD}"
    )


def read_metadata(path: str) -> dict:
    """The Minari metadata of the dataset in data folder ``path``, with its ado-gym block.

    Read through ``artifacts.read_json``: a regular file of bounded size and nesting.

    Raises:
        ArtifactError: unreadable JSON, no ado-gym block, or a newer format.
    """
    meta_path = os.path.join(path, "metadata.json")
    meta = read_json(meta_path, "dataset metadata", HOW_TO_REBUILD)
    block = meta.get(METADATA_KEY) if isinstance(meta, dict) else None
    if not isinstance(block, dict):
        raise ArtifactError(
            f"{meta_path} is not an ado-gym dataset (no {METADATA_KEY!r} block in its "
            f"metadata); {HOW_TO_REBUILD}"
        )
    fmt = block.get("format")
    if fmt != DATASET_FORMAT:
        raise ArtifactError(
            f"dataset {meta_path} has format {fmt!r}, this ado-gym reads format "
            f"{DATASET_FORMAT}; {rebuild_hint(block)}"
        )
    return meta


@dataclasses.dataclass(frozen=True)
class RecordingSettings:
    """The recording env's settings, from a dataset's ado-gym block (``read_settings``).

    Attributes:
        model_names: the n models, in action order. n_clusters: K terrain clusters.
        decision_every: D control cycles per step. inactive_every: control cycles between
            replays of an inactive model. control_period_s: one control cycle, s.
        eta: the competence learning rate. speed_limit_gain: c of ``envs.config.speed_limit``.
        model_latency_ms, charged_replay_ms: (n,) float64, each model's planning latency and
            charged replay time per cycle, ms. reward: the recording env's reward weights.
    """

    model_names: tuple
    n_clusters: int
    decision_every: int
    inactive_every: int
    control_period_s: float
    eta: float
    speed_limit_gain: float
    model_latency_ms: np.ndarray
    charged_replay_ms: np.ndarray
    reward: RewardConfig


def read_settings(path: str, block: dict) -> RecordingSettings:
    """The recording env's settings in the ado-gym ``block`` of the dataset at ``path``,
    each checked with ``config.check_number`` before anything is sized by it.

    Raises:
        ArtifactError: a missing key, a value of the wrong JSON type, or a number out of
            range (one line naming the key, the file and the command that rebuilds it).
    """
    fix = rebuild_hint(block)
    what = f"dataset {path}:"
    in_file = {"error": ArtifactError, "where": f"{what} {METADATA_KEY} ", "fix": fix}
    names = json_type(
        block.get("model_names"), f"{METADATA_KEY} model_names", list, path, "dataset", fix
    )
    if not 1 <= len(names) <= MAX_MODELS or not all(isinstance(m, str) for m in names):
        raise ArtifactError(
            f"{what} {METADATA_KEY} model_names must be 1 to {MAX_MODELS} names; {fix}"
        )
    n = len(names)

    def per_model(key: str) -> np.ndarray:
        values = json_type(block.get(key), f"{METADATA_KEY} {key}", list, path, "dataset", fix)
        if len(values) != n:
            raise ArtifactError(
                f"{what} {METADATA_KEY} {key} has {len(values)} values for {n} models; {fix}"
            )
        return np.array(
            [check_number(f"{key}[{i}]", v, 0.0, MAX_MS, **in_file) for i, v in enumerate(values)]
        )

    try:
        reward = from_dict(RewardConfig, block.get("reward"))
    except ConfigError as exc:
        raise ArtifactError(f"{what} {METADATA_KEY} reward: {exc}; {fix}") from None
    cycles = {"low": 1, "high": MAX_CYCLES, "integer": True, **in_file}
    return RecordingSettings(
        model_names=tuple(names),
        n_clusters=check_number(
            "n_clusters", block.get("n_clusters"), 1, MAX_CLUSTERS, integer=True, **in_file
        ),
        decision_every=check_number("decision_every", block.get("decision_every"), **cycles),
        inactive_every=check_number("inactive_every", block.get("inactive_every"), **cycles),
        control_period_s=check_number(
            "control_period_s", block.get("control_period_s"), 0.0, low_open=True, **in_file
        ),
        eta=check_number("eta", block.get("eta"), 0.0, 1.0, low_open=True, **in_file),
        speed_limit_gain=check_number(
            "speed_limit_gain", block.get("speed_limit_gain"), 0.0, **in_file
        ),
        model_latency_ms=per_model("model_latency_ms"),
        charged_replay_ms=per_model("charged_replay_ms"),
        reward=reward,
    )


def rebuild_hint(block: dict) -> str:
    """What to do about an unusable dataset: rerun the command that made it, if known."""
    command = block.get("command") if isinstance(block, dict) else None
    if isinstance(command, str) and command:
        return f"rebuild it with `{command}`"
    return HOW_TO_REBUILD


def read_episodes(path: str, meta: dict) -> tuple[list[dict], list[dict]]:
    """(episodes, episode metadata) through Minari; any failure is an ``ArtifactError``."""
    block = meta[METADATA_KEY]
    try:
        import minari
    except ImportError as exc:  # pragma: no cover - a dependency
        raise ArtifactError(
            f"reading dataset {path} needs minari[hdf5]: pip install 'minari[hdf5]'"
        ) from exc
    try:
        ds = minari.MinariDataset(path)
        episodes = [
            {
                "observations": e.observations,
                "actions": np.asarray(e.actions),
                "rewards": np.asarray(e.rewards),
                "terminations": np.asarray(e.terminations),
                "truncations": np.asarray(e.truncations),
                "infos": e.infos,
            }
            for e in ds.iterate_episodes()
        ]
        episode_meta = list(ds.storage.get_episode_metadata(range(ds.total_episodes)))
    except Exception as exc:  # noqa: BLE001 - h5py, minari and numpy raise anything here
        text = " ".join(str(exc).split())[:200]
        raise ArtifactError(
            f"dataset {path} is corrupt or unreadable ({type(exc).__name__}: {text}); "
            f"{rebuild_hint(block)}"
        ) from exc
    if not episodes:
        raise ArtifactError(f"dataset {path} has no episodes; {rebuild_hint(block)}")
    return episodes, episode_meta


def episode_field(ep: dict, group: str, key: str, shape: tuple, where: str, fix: str, kind="fiub"):
    """``ep[group][key]`` as an array of ``shape`` (None: free), else an ``ArtifactError``."""
    try:
        a = np.asarray(ep[group][key]) if key else np.asarray(ep[group])
    except (KeyError, TypeError):
        raise ArtifactError(f"{where} has no {group}/{key}; {fix}") from None
    if (
        a.dtype.kind not in kind
        or a.ndim != len(shape)
        or any(s is not None and s != d for s, d in zip(shape, a.shape, strict=True))
    ):
        want = tuple("*" if s is None else s for s in shape)
        name = f"{group}/{key}" if key else group
        raise ArtifactError(
            f"{where}: {name} has shape {a.shape} {a.dtype}, expected {want}; {fix}"
        )
    return a
