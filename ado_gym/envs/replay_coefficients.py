"""What each step of a replay dataset does to the competence map, for every choice of model.

The log-replay env's step is then a handful of numpy operations:

- Per step, model i is updated on every window of the step's control cycles when it is
  the chosen (active) model, and on the windows of its inactive schedule otherwise
  (``orchestration.schedule``): two update sequences per (step, model).
- ``orchestration.competence.fold_error`` (the one implementation of the EMAs) is affine
  in the starting E and V and quadratic in E, given whether the entry already has an
  estimate: ``E' = P E + Q``, ``V' = PV V + A + B E + D E^2``, ``W' = W + dW``. The
  coefficients are read off by folding each sequence from four probe states
  (E, V) = (0, 0), (1, 0), (-1, 0), (0, 1), for entries with and without an estimate.
- C folds the chosen model's latency the same way (``fold_cost``).
"""

from __future__ import annotations

import numpy as np

from ado_gym.errors import ArtifactError
from ado_gym.orchestration.competence import fold_cost, fold_error
from ado_gym.orchestration.schedule import inactive_due

#: Coefficients of the competence update per (step, model, regime, known, entry).
#: With X = (E, V, W) of an entry: ``X' = (P, PV, 1) X + (Q, A, dW)``, then
#: ``V' += (B + D E) E`` (E before the update): two multiply-adds over the whole map.
COEFFICIENTS = ("P", "PV", "one", "Q", "A", "dW", "B", "D")
_PROBES = np.array([[0.0, 0.0], [1.0, 0.0], [-1.0, 0.0], [0.0, 1.0]])  # (E0, V0)
#: Steps per chunk of the precomputation (bounds its temporary memory to ~100 MB).
_CHUNK = 2048


def episode_steps(
    info: dict,
    cycles: np.ndarray,
    logged: np.ndarray,
    latency_ms: np.ndarray,
    replay_ms: np.ndarray,
    every: int,
    period: float,
    where: str,
    fix: str,
) -> dict[str, np.ndarray]:
    """One episode's per-step arrays: the update sequences and the choice-dependent costs.

    ``mask`` (T, D, n, 2): model i is updated at slot j in regime r (0 inactive, 1
    chosen); ``cf`` (T, D, n) the errors; ``p_ext`` (T, D, K + 1) the weights of the
    global entry (1) and of the clusters.
    """
    T, D, n = info["counterfactual_errors"][1:].shape
    cf = info["counterfactual_errors"][1:].astype(np.float64)
    p = info["window_terrain"][1:].astype(np.float64)
    slot = np.arange(D)
    valid = slot[None, :] < cycles[:, None]  # (T, D)
    ready = valid & (p.sum(axis=-1) > 0)  # the cycle ends a full window
    if (cf[ready] < 0).any():
        raise ArtifactError(
            f"{where} lacks some model's counterfactual error on a window (its logs were "
            f"recorded without counterfactuals=True); {fix}"
        )
    cycle = (np.cumsum(cycles) - cycles)[:, None] + slot[None, :]  # episode cycle index
    due = inactive_due(cycle, n, every) & ready[..., None]  # (T, D, n) inactive schedule
    mask = np.stack([due, np.broadcast_to(ready[..., None], due.shape)], axis=-1)
    replayed = info["replayed"][1:].astype(bool)
    # the charged overhead less the scheduled replays is the perception's share
    perception = info["cycle_overhead_ms"][1:] - (replayed * replay_ms).sum(-1)
    per_choice = (due * replay_ms).sum(-1)[..., None] + (ready[..., None] & ~due) * replay_ms
    overhead = np.where(valid[..., None], perception[..., None] + per_choice, 0.0)
    progress = info["progress_m"].astype(np.float64)
    time_s = info["time_s"].astype(np.float64)
    return {
        "cf": np.where(ready[..., None], cf, 0.0),
        "p_ext": np.concatenate([np.ones((T, D, 1)), np.where(ready[..., None], p, 0.0)], axis=-1),
        "mask": mask,
        "valid": valid,
        "cost_each": np.broadcast_to(latency_ms / 1000.0 / period, (T, n)),
        "overhead_ms": overhead.sum(1) / cycles[:, None],
        "compute": np.broadcast_to(latency_ms / 1000.0 / period, (T, n)),
        "progress_delta": np.diff(progress),
        "dt": np.diff(time_s),
        "cycles": cycles,
        "terrain_class": info["terrain_class"][1:].astype(np.int64),
        "progress_m": progress[1:],
        "time_s": time_s[1:],
    }


