"""Per-episode logs: what a selector saw and did, step by step, as compressed ``.npz``.

One file per (selector, seed). Arrays per decision step t (T rows) hold the
observation *before* the decision and what happened during the step:

- ``competence`` (T, 3n), ``competence_map`` (T, 2nK), ``terrain_now`` (T, K),
  ``terrain_ahead`` (T, K), ``vehicle`` (T, 8): the observation (see ``ADOOffroadEnv``);
- ``action`` (T,) model used; ``errors`` (T, n) every model's latest counterfactual
  error e_i after the step (-1 = not scored yet); ``reward`` (T,);
- ``latency_ms`` (T,) planning latency of the active model per cycle; ``overhead_ms``
  (T,) perception + replay overhead per cycle; ``terrain_class`` (T,) class under the
  robot; ``progress_m`` (T,) arc length reached; ``time_s`` (T,) simulated time.

Per control cycle c (C rows): ``states`` (C, 12) at cycle start, ``controls`` (C, 2)
executed, ``cycle_model`` (C,) model used. Constants: ``model_latency_ms`` (n,) each
model's nominal latency per cycle, ``model_names`` (n,), ``replay_ms`` (n,) the charged
cost of replaying each model on one window and ``inactive_every`` (the replay schedule;
with them the sweep charges each choice its own overhead). ``meta`` is a JSON string:
env id, env kwargs, selector, seed, the course driven (``course``, its name, and
``course_seed``, the seed of a course drawn per reset, null for a fixed one: with
``terrain.courses.make_course`` they rebuild it), episode metrics.

Joint-action logs add ``budget`` (T,) the budget index of each decision, ``budgets``
(B, 2) the (K, H) pairs and ``budget_latency_ms`` (B, n) each pair's nominal latency
(``model_latency_ms`` is then the reference budget's).

Format 2 (``format_version``; files without it are format 1) adds what the log-replay
env (``envs.replay``) needs to recompute the competence for another choice of models:
per control cycle ``cycle_errors`` (C, n) every model's residual error on the cycle's
window (-1, the env's ``UNSCORED``, where not replayed or before the first full window;
every model where the env ran with ``counterfactuals=True``, as the batch runs do),
``cycle_replayed`` (C, n) bool the models the schedule replayed, ``cycle_p_start``
(C, K) P(k | xi) at the window start (all 0 without a window) and
``cycle_overhead_ms`` (C,); ``start_progress_m``,
``start_time_s`` and ``start_terrain_class`` at the reset; and the observation after the
last decision, ``final_competence``, ``final_competence_map``, ``final_terrain_now``,
``final_terrain_ahead``, ``final_vehicle``. Readers of format 1 logs are unaffected.

Files are written atomically and read without pickle; a file that cannot be read
raises ``LogError`` naming it.
"""

from __future__ import annotations

import io
import json

import numpy as np

import ado_gym
from ado_gym.artifacts import check_array, json_field, json_type, read_npz
from ado_gym.envs.config import EnvConfig
from ado_gym.errors import ArtifactError
from ado_gym.io import atomic_write_bytes
from ado_gym.orchestration.latency import LatencyModel

#: Arrays every log has (``read_log`` checks them).
STEP_KEYS = (
    "competence",
    "competence_map",
    "terrain_now",
    "terrain_ahead",
    "vehicle",
    "action",
    "errors",
    "reward",
    "latency_ms",
    "overhead_ms",
    "terrain_class",
    "progress_m",
    "time_s",
)
CYCLE_KEYS = ("states", "controls", "cycle_model")
CONST_KEYS = ("model_latency_ms", "model_names")
#: The format ``LogRecorder`` writes (``format_version``; logs without it are format 1).
LOG_FORMAT = 2
#: Per-cycle arrays of format 2: (width, None: one value per cycle; least value).
CYCLE_KEYS_V2 = {
    "cycle_errors": ("n", -1.0),  # -1: not replayed (the env's UNSCORED)
    "cycle_replayed": ("n", None),
    "cycle_p_start": ("k", 0.0),
    "cycle_overhead_ms": (None, 0.0),
}
#: JSON types of the meta keys readers use, checked where present (``metrics`` always):
#: a log's meta is data from a file, so a list where an object belongs ends in a
#: ``LogError``, not a ``TypeError`` deep in a command.
META_TYPES = {
    "env_id": str,
    "selector": str,
    "selector_identity": str,
    "course": str,
    "course_seed": (int, type(None)),
    "seed": int,
    "env_kwargs": dict,
    "options": dict,
    "metrics": dict,
}
#: Observation keys of the log (``final_<key>``: the one after the last decision).
OBS_KEYS = ("competence", "competence_map", "terrain_now", "terrain_ahead", "vehicle")


