"""Replay of ADO's decision rule over recorded logs, for many weight configurations at once
(``sweep``), and the plain loop it must equal (``sweep_loop``).

The logs' used steps are pooled by ``steps``; the choices of each chunk of
configurations come from ``choices`` (vectorised, near ties re-scored exactly, so they
are ``ADOSelector``'s).

Metrics per configuration, over the steps where every model has been scored
(``errors >= 0``), pooled over all logs: mean error ``errors[t, choice]``, mean
inference time per control cycle ``model_latency_ms[choice] + overhead_ms[t]`` (ms),
and switch rate (share of consecutive decisions of one log whose model differs).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence

import numpy as np

from ado_gym.eval.sweep.choices import CHUNK_ENTRIES, iter_choices
from ado_gym.eval.sweep.front import best_under, knee, pareto_front
from ado_gym.eval.sweep.grid import MODES, TABLE3_GRID, as_configs
from ado_gym.eval.sweep.steps import Steps, choice_latency_ms, log_list, pool_steps
from ado_gym.orchestration.score import select
from ado_gym.policies.ado import ADOSelector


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


def _references(steps: Steps, names: Sequence[str]) -> tuple[dict, Endpoint]:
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
    chunk_entries: int = CHUNK_ENTRIES,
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
    steps, configs = pool_steps(logs), as_configs(grid)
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
    for s, choice, n_exact in iter_choices(steps, mode, configs, chunk_entries):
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
    logs = log_list(logs)
    steps, configs = pool_steps(logs), as_configs(configs)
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