def competence_coefficients(
    cf: np.ndarray, p_ext: np.ndarray, mask: np.ndarray, eta: float
) -> dict[str, np.ndarray]:
    """``coef`` (S, 8, n * 2 * 2 * (K + 1)) and ``last_error`` (S, a, n) by folding each
    step's update sequences from the probe states with ``fold_error`` (module docstring)."""
    S, D, n = cf.shape
    k1 = p_ext.shape[-1]
    coef = np.empty((S, len(COEFFICIENTS), n, 2, 2, k1))
    last = np.full((S, n, 2), np.nan)
    # state axes: (steps, model, regime, known, probe, entry)
    E0 = np.broadcast_to(_PROBES[:, 0][:, None], (len(_PROBES), k1))
    V0 = np.broadcast_to(_PROBES[:, 1][:, None], (len(_PROBES), k1))
    W0 = np.array([0.0, 1.0])[:, None, None]  # unknown / known entry
    for s0 in range(0, S, _CHUNK):
        sl = slice(s0, min(s0 + _CHUNK, S))
        B = sl.stop - sl.start
        shape = (B, n, 2, 2, len(_PROBES), k1)
        E = np.broadcast_to(E0, shape).copy()
        V = np.broadcast_to(V0, shape).copy()
        W = np.broadcast_to(W0, shape).copy()
        for j in range(D):
            m = mask[sl, j]  # (B, n, 2)
            e = cf[sl, j][:, :, None, None, None, None]
            p = np.where(m[:, :, :, None, None, None], p_ext[sl, j][:, None, None, None, None], 0)
            E, V, W = fold_error(E, V, W, e, p, eta)
            last[sl] = np.where(m, cf[sl, j][:, :, None], last[sl])
        q, a = E[..., 0, :], V[..., 0, :]
        coef[sl, 0] = E[..., 1, :] - q  # P
        coef[sl, 1] = V[..., 3, :] - a  # PV
        coef[sl, 2] = 1.0
        coef[sl, 3] = q  # Q
        coef[sl, 4] = a  # A
        coef[sl, 5] = W[..., 0, :] - W0[:, 0]  # dW
        coef[sl, 6] = (V[..., 1, :] - V[..., 2, :]) / 2  # B
        coef[sl, 7] = (V[..., 1, :] + V[..., 2, :]) / 2 - a  # D
    # per choice a: model i's last error in regime (i == a), (S, a, n)
    by_choice = np.where(np.eye(n, dtype=bool)[None], last[:, None, :, 1], last[:, None, :, 0])
    return {"coef": coef.reshape(S, len(COEFFICIENTS), -1), "last_error": by_choice}


def cost_coefficients(cost: np.ndarray, valid: np.ndarray, eta: float) -> np.ndarray:
    """(S, n, 2): C' = P C + Q for the chosen model over a step's cycles (``fold_cost``
    from C = 1 and C = 2; C is never 0 after the reset unless the latency is)."""
    C = np.stack([np.ones_like(cost), 2 * np.ones_like(cost)], axis=-1)  # (S, n, 2)
    for j in range(valid.shape[1]):
        C = np.where(valid[:, j, None, None], fold_cost(C, cost[..., None], eta), C)
    P = C[..., 1] - C[..., 0]
    return np.stack([P, C[..., 0] - P], axis=-1)