#: A log file is missing, corrupt or incomplete (the name is kept for callers; it is the
#: project's ``ArtifactError``).
LogError = ArtifactError
#: Told to the user whenever a log cannot be used.
HOW_TO_REBUILD = "delete it and rerun the command to record it again"


class LogRecorder:
    """Collects one episode's arrays step by step (used by ``runner.run_episode``)."""

    def __init__(
        self,
        model_latency_ms,
        model_names,
        replay_ms=None,
        inactive_every: int = 5,
        budgets=None,
        budget_latency_ms=None,
    ) -> None:
        self.rows: dict[str, list] = {k: [] for k in STEP_KEYS + CYCLE_KEYS + tuple(CYCLE_KEYS_V2)}
        self.budgets = None if budgets is None else np.asarray(budgets, np.int64).reshape(-1, 2)
        if self.budgets is not None:
            self.rows["budget"] = []
            self.budget_latency_ms = (
                np.zeros((len(self.budgets), len(model_names)))
                if budget_latency_ms is None
                else np.asarray(budget_latency_ms, np.float64)
            )
        self.start = {"start_progress_m": 0.0, "start_time_s": 0.0, "start_terrain_class": -1}
        self.final: dict[str, np.ndarray] = {}
        self.model_latency_ms = np.asarray(model_latency_ms, np.float64)
        self.model_names = np.asarray(model_names, dtype=str)
        self.replay_ms = (
            np.zeros(len(self.model_names))
            if replay_ms is None
            else np.asarray(replay_ms, np.float64)
        )
        self.inactive_every = int(inactive_every)

    def begin(self, info: dict) -> None:
        """The reset's ``info``: where the episode starts (progress, time, terrain)."""
        self.start = {
            "start_progress_m": float(info["progress_m"]),
            "start_time_s": float(info["time_s"]),
            "start_terrain_class": int(info["terrain_class"]),
        }

    def add(
        self, obs: dict, action: int, reward: float, info: dict, next_obs: dict | None = None
    ) -> None:
        """One decision: ``obs`` before it, ``info`` and ``next_obs`` after it."""
        r = self.rows
        for key in OBS_KEYS:
            r[key].append(np.asarray(obs[key], np.float32))
        if next_obs is not None:
            self.final = {f"final_{k}": np.asarray(next_obs[k], np.float32) for k in OBS_KEYS}
        r["action"].append(int(action))
        if self.budgets is not None:
            r["budget"].append(int(info["active_budget"]))
        r["errors"].append(np.asarray(info["errors"], np.float64))
        r["reward"].append(float(reward))
        r["latency_ms"].append(float(info["latency_ms"]))
        r["overhead_ms"].append(float(info["overhead_ms"]))
        r["terrain_class"].append(int(info["terrain_class"]))
        r["progress_m"].append(float(info["progress_m"]))
        r["time_s"].append(float(info["time_s"]))
        states = np.asarray(info["cycle_states"], np.float32)
        r["states"].extend(states)
        r["controls"].extend(np.asarray(info["cycle_controls"], np.float32))
        r["cycle_model"].extend([int(action)] * len(states))
        for key in CYCLE_KEYS_V2:
            if key in info:
                r[key].extend(np.asarray(info[key]))

    def arrays(self) -> dict[str, np.ndarray]:
        out = {}
        for key, rows in self.rows.items():
            if key in ("states", "controls"):
                width = 12 if key == "states" else 2
                out[key] = np.stack(rows) if rows else np.zeros((0, width), np.float32)
            elif key in CYCLE_KEYS_V2:
                if len(rows) == len(self.rows["states"]) and rows:  # an env that reports them
                    out[key] = np.stack(rows)
            else:
                out[key] = np.asarray(rows)
        out["model_latency_ms"] = self.model_latency_ms
        out["model_names"] = self.model_names
        out["replay_ms"] = self.replay_ms
        out["inactive_every"] = np.asarray(self.inactive_every)
        if self.budgets is not None:
            out["budgets"] = self.budgets
            out["budget_latency_ms"] = self.budget_latency_ms
        out["format_version"] = np.asarray(LOG_FORMAT)
        out.update({k: np.asarray(v) for k, v in self.start.items()})
        out.update(self.final)
        return out


