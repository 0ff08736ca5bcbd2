"""Replay of ADO's decision rule over recorded logs, for many weight configurations at once.

Speed. Both scores are linear in the weights,
``J_i = alpha E'_i + beta V'_i + gamma C'_i``, with ``(E', V', C') = (E, V, C)``
(reactive) or ``(sum_k p_k E_ik, sum_k p_k V_ik, C_i sum_k p_k)`` (proactive, ``p`` =
``terrain_ahead``). The effective features are computed once per step, and each chunk
of configurations is one (configs x 3) @ (3 x n T) matrix product followed by an
elementwise argmin; chunks are sized to stay in cache.

Exactness. The fast product rounds differently from ``score.py``, so its argmin could
disagree with ``ADOSelector`` only where two scores are within rounding of each other.
Every (configuration, step) whose best two scores are within ``_REL_TOL`` (1e-9, about
a million times the rounding bound) of the largest score terms in the log is
re-scored with the very functions ``ADOSelector`` calls (``reactive_scores`` /
``proactive_scores`` and ``select``, ties to the cheaper model), so the sweep's choices
are ``ADOSelector``'s, ties included.

Metrics per configuration, over the steps where every model has been scored
(``errors >= 0``), pooled over all logs: mean error ``errors[t, choice]``, mean
inference time per control cycle ``model_latency_ms[choice] + overhead_ms[t]`` (ms),
and switch rate (share of consecutive decisions of one log whose model differs).
"""

from __future__ import annotations

import contextlib
import dataclasses
from collections.abc import Iterator, Mapping, Sequence

import numpy as np
from threadpoolctl import threadpool_limits

from ado_gym.eval.sweep.front import best_under, knee, pareto_front
from ado_gym.eval.sweep.grid import MODES, TABLE3_GRID, as_configs
from ado_gym.orchestration.score import proactive_scores, reactive_scores, select
from ado_gym.policies.ado import ADOSelector

#: Relative margin (of ``alpha S_E + beta S_V + gamma S_C``, S = the largest score terms
#: in the log) under which the fast argmin is re-checked exactly. Rounding is ~1e-15 of
#: it, so 1e-9 is safe by a factor of 1e6 and still flags almost only true ties.
_REL_TOL = 1e-9
#: Score entries per chunk of configurations (2 MB of float64: stays in cache, which
#: measured 2-3x faster than large chunks).
_CHUNK_ENTRIES = 1 << 18
#: (configuration, step) pairs re-scored exactly per batch (bounds that path's memory).
_EXACT_BATCH = 1 << 15


@dataclasses.dataclass(eq=False)
class _Steps:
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


def _log_list(logs) -> list:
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


