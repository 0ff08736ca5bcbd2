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
env id, env kwargs, selector, seed, episode metrics.

Joint-action logs add ``budget`` (T,) the budget index of each decision, ``budgets``
(B, 2) the (K, H) pairs and ``budget_latency_ms`` (B, n) each pair's nominal latency
(``model_latency_ms`` is then the reference budget's).

Files are written atomically and read without pickle; a file that cannot be read
raises ``LogError`` naming it.
"""

from __future__ import annotations

import io
import json

import numpy as np

import ado_gym
from ado_gym.artifacts import check_array, json_field, read_npz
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
        self.rows: dict[str, list] = {k: [] for k in STEP_KEYS + CYCLE_KEYS}
        self.budgets = None if budgets is None else np.asarray(budgets, np.int64).reshape(-1, 2)
        if self.budgets is not None:
            self.rows["budget"] = []
            self.budget_latency_ms = (
                np.zeros((len(self.budgets), len(model_names)))
                if budget_latency_ms is None
                else np.asarray(budget_latency_ms, np.float64)
            )
        self.model_latency_ms = np.asarray(model_latency_ms, np.float64)
        self.model_names = np.asarray(model_names, dtype=str)
        self.replay_ms = (
            np.zeros(len(self.model_names))
            if replay_ms is None
            else np.asarray(replay_ms, np.float64)
        )
        self.inactive_every = int(inactive_every)

    def add(self, obs: dict, action: int, reward: float, info: dict) -> None:
        """One decision: ``obs`` before it, ``info`` after it."""
        r = self.rows
        for key in ("competence", "competence_map", "terrain_now", "terrain_ahead", "vehicle"):
            r[key].append(np.asarray(obs[key], np.float32))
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

    def arrays(self) -> dict[str, np.ndarray]:
        out = {}
        for key, rows in self.rows.items():
            if key in ("states", "controls"):
                width = 12 if key == "states" else 2
                out[key] = np.stack(rows) if rows else np.zeros((0, width), np.float32)
            else:
                out[key] = np.asarray(rows)
        out["model_latency_ms"] = self.model_latency_ms
        out["model_names"] = self.model_names
        out["replay_ms"] = self.replay_ms
        out["inactive_every"] = np.asarray(self.inactive_every)
        if self.budgets is not None:
            out["budgets"] = self.budgets
            out["budget_latency_ms"] = self.budget_latency_ms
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


def write_log(path: str, arrays: dict, meta: dict) -> None:
    """Write ``arrays`` and ``meta`` (JSON-able) to ``path`` atomically."""
    buf = io.BytesIO()
    np.savez_compressed(buf, meta=np.asarray(json.dumps(meta)), **arrays)
    atomic_write_bytes(path, buf.getvalue())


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
    return arrays, meta