def with_replay_costs(arrays: dict, meta: dict) -> dict:
    """``arrays`` with ``replay_ms`` and ``inactive_every``, rebuilt from the env settings in
    ``meta`` for logs recorded before they were stored (same profile, same schedule)."""
    if "replay_ms" in arrays:
        return arrays

    base = ado_gym.ENV_SPECS.get(meta.get("env_id"), {})
    cfg = EnvConfig.from_kwargs(**{**base, **meta.get("env_kwargs", {})})
    names = [str(n) for n in arrays["model_names"]]
    replay = LatencyModel(cfg.latency, names).replay_s
    return {
        **arrays,
        "replay_ms": 1000 * np.asarray(replay),
        "inactive_every": np.asarray(cfg.inactive_every),
    }


def encode_log(arrays: dict, meta: dict) -> bytes:
    """The bytes of a log file: ``arrays`` and ``meta`` (JSON-able) as a compressed ``.npz``.

    Workers encode, the batch driver writes: the bytes travel to it from any node.
    """
    buf = io.BytesIO()
    np.savez_compressed(buf, meta=np.asarray(json.dumps(meta)), **arrays)
    return buf.getvalue()


def write_log(path: str, arrays: dict, meta: dict) -> None:
    """Write ``arrays`` and ``meta`` (JSON-able) to ``path`` atomically."""
    atomic_write_bytes(path, encode_log(arrays, meta))


def read_log(path: str) -> tuple[dict[str, np.ndarray], dict]:
    """(arrays, meta) of a log.

    Raises:
        LogError: the file is missing, corrupt (zip, CRC, JSON), incomplete, or has
            arrays of inconsistent lengths, non-numeric or non-finite values.
    """
    what = "log"
    arrays = read_npz(path, what, HOW_TO_REBUILD)
    meta = json_field(arrays, "meta", path, what, HOW_TO_REBUILD)
    del arrays["meta"]
    missing = [k for k in STEP_KEYS + CYCLE_KEYS + CONST_KEYS if k not in arrays]
    if missing or not isinstance(meta, dict) or "metrics" not in meta:
        raise LogError(
            f"log {path} is incomplete (missing {missing or ['meta.metrics']}); "
            "delete it and rerun the command"
        )
    check_meta(meta, path)
    step_keys = STEP_KEYS + (("budget",) if "budget" in arrays else ())
    lengths = {k: len(arrays[k]) if arrays[k].ndim else -1 for k in step_keys}
    if len(set(lengths.values())) != 1:
        raise LogError(
            f"log {path} has step arrays of different lengths {lengths}; {HOW_TO_REBUILD}"
        )
    cycles = len(arrays["states"]) if arrays["states"].ndim else -1
    for key in step_keys + CYCLE_KEYS:
        width = {"states": 12, "controls": 2}.get(key)
        shape = (cycles, width) if width else None
        if key in CYCLE_KEYS and not width:
            shape = (cycles,)
        check_array(arrays[key], key, path, what, HOW_TO_REBUILD, shape, kind="fiub")
    _check_constants(arrays, path)
    if log_format(arrays) >= 2:
        _check_format_2(arrays, path, cycles)
    return arrays, meta