def _pool(logs) -> _Steps:
    """Check the logs and pool their used steps (see ``_Steps``)."""
    parts, segments, rows, start, shape = [], [], [], 0, None
    logs = _log_list(logs)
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
    return _Steps(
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


def _features(steps: _Steps, mode: str) -> tuple[np.ndarray, np.ndarray]:
    """Effective features and their magnitude bounds.

    Returns:
        x: (3, n T) rows E', V', C', model-major (model i in columns i T .. (i + 1) T).
        scale: (3,) the largest magnitude, over models and steps, of each feature's
            terms (proactive: ``sum_k |p_k| |E_ik|`` ...). ``w @ scale`` bounds the
            terms of every score of configuration ``w``, hence both the fast and
            ``score.py``'s rounding errors (a few ulps of it), hence the near-tie margin.
            One bound per configuration, not per step: a coarser bound only flags more
            pairs for the exact check, never fewer.
    """
    if mode == "reactive":
        feats = np.stack([steps.E, steps.V, steps.C])  # (3, T, n)
        mags = np.abs(feats)
    elif mode == "proactive":
        p = steps.p_ahead
        feats = np.stack(
            [
                np.einsum("tk,tik->ti", p, steps.E_k),
                np.einsum("tk,tik->ti", p, steps.V_k),
                steps.C * p.sum(-1, keepdims=True),
            ]
        )
        q = np.abs(p)
        mags = np.stack(
            [
                np.einsum("tk,tik->ti", q, np.abs(steps.E_k)),
                np.einsum("tk,tik->ti", q, np.abs(steps.V_k)),
                np.abs(steps.C) * q.sum(-1, keepdims=True),
            ]
        )
    else:
        raise ValueError(f"mode must be one of {MODES}, got {mode!r}")
    x = np.ascontiguousarray(feats.transpose(0, 2, 1).reshape(3, -1))
    return x, mags.reshape(3, -1).max(axis=1)


def _fast_choices(
    w: np.ndarray, x: np.ndarray, scale: np.ndarray, n: int, T: int
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """argmin_i J for a chunk of configurations, and the pairs that need an exact check.

    Args:
        w: (m, 3) configurations. x: (3, n T), scale: (3,) from ``_features``.

    Returns:
        choice (m, T) int8 (valid where not flagged), and the flagged (config row,
        step) index arrays: pairs where two or more models score within the margin.
    """
    J = w @ x  # (m, n T)
    blocks = [J[:, i * T : (i + 1) * T] for i in range(n)]
    best = blocks[0].copy()
    for block in blocks[1:]:
        np.minimum(best, block, out=best)
    thr = best + (_REL_TOL * (w @ scale))[:, None]  # (m, T)
    # exactly one model is within the margin of the minimum unless it is a near tie,
    # so the model index is the sum of i * [J_i <= thr] (cheaper than an argmin over a
    # length-n axis, which numpy runs row by row)
    count = np.zeros(best.shape, np.int8)
    choice = np.zeros(best.shape, np.int8)
    for i, block in enumerate(blocks):
        near = (block <= thr).view(np.int8)
        count += near
        if i:
            choice += near * np.int8(i)
    rows, cols = np.divmod(np.flatnonzero(count > 1), T)
    return choice, rows, cols


def _exact_choices(steps: _Steps, mode: str, w: np.ndarray, t: np.ndarray) -> np.ndarray:
    """ADOSelector's choice for configuration ``w[j]`` at step ``t[j]``: (M,) int.

    Calls ``score.py`` with the pairs as a batch; each element goes through the same
    floating-point operations as the per-observation call.
    """
    out = np.empty(t.size, np.intp)
    for s in range(0, t.size, _EXACT_BATCH):
        ww, tt = w[s : s + _EXACT_BATCH], t[s : s + _EXACT_BATCH]
        a, b, g = ww[:, 0], ww[:, 1], ww[:, 2]
        if mode == "reactive":
            J = reactive_scores(steps.E[tt], steps.V[tt], steps.C[tt], a, b, g)
        else:
            J = proactive_scores(
                steps.E_k[tt], steps.V_k[tt], steps.C[tt], steps.p_ahead[tt], a, b, g
            )
        out[s : s + _EXACT_BATCH] = select(J, steps.C[tt])
    return out


@contextlib.contextmanager
def _one_blas_thread():
    """The chunks are small products with an inner dimension of 3: BLAS threads cost
    more than they bring (5x slower measured on 2 busy cores), so use one."""
    with threadpool_limits(limits=1, user_api="blas"):
        yield


def _iter_choices(
    steps: _Steps, mode: str, configs: np.ndarray, chunk_entries: int
) -> Iterator[tuple[int, np.ndarray, int]]:
    """Yields (first config index, (m, T) int8 choices, number of exact re-checks)."""
    x, scale = _features(steps, mode)
    n, T = steps.n, steps.T
    m = max(1, chunk_entries // (n * T))
    with _one_blas_thread():
        for s in range(0, configs.shape[0], m):
            w = configs[s : s + m]
            choice, rows, cols = _fast_choices(w, x, scale, n, T)
            if rows.size:
                choice[rows, cols] = _exact_choices(steps, mode, w[rows], cols)
            yield s, choice, int(rows.size)


def select_many(logs, mode: str, configs) -> np.ndarray:
    """The model ADO picks, per configuration and used step.

    Args:
        logs: one episode log or a sequence of them (see ``sweep``).
        mode: "reactive" or "proactive".
        configs: a ``Grid`` or (N, 3) rows (alpha, beta, gamma).

    Returns:
        (N, T) int8: model index, for the T steps where every model is scored, logs
        concatenated. N x T bytes: meant for a few configurations, not the whole grid.
    """
    steps, configs = _pool(logs), as_configs(configs)
    out = np.empty((configs.shape[0], steps.T), np.int8)
    for s, choice, _ in _iter_choices(steps, mode, configs, _CHUNK_ENTRIES):
        out[s : s + choice.shape[0]] = choice
    return out


@dataclasses.dataclass(frozen=True)
class Endpoint:
    """A reference policy's outcome: a fixed model, or the hindsight oracle.

    Attributes:
        name: "M1" ... or "oracle". error: mean e. inference_ms: mean ms per control
        cycle. switch_rate: share of consecutive decisions that change model.
    """

    name: str
    error: float
    inference_ms: float
    switch_rate: float = 0.0

    def as_dict(self) -> dict:
        return {
            "error": self.error,
            "inference_ms": self.inference_ms,
            "switch_rate": self.switch_rate,
        }


@dataclasses.dataclass(eq=False)
class SweepResult:
    """One mode's sweep; arrays have one entry per configuration (N,).

    Attributes:
        mode: "reactive" or "proactive".
        alpha, beta, gamma: the configurations.
        error: mean e of the chosen model over the used steps.
        inference_ms: mean planning latency + overhead per control cycle (ms).
        switch_rate: share of consecutive decisions (same log) that change model.
        endpoints: per model name, the fixed-model ``Endpoint`` on the same steps.
        oracle: per step the lowest-error model (ties to the cheaper one): the bound.
        steps: used steps (every model scored), pooled. logs: logs given.
        exact_checks: (configuration, step) pairs re-scored exactly (near ties).
    """

    mode: str
    alpha: np.ndarray
    beta: np.ndarray
    gamma: np.ndarray
    error: np.ndarray
    inference_ms: np.ndarray
    switch_rate: np.ndarray
    endpoints: dict
    oracle: Endpoint
    steps: int
    logs: int
    exact_checks: int = 0

    def __len__(self) -> int:
        return self.error.size

    def front(self) -> np.ndarray:
        """Indices of the Pareto front (see ``pareto_front``)."""
        return pareto_front(self.error, self.inference_ms)

    def knee(self) -> int:
        """Index of the knee of the front (see ``knee``)."""
        return knee(self.error, self.inference_ms, self.front())

    def best_under(self, max_inference_ms: float) -> int:
        """Index of the lowest error with ``inference_ms <= max_inference_ms``."""
        return best_under(self.error, self.inference_ms, max_inference_ms, self.front())

    @classmethod
    def concat(cls, parts: Sequence[SweepResult]) -> SweepResult:
        """One result from the sweeps of consecutive chunks of a grid (same logs, mode):
        each configuration's outcome depends on that configuration alone."""
        first = parts[0]
        arrays = {
            k: np.concatenate([getattr(p, k) for p in parts])
            for k in ("alpha", "beta", "gamma", "error", "inference_ms", "switch_rate")
        }
        return cls(
            mode=first.mode,
            endpoints=first.endpoints,
            oracle=first.oracle,
            steps=first.steps,
            logs=first.logs,
            exact_checks=sum(p.exact_checks for p in parts),
            **arrays,
        )

    def point(self, i: int) -> dict:
        """Configuration ``i`` and its outcome as plain floats."""
        return {
            "alpha": float(self.alpha[i]),
            "beta": float(self.beta[i]),
            "gamma": float(self.gamma[i]),
            "error": float(self.error[i]),
            "inference_ms": float(self.inference_ms[i]),
            "switch_rate": float(self.switch_rate[i]),
        }


def _switch_rate(choice: np.ndarray, cont: np.ndarray) -> np.ndarray:
    """(..., T) choices -> (...,) share of the ``cont`` transitions that change model."""
    changed = choice[..., 1:] != choice[..., :-1]
    if not cont.all():
        changed &= cont
    return np.count_nonzero(changed, axis=-1) / max(int(cont.sum()), 1)


def _references(steps: _Steps, names: Sequence[str]) -> tuple[dict, Endpoint]:
    """Fixed-model endpoints and the hindsight oracle on the used steps."""
    cycle = steps.latency_ms + steps.overhead_ms[:, None]  # (T, n) ms
    endpoints = {
        name: Endpoint(name, float(steps.errors[:, i].mean()), float(cycle[:, i].mean()))
        for i, name in enumerate(names)
    }
    best = select(steps.errors, steps.latency_ms)  # lowest error, ties to cheaper
    t = np.arange(steps.T)
    oracle = Endpoint(
        "oracle",
        float(steps.errors[t, best].mean()),
        float(cycle[t, best].mean()),
        float(_switch_rate(best, steps.continuous())),
    )
    return endpoints, oracle


def _model_names(names, n: int) -> tuple:
    names = tuple(names) if names is not None else tuple(f"M{i + 1}" for i in range(n))
    if len(names) != n:
        raise ValueError(f"{len(names)} model names for {n} models")
    return names


def sweep(
    logs,
    mode: str,
    grid=TABLE3_GRID,
    *,
    model_names: Sequence[str] | None = None,
    chunk_entries: int = _CHUNK_ENTRIES,
) -> SweepResult:
    """Error and inference time of every configuration of ``grid``, vectorised.

    Args:
        logs: an episode log (mapping of arrays, see ``ado_gym.eval.logs``) or a
            sequence of them. Keys used, per decision step t of T: ``competence``
            (T, 3n), ``competence_map`` (T, 2nK), ``terrain_ahead`` (T, K), ``errors``
            (T, n; -1 = not scored), ``overhead_ms`` (T,), and ``model_latency_ms`` (n,).
        mode: "reactive" or "proactive".
        grid: a ``Grid`` (default the paper's Table III, 316,231 configurations) or
            (N, 3) rows (alpha, beta, gamma).
        model_names: endpoint names (default "M1".."Mn").
        chunk_entries: score entries (configs x n x T) per chunk; memory is about
            20 bytes per entry.

    Returns:
        A ``SweepResult``. The full grid on one 600-step log takes a few seconds.
    """
    steps, configs = _pool(logs), as_configs(grid)
    names = _model_names(model_names, steps.n)
    N, T = configs.shape[0], steps.T
    error, lat_sum, switch = np.empty(N), np.zeros(N), np.empty(N)
    err_table = steps.errors.T.ravel()  # model-major, as the choices
    offsets = np.arange(T)
    cont = steps.continuous()
    # usually every log has the same model latencies: then counting each model's steps
    # is cheaper than a second gather
    one_latency = bool((steps.latency_ms == steps.latency_ms[0]).all())
    lat_table = steps.latency_ms.T.ravel()
    checks = 0
    for s, choice, n_exact in _iter_choices(steps, mode, configs, chunk_entries):
        e = s + choice.shape[0]
        idx = choice.astype(np.intp)
        idx *= T
        idx += offsets
        error[s:e] = err_table.take(idx).mean(axis=1)
        if one_latency:
            for i, latency in enumerate(steps.latency_ms[0]):
                lat_sum[s:e] += np.count_nonzero(choice == i, axis=1) * latency
        else:
            lat_sum[s:e] = lat_table.take(idx).sum(axis=1)
        switch[s:e] = _switch_rate(choice, cont)
        checks += n_exact
    endpoints, oracle = _references(steps, names)
    return SweepResult(
        mode=mode,
        alpha=configs[:, 0].copy(),
        beta=configs[:, 1].copy(),
        gamma=configs[:, 2].copy(),
        error=error,
        inference_ms=lat_sum / T + steps.overhead_ms.mean(),
        switch_rate=switch,
        endpoints=endpoints,
        oracle=oracle,
        steps=T,
        logs=steps.n_logs,
        exact_checks=checks,
    )


def sweep_loop(
    logs, mode: str, configs, *, model_names: Sequence[str] | None = None
) -> SweepResult:
    """Reference: ``sweep`` by a plain loop over configurations and steps.

    Each configuration is an ``ADOSelector`` asked, one recorded observation at a time,
    which model it picks: the ground truth ``sweep`` must equal. Slow (~15 ms per
    configuration per 600 steps): for tests and the benchmark only.
    """
    if mode not in MODES:
        raise ValueError(f"mode must be one of {MODES}, got {mode!r}")
    logs = _log_list(logs)
    steps, configs = _pool(logs), as_configs(configs)
    names = _model_names(model_names, steps.n)
    observations, errors, cycle_ms, first = [], [], [], []
    for log, rows in zip(logs, steps.rows, strict=True):
        choice_ms = choice_latency_ms(log)
        for j, t in enumerate(rows):
            observations.append(
                {
                    key: log[key][t]
                    for key in ("competence", "competence_map", "terrain_now", "terrain_ahead")
                    if key in log
                }
            )
            errors.append([float(v) for v in log["errors"][t]])
            cycle_ms.append([float(v) + float(log["overhead_ms"][t]) for v in choice_ms[t]])
            first.append(j == 0)
    N = configs.shape[0]
    out = {key: np.empty(N) for key in ("error", "inference_ms", "switch_rate")}
    for c, (a, b, g) in enumerate(configs):
        selector = ADOSelector(mode == "proactive", float(a), float(b), float(g))
        err_sum = ms_sum = 0.0
        switches = transitions = 0
        previous = None
        for obs, e, ms, new_log in zip(observations, errors, cycle_ms, first, strict=True):
            i = selector.select(obs, {})
            err_sum += e[i]
            ms_sum += ms[i]
            if not new_log:
                transitions += 1
                switches += int(i != previous)
            previous = i
        out["error"][c] = err_sum / len(observations)
        out["inference_ms"][c] = ms_sum / len(observations)
        out["switch_rate"][c] = switches / max(transitions, 1)
    endpoints, oracle = _references(steps, names)
    return SweepResult(
        mode=mode,
        alpha=configs[:, 0].copy(),
        beta=configs[:, 1].copy(),
        gamma=configs[:, 2].copy(),
        endpoints=endpoints,
        oracle=oracle,
        steps=steps.T,
        logs=steps.n_logs,
        **out,
    )
