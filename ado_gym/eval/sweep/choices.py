"""The model ADO's decision rule picks at every pooled step, for chunks of configurations.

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
"""

from __future__ import annotations

import contextlib
from collections.abc import Iterator

import numpy as np
from threadpoolctl import threadpool_limits

from ado_gym.eval.sweep.grid import MODES, as_configs
from ado_gym.eval.sweep.steps import Steps, pool_steps
from ado_gym.orchestration.score import proactive_scores, reactive_scores, select

#: Relative margin (of ``alpha S_E + beta S_V + gamma S_C``, S = the largest score terms
#: in the log) under which the fast argmin is re-checked exactly. Rounding is ~1e-15 of
#: it, so 1e-9 is safe by a factor of 1e6 and still flags almost only true ties.
_REL_TOL = 1e-9
#: Score entries per chunk of configurations (2 MB of float64: stays in cache, which
#: measured 2-3x faster than large chunks).
CHUNK_ENTRIES = 1 << 18
#: (configuration, step) pairs re-scored exactly per batch (bounds that path's memory).
_EXACT_BATCH = 1 << 15


def _features(steps: Steps, mode: str) -> tuple[np.ndarray, np.ndarray]:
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


def _exact_choices(steps: Steps, mode: str, w: np.ndarray, t: np.ndarray) -> np.ndarray:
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


def iter_choices(
    steps: Steps, mode: str, configs: np.ndarray, chunk_entries: int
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
    steps, configs = pool_steps(logs), as_configs(configs)
    out = np.empty((configs.shape[0], steps.T), np.int8)
    for s, choice, _ in iter_choices(steps, mode, configs, CHUNK_ENTRIES):
        out[s : s + choice.shape[0]] = choice
    return out