#: Scalars a log may hold: (dtype kinds allowed, least value).
SCALAR_KEYS = {
    "format_version": ("iu", 1),
    "inactive_every": ("iu", 1),
    "start_terrain_class": ("iu", None),
    "start_progress_m": ("fiu", None),
    "start_time_s": ("fiu", None),
}


def _check_constants(arrays: dict, path: str) -> None:
    """The per-model constants (one entry per ``model_names`` entry) and the scalars of
    ``SCALAR_KEYS`` where present: a file's shapes, checked before ``len`` or ``float``."""
    what = "log"
    names = check_array(
        arrays["model_names"], "model_names", path, what, HOW_TO_REBUILD, (None,), kind="US"
    )
    n = len(names)
    for key in ("model_latency_ms", "replay_ms"):
        if key in arrays:
            check_array(arrays[key], key, path, what, HOW_TO_REBUILD, (n,), kind="fiu", low=0.0)
    for key, (kind, low) in SCALAR_KEYS.items():
        if key in arrays:
            check_array(arrays[key], key, path, what, HOW_TO_REBUILD, (), kind=kind, low=low)


def check_meta(meta: dict, path: str) -> dict:
    """``meta`` if each key of ``META_TYPES`` it has is of its JSON type and every metric
    is a scalar (number, bool, string or null), else a ``LogError`` naming the key."""
    for key, kind in META_TYPES.items():
        if key in meta:
            json_type(meta[key], f"meta.{key}", kind, path, "log", HOW_TO_REBUILD)
    for key, value in meta["metrics"].items():
        if value is not None:
            json_type(
                value, f"meta.metrics.{key}", (int, float, bool, str), path, "log", HOW_TO_REBUILD
            )
    return meta


def require_meta(meta: dict, path: str, *keys: str) -> dict:
    """``meta`` if it has ``keys`` (a command that needs a log's selector or course checks
    it here), else a ``LogError`` naming the first missing one."""
    for key in keys:
        if key not in meta:
            raise LogError(f"log {path} has no meta.{key}; {HOW_TO_REBUILD}")
    return meta


def require_metrics(metas, where: str, keys=None) -> None:
    """Check that every meta of ``metas`` has ``metrics`` holding each key of ``keys`` as a
    number or a bool (what a command that averages them needs); else a ``LogError`` naming
    the log by ``where`` (its file or folder), selector and seed, and the key.

    ``keys`` defaults to the metrics the summary tables and statistics average (the
    sources of ``eval.metrics.COLUMNS``)."""
    if keys is None:
        from ado_gym.eval.metrics import COLUMNS

        keys = sorted({src for _, src, _ in COLUMNS})
    for meta in metas:
        for key in keys:
            value = meta["metrics"].get(key)
            if value is None or isinstance(value, str):
                found = "missing" if key not in meta["metrics"] else f"{value!r}"[:40]
                raise LogError(
                    f"a log under {where} (selector {str(meta.get('selector'))[:60]!r}, seed "
                    f"{meta.get('seed')!r}) has meta.metrics.{key} {found}, not a number; "
                    f"{HOW_TO_REBUILD}"
                )


def log_format(arrays: dict) -> int:
    """The format of a log's arrays: ``format_version``, 1 for logs without it."""
    return int(arrays["format_version"]) if "format_version" in arrays else 1


def _check_format_2(arrays: dict, path: str, cycles: int) -> None:
    """The per-cycle arrays of format 2, where present, and the final observation."""
    what = "log"
    n = len(arrays["model_names"])
    k = arrays["terrain_now"].shape[-1] if arrays["terrain_now"].ndim == 2 else None
    for key, (width, low) in CYCLE_KEYS_V2.items():
        if key not in arrays:
            continue
        shape = (cycles,) if width is None else (cycles, n if width == "n" else k)
        check_array(arrays[key], key, path, what, HOW_TO_REBUILD, shape, kind="fb", low=low)
    for key in OBS_KEYS:
        if f"final_{key}" in arrays:
            width = arrays[key].shape[-1] if arrays[key].ndim == 2 else None
            check_array(
                arrays[f"final_{key}"], f"final_{key}", path, what, HOW_TO_REBUILD, (width,)
            )
