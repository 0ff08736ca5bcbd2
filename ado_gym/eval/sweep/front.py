"""Pareto front, knee and operating point of a sweep (error against inference time)."""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np

from ado_gym.eval.sweep.grid import MODES


def pareto_front(error, inference) -> np.ndarray:
    """Indices of the non-dominated points (minimising both), sorted by inference.

    A point is dominated if another is no worse in both and better in one. Identical
    points do not dominate each other; only the lowest index of each is returned (many
    configurations make the same choices). Non-finite points are ignored.

    Args:
        error, inference: (N,) values.

    Returns:
        (F,) int indices, inference ascending (so error strictly descending).
    """
    e = np.asarray(error, np.float64).ravel()
    c = np.asarray(inference, np.float64).ravel()
    if e.shape != c.shape:
        raise ValueError(f"error and inference differ in size: {e.size} vs {c.size}")
    ok = np.flatnonzero(np.isfinite(e) & np.isfinite(c))
    if ok.size == 0:
        return ok
    order = ok[np.lexsort((ok, e[ok], c[ok]))]  # inference, then error, then index
    es = e[order]
    keep = np.ones(order.size, bool)
    # sorted so, a point is on the front iff it beats the error of everything before it
    keep[1:] = es[1:] < np.minimum.accumulate(es)[:-1]
    return order[keep]


def knee(error, inference, front=None) -> int:
    """Index of the front's knee.

    The front is normalised to [0, 1] in both axes by its own ranges, so its extremes
    (cheapest, most accurate) sit at (0, 1) and (1, 0); the knee is the point farthest
    from the chord joining them on the side of the ideal (0, 0), i.e. the largest
    ``1 - x - y``. The signed distance (not its absolute value) is used because a point
    beyond the chord is a worse trade than either extreme, not a knee. The
    normalisation makes the choice independent of units. Ties (e.g. a two-point front,
    both on the chord) go to the cheaper point, as ``select`` breaks ties.

    Args:
        error, inference: (N,) values. front: their ``pareto_front`` if known.
    """
    e = np.asarray(error, np.float64).ravel()
    c = np.asarray(inference, np.float64).ravel()
    f = pareto_front(e, c) if front is None else np.asarray(front, np.intp)
    if f.size == 0:
        raise ValueError("empty Pareto front: no finite point")
    if f.size == 1:
        return int(f[0])
    x = (c[f] - c[f[0]]) / (c[f[-1]] - c[f[0]])
    y = (e[f] - e[f[-1]]) / (e[f[0]] - e[f[-1]])
    return int(f[np.argmax(1.0 - x - y)])


def best_under(error, inference, max_inference_ms: float, front=None) -> int:
    """Index of the lowest error among points with ``inference <= max_inference_ms``.

    Raises:
        ValueError: if no point is within the budget.
    """
    c = np.asarray(inference, np.float64).ravel()
    f = pareto_front(error, c) if front is None else np.asarray(front, np.intp)
    within = f[c[f] <= max_inference_ms]
    if within.size == 0:
        cheapest = c[f].min() if f.size else float("nan")
        raise ValueError(
            f"no configuration within max_inference_ms={max_inference_ms:g}"
            f" (the cheapest takes {cheapest:.3f} ms)"
        )
    return int(within[-1])  # front: inference up, error down


def results_by_mode(results) -> dict:
    """A ``SweepResult``, a sequence of them, or {mode: result} -> {mode: result}."""
    if hasattr(results, "mode"):  # one SweepResult
        results = [results]
    if isinstance(results, Mapping):
        results = list(results.values())
    by_mode = {}
    for r in results:
        if r.mode in by_mode:
            raise ValueError(f"two sweep results for mode {r.mode!r}")
        by_mode[r.mode] = r
    if not by_mode:
        raise ValueError("no sweep results")
    return {m: by_mode[m] for m in MODES if m in by_mode}


def operating_point(results, max_inference_ms: float | None = None) -> dict:
    """The configuration to run, from one or both modes' sweeps.

    Both modes' configurations are pooled, so a mode whose front is dominated by the
    other's never supplies the operating point. Without a budget: the knee of the
    pooled front. With ``max_inference_ms``: the lowest pooled error within the budget.
    Exact ties go to the proactive mode (pooled first; ``pareto_front`` keeps the lowest
    index among identical points).

    Returns:
        {"mode", "alpha", "beta", "gamma", "error", "inference_ms"} (floats but mode).
    """
    by_mode = results_by_mode(results)
    # proactive first: pareto_front keeps the lowest index among identical points
    order = sorted(by_mode, key=lambda m: m != "proactive")
    error = np.concatenate([by_mode[m].error for m in order])
    inference = np.concatenate([by_mode[m].inference_ms for m in order])
    owner = np.concatenate([np.full(len(by_mode[m]), j) for j, m in enumerate(order)])
    offset = np.concatenate([[0], np.cumsum([len(by_mode[m]) for m in order])])
    front = pareto_front(error, inference)
    if max_inference_ms is None:
        i = knee(error, inference, front)
    else:
        try:
            i = best_under(error, inference, max_inference_ms, front)
        except ValueError:
            raise ValueError(
                f"no configuration within max_inference_ms={max_inference_ms:g} "
                f"(the cheapest takes {float(np.nanmin(inference)):.3f} ms)"
            ) from None
    mode = order[int(owner[i])]
    point = by_mode[mode].point(int(i - offset[owner[i]]))
    return {
        "mode": mode,
        **{k: point[k] for k in ("alpha", "beta", "gamma", "error", "inference_ms")},
    }
