"""The recorded decisions a sweep replays: episode logs checked and their used steps (every
model scored) pooled, float64, in log order (``Steps``)."""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping

import numpy as np


@dataclasses.dataclass(eq=False)
class Steps:
    """The used steps (every model scored) of all logs, concatenated in log order.

    Shapes: T used steps, n models, K clusters. float64 throughout, cast from the
    logged arrays exactly as ``unpack_competence`` casts an observation.
    """

    E: np.ndarray  # (T, n) global competence
    V: np.ndarray  # (T, n)
    C: np.ndarray  # (T, n) latency / control period
    E_k: np.ndarray  # (T, n, K)
    V_k: np.ndarray  # (T, n, K)
    p_ahead: np.ndarray  # (T, K) terrain_ahead
    errors: np.ndarray  # (T, n) e_i after the step
    latency_ms: np.ndarray  # (T, n) each model's planning latency per cycle
    overhead_ms: np.ndarray  # (T,)
    segments: list  # [(start, stop)] rows of each log (empty logs omitted)
    rows: list  # per log, the indices of its used rows in the log
    n_logs: int

    @property
    def T(self) -> int:
        return self.errors.shape[0]

    @property
    def n(self) -> int:
        return self.errors.shape[1]

    def continuous(self) -> np.ndarray:
        """(T - 1,) bool: step t + 1 is the next used step of the same log as step t."""
        cont = np.ones(max(self.T - 1, 0), bool)
        for start, _ in self.segments[1:]:
            cont[start - 1] = False
        return cont


_REQUIRED = (
    "competence",
    "competence_map",
    "terrain_ahead",
    "errors",
    "overhead_ms",
    "model_latency_ms",
)


def log_list(logs) -> list:
    """A single log (a mapping) or a sequence of them -> a non-empty list."""
    logs = [logs] if isinstance(logs, Mapping) else list(logs)
    if not logs:
        raise ValueError("no episode logs given")
    return logs


def _check_log(log: Mapping, j: int) -> tuple[dict, int, int]:
    """The arrays of log ``j`` the sweep uses, float64, with (n models, K clusters)."""
    missing = [key for key in _REQUIRED if key not in log]
    if missing:
        raise ValueError(f"log {j}: missing key(s) {missing}")
    a = {key: np.asarray(log[key], dtype=np.float64) for key in _REQUIRED}
    n = a["model_latency_ms"].size
    if a["model_latency_ms"].ndim != 1 or not 1 <= n <= 127:
        raise ValueError(f"log {j}: model_latency_ms must be (n,) with 1 <= n <= 127")
    T = a["competence"].shape[0] if a["competence"].ndim == 2 else -1
    if T < 0 or a["competence"].shape[1] != 3 * n:
        raise ValueError(
            f"log {j}: competence must be (T, 3 n) = (T, {3 * n}), got {a['competence'].shape}"
        )
    width = a["competence_map"].shape[-1]
    if a["competence_map"].shape[0] != T or width % (2 * n) or width == 0:
        raise ValueError(
            f"log {j}: competence_map must be (T, 2 n K), got {a['competence_map'].shape}"
        )
    K = width // (2 * n)
    expected = {
        "competence_map": (T, 2 * n * K),
        "terrain_ahead": (T, K),
        "errors": (T, n),
        "overhead_ms": (T,),
    }
    for key, shape in expected.items():
        if a[key].shape != shape:
            raise ValueError(f"log {j}: {key} must have shape {shape}, got {a[key].shape}")
    for key, arr in a.items():
        if not np.isfinite(arr).all():
            raise ValueError(f"log {j}: {key} has non-finite values")
    return a, n, K


def choice_latency_ms(log: Mapping) -> np.ndarray:
    """(T, n) ms per control cycle of each model's planning, as if it were active at t.

    The logged overhead includes replaying the *active* model every cycle and each
    inactive one every ``inactive_every`` cycles, so choosing model c instead of the
    logged a changes the overhead by ``(1 - 1 / inactive_every) (replay_c - replay_a)``.
    Logs without ``replay_ms`` (synthetic ones) get no correction.
    """
    lat = np.asarray(log["model_latency_ms"], dtype=np.float64)
    T = np.asarray(log["errors"]).shape[0]
    out = np.broadcast_to(lat, (T, lat.size)).copy()
    if "replay_ms" in log and "action" in log:
        replay = np.asarray(log["replay_ms"], dtype=np.float64)
        every = float(np.asarray(log.get("inactive_every", 5)))
        active = np.asarray(log["action"], dtype=np.intp)
        out += (1.0 - 1.0 / every) * (replay[None, :] - replay[active][:, None])
    return out


def pool_steps(logs) -> Steps:
    """Check the logs and pool their used steps (see ``Steps``)."""
    parts, segments, rows, start, shape = [], [], [], 0, None
    logs = log_list(logs)
    for j, log in enumerate(logs):
        a, n, K = _check_log(log, j)
        if shape is not None and (n, K) != shape:
            raise ValueError(
                f"log {j}: {n} models x {K} clusters, but log 0 has {shape[0]} x {shape[1]}"
            )
        shape = (n, K)
        # errors are the models' *latest* scores, -1 until a model is first scored;
        # comparing models needs every one of them scored
        used = np.flatnonzero((a["errors"] >= 0).all(axis=1))
        rows.append(used)
        if used.size:
            a["latency_ms"] = choice_latency_ms(log)  # needs the log's action and replay_ms
            parts.append((a, used))
            segments.append((start, start + used.size))
            start += used.size
    if not parts:
        raise ValueError("no step of the logs has every model scored (errors >= 0)")
    n, K = shape

    def cat(fn):
        return np.concatenate([fn(a)[used] for a, used in parts])

    comp = cat(lambda a: a["competence"])
    cmap = cat(lambda a: a["competence_map"])
    T = comp.shape[0]
    return Steps(
        E=comp[:, :n],
        V=comp[:, n : 2 * n],
        C=comp[:, 2 * n :],
        E_k=cmap[:, : n * K].reshape(T, n, K),
        V_k=cmap[:, n * K :].reshape(T, n, K),
        p_ahead=cat(lambda a: a["terrain_ahead"]),
        errors=cat(lambda a: a["errors"]),
        latency_ms=cat(lambda a: a["latency_ms"]),
        overhead_ms=cat(lambda a: a["overhead_ms"]),
        segments=segments,
        rows=rows,
        n_logs=len(logs),
    )
