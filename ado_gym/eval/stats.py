"""Statistics that survive few seeds (Agarwal et al. 2021, the ``rliable`` library).

Beside the means with Student-t intervals of ``eval.metrics`` (the paper's tables), for
each selector and metric of ``envs.episode_metrics.stat_metrics()``, over its episodes
(one score per seed; one env is one task):

- the interquartile mean (IQM: the mean of the middle 50 % of the episodes, robust to a
  few outlying seeds) with a 95 % stratified bootstrap confidence interval;
- the probability of improvement over a reference selector (``ado-reactive`` when it
  ran, else the first selector): P(X better than Y) for an episode X of the selector and
  Y of the reference, ties counted half (the Mann-Whitney U statistic over all pairs),
  with its bootstrap interval; "better" is the metric's direction (``Metric.higher_is_better``);
- performance profiles: per metric, the share of episodes better than a threshold tau,
  as tau sweeps the observed range, with bootstrap bands (``plots.performance_profiles``).

Determinism: rliable 1.2 draws its resamples from NumPy's global generator, whatever
``random_state`` says, so every estimate seeds that generator from ``seed`` and the
(selector, metric) pair and restores its state afterwards. The same episodes give the
same numbers, and a selector's interval does not change when another selector joins.
"""

from __future__ import annotations

import contextlib
import math
import zlib

import numpy as np

from ado_gym.envs.episode_metrics import by_key, stat_metrics
from ado_gym.eval.metrics import episode_values

#: The selector improvements are measured against, when it ran.
REFERENCE = "ado-reactive"
#: Bootstrap resamples per interval: the interval ends move by < 1 % of their width
#: beyond this on 10 seeds, and 50,000 (rliable's default) takes minutes per table.
REPS = 2000
#: Most resamples accepted: twice rliable's default of 50,000, which already takes
#: minutes per table; more would run for hours without moving the interval ends.
MAX_REPS = 100_000
#: Thresholds per performance profile.
PROFILE_POINTS = 101


@contextlib.contextmanager
def seeded(seed: int, *names: str):
    """NumPy's global generator seeded from ``seed`` and ``names`` for the block, its state
    restored afterwards (rliable resamples with ``np.random.choice``)."""
    state = np.random.get_state()  # noqa: NPY002 - rliable reads the global generator
    np.random.seed([int(seed), *(zlib.crc32(n.encode()) for n in names)])  # noqa: NPY002
    try:
        yield
    finally:
        np.random.set_state(state)  # noqa: NPY002


def episode_scores(metas_by_selector: dict[str, list[dict]]) -> dict[str, dict[str, np.ndarray]]:
    """{selector: {metric: (n,) float64}}: each episode's value (``episode_values``) of every
    ``stat_metrics()`` metric, in seed order, unscored episodes (NaN) left out."""
    out = {}
    for selector, metas in metas_by_selector.items():
        metas = sorted(metas, key=lambda m: m.get("seed", 0))
        rows = [episode_values(m["metrics"]) for m in metas]
        out[selector] = {}
        for key, _ in stat_metrics():
            x = np.asarray([r[key] for r in rows], np.float64)
            out[selector][key] = x[np.isfinite(x)]
    return out


def _iqm(scores: np.ndarray) -> np.ndarray:
    """rliable's ``aggregate_iqm`` (scipy's ``trim_mean`` cutting 25 % at each end, over
    every run and task) in plain NumPy: the bootstrap calls it thousands of times and
    scipy's wrapper costs 30x the arithmetic. Same cut: ``int(0.25 n)`` scores each end."""
    x = np.sort(scores, axis=None)
    cut = int(0.25 * x.size)
    return np.array([x[cut : x.size - cut].mean()])


def _poi(x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """rliable's ``probability_of_improvement`` for one task, by counting the pairs:
    P(x > y) + P(x = y) / 2 over all (n_x x n_y) pairs, which is its Mann-Whitney U / (n_x
    n_y), without scipy's per-call cost (the bootstrap calls it thousands of times)."""
    x, y = x[:, 0, None], y[None, :, 0]
    return np.array([np.mean(x > y) + 0.5 * np.mean(x == y)])


def _share_above(scores: np.ndarray, tau) -> np.ndarray:
    """rliable's score distribution (share of runs above each tau), vectorised over tau."""
    return np.mean(scores[:, 0, None] > np.asarray(tau)[None, :], axis=0)


def iqm_ci(x: np.ndarray, reps: int = REPS, seed: int = 0, name: str = "") -> tuple:
    """(IQM, CI low, CI high) of the scores ``x`` (n,), 95 % stratified bootstrap (percentile)
    with ``reps`` resamples; the interval is NaN for fewer than 2 scores, all NaN for 0."""
    from rliable import library, metrics

    x = np.asarray(x, np.float64)
    if x.size == 0:
        return math.nan, math.nan, math.nan
    point = float(metrics.aggregate_iqm(x[:, None]))
    if x.size < 2:
        return point, math.nan, math.nan
    with seeded(seed, "iqm", name):
        _, ci = library.get_interval_estimates({"x": x[:, None]}, _iqm, reps=reps)
    return point, float(ci["x"][0, 0]), float(ci["x"][1, 0])


def improvement_ci(
    x: np.ndarray, y: np.ndarray, higher_is_better: bool, reps: int = REPS, seed: int = 0, name=""
) -> tuple:
    """(P(X better than Y), CI low, CI high): the probability that an episode of ``x`` beats
    one of ``y`` (ties half), with a 95 % bootstrap interval resampling each independently.
    """
    from rliable import library, metrics

    x, y = (np.asarray(v, np.float64) for v in (x, y))
    if x.size == 0 or y.size == 0:
        return math.nan, math.nan, math.nan
    sign = 1.0 if higher_is_better else -1.0  # rliable asks P(X > Y)
    a, b = sign * x[:, None], sign * y[:, None]
    point = float(metrics.probability_of_improvement(a, b))
    if x.size < 2 or y.size < 2:
        return point, math.nan, math.nan
    with seeded(seed, "poi", name):
        _, ci = library.get_interval_estimates({"p": [a, b]}, _poi, reps=reps)
    return point, float(ci["p"][0, 0]), float(ci["p"][1, 0])


def profile(
    scores: dict[str, np.ndarray], higher_is_better: bool, reps: int = REPS, seed: int = 0, name=""
) -> dict:
    """A performance profile of one metric: {"tau": (P,), selector: {"share", "low",
    "high"}} with "share" the fraction of the selector's episodes better than tau (above
    it, or below for a lower-is-better metric) and its 95 % bootstrap band."""
    from rliable import library

    present = [v for v in scores.values() if v.size]
    if not present:  # e.g. the traversal time where no episode reached the goal
        return {"tau": []}
    pooled = np.concatenate(present)
    tau = np.linspace(pooled.min(), pooled.max(), PROFILE_POINTS)
    sign = 1.0 if higher_is_better else -1.0
    out: dict = {"tau": tau.tolist()}
    for selector, x in scores.items():
        if x.size == 0:
            continue
        share = np.mean(sign * x[:, None] > sign * tau[None, :], axis=0)
        low = high = share
        if x.size >= 2:
            with seeded(seed, "profile", name, selector):
                _, ci = library.create_performance_profile(
                    {"x": sign * x[:, None]},
                    sign * tau,
                    custom_profile_func=_share_above,
                    reps=reps,
                )
            low, high = ci["x"][0], ci["x"][1]
        out[selector] = {
            "share": share.tolist(),
            "low": np.asarray(low).tolist(),
            "high": np.asarray(high).tolist(),
        }
    return out


def statistics(
    metas_by_selector: dict[str, list[dict]],
    reference: str | None = None,
    reps: int = REPS,
    seed: int = 0,
) -> dict:
    """Every statistic of the module docstring, JSON-able (NaN as None).

    Args:
        metas_by_selector: {selector: the log metas (``meta["metrics"]``) of its episodes}.
        reference: the selector the probabilities of improvement compare with (default
            ``REFERENCE`` when it ran, else the first selector).
        reps: bootstrap resamples per interval. seed: seeds every bootstrap.

    Returns:
        {"reference", "reps", "seed", "metrics": [[key, higher_is_better]...],
        "iqm": {selector: {metric: {"iqm", "low", "high", "episodes"}}},
        "improvement": {selector: {metric: {"p", "low", "high"}}} (the reference itself
        left out), "profiles": {metric: ``profile``}}.
    """
    check_reps(reps, seed)
    scores = episode_scores(metas_by_selector)
    if not scores:
        raise ValueError("no episodes to compute statistics of")
    if reference is None:
        reference = REFERENCE if REFERENCE in scores else next(iter(scores))
    if reference not in scores:
        raise ValueError(f"reference selector {reference!r} did not run; ran: {', '.join(scores)}")
    doc: dict = {
        "reference": reference,
        "reps": reps,
        "seed": seed,
        "metrics": [list(m) for m in stat_metrics()],
        "iqm": {},
        "improvement": {},
        "profiles": {},
    }
    for selector, by_metric in scores.items():
        doc["iqm"][selector] = {}
        for key, _ in stat_metrics():
            point, low, high = iqm_ci(by_metric[key], reps, seed, f"{selector}|{key}")
            doc["iqm"][selector][key] = {
                "iqm": point,
                "low": low,
                "high": high,
                "episodes": int(by_metric[key].size),
            }
        if selector == reference:
            continue
        doc["improvement"][selector] = {}
        for key, higher in stat_metrics():
            p, low, high = improvement_ci(
                by_metric[key], scores[reference][key], higher, reps, seed, f"{selector}|{key}"
            )
            doc["improvement"][selector][key] = {"p": p, "low": low, "high": high}
    for key, higher in stat_metrics():
        doc["profiles"][key] = profile({s: v[key] for s, v in scores.items()}, higher, reps, seed)
    return _no_nan(doc)


def check_reps(reps, seed) -> None:
    """Refuse ``reps`` outside [1, ``MAX_REPS``] and a seed that is not an int >= 0.

    Raises:
        ConfigError: naming ``--reps`` or ``--seed`` and the bound (with why).
    """
    from ado_gym.config import check_number

    check_number("--reps", reps, 1, MAX_REPS, integer=True)
    check_number("--seed", seed, 0, 2**32 - 1, integer=True)


def _no_nan(value):
    """NaN -> None throughout (valid JSON); numbers as plain floats."""
    if isinstance(value, dict):
        return {k: _no_nan(v) for k, v in value.items()}
    if isinstance(value, list):
        return [_no_nan(v) for v in value]
    if isinstance(value, float) and not math.isfinite(value):
        return None
    return value


def _interval(point, low, high, digits: int) -> str:
    if point is None:
        return "-"
    if low is None or high is None:
        return f"{point:.{digits}f}"
    return f"{point:.{digits}f} [{low:.{digits}f}, {high:.{digits}f}]"


def format_stats(doc: dict) -> str:
    """Markdown: the IQM table and the probability-of-improvement table of ``statistics``."""
    keys = [k for k, _ in doc["metrics"]]
    metrics = by_key()
    arrow = {k: "↑" if h else "↓" for k, h in doc["metrics"]}
    head = " | ".join(f"{metrics[k].title} {arrow[k]}" for k in keys)
    lines = [
        f"IQM [95 % stratified bootstrap CI] over episodes ({doc['reps']} resamples, "
        f"seed {doc['seed']}; ↑ higher is better, ↓ lower):",
        "",
        f"| selector | episodes | {head} |",
        "|---|---:|" + "---:|" * len(keys),
    ]
    for selector, row in doc["iqm"].items():
        n = max(v["episodes"] for v in row.values())
        cells = [
            _interval(row[k]["iqm"], row[k]["low"], row[k]["high"], metrics[k].digits) for k in keys
        ]
        lines.append(f"| {selector} | {n} | " + " | ".join(cells) + " |")
    if doc["improvement"]:
        lines += [
            "",
            f"Probability of improvement over {doc['reference']} [95 % CI]: P(an episode "
            "of the selector is better than one of the reference), ties half; 0.5 = no "
            "difference:",
            "",
            "| selector | " + " | ".join(metrics[k].title for k in keys) + " |",
            "|---|" + "---:|" * len(keys),
        ]
        for selector, row in doc["improvement"].items():
            cells = [_interval(row[k]["p"], row[k]["low"], row[k]["high"], 2) for k in keys]
            lines.append(f"| {selector} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


#: What ``write_stats`` writes.
STATS_FILES = ("stats.md", "stats.json", "performance_profile.png")


def write_stats(
    metas_by_selector: dict[str, list[dict]],
    out: str,
    env_id: str = "",
    reference: str | None = None,
    reps: int = REPS,
    seed: int = 0,
) -> dict:
    """``statistics`` written to OUT: ``stats.md``, ``stats.json`` and
    ``performance_profile.png`` (each atomically); returns the statistics."""
    import json
    import os

    from ado_gym.eval.plots import performance_profiles
    from ado_gym.io import atomic_write_text, check_writable

    check_reps(reps, seed)
    check_writable(out, "--out", folder=True)
    doc = statistics(metas_by_selector, reference, reps, seed)
    doc["env_id"] = env_id
    os.makedirs(out, exist_ok=True)
    performance_profiles(doc, os.path.join(out, "performance_profile.png"))
    atomic_write_text(os.path.join(out, "stats.json"), json.dumps(doc, indent=1) + "\n")
    title = f"Statistics on {env_id}" if env_id else "Statistics"
    atomic_write_text(os.path.join(out, "stats.md"), f"{title}\n\n{format_stats(doc)}\n")
    return doc


def metas_of_run(folder: str) -> tuple[dict[str, list[dict]], str]:
    """({selector: log metas}, env id) of the episode logs under ``folder`` (a compare
    output or its ``logs/``), selectors in the order of ``compare.json`` when present.

    Raises:
        ArtifactError: no readable log, or logs of several env settings.
    """
    import json
    import os

    from ado_gym.artifacts import json_type, read_json
    from ado_gym.errors import ArtifactError
    from ado_gym.eval.batch import read_logs
    from ado_gym.eval.logs import require_meta
    from ado_gym.eval.sweep.files import log_paths

    read = read_logs(log_paths([folder]), required=True)
    for _, meta in read:
        require_meta(meta, folder, "env_id", "selector")
    metas = [meta for _, meta in read]
    if not metas:
        raise ArtifactError(f"no readable episode logs under {folder}; run `ado-gym compare`")
    settings = {json.dumps([m["env_id"], m.get("env_kwargs", {})], sort_keys=True) for m in metas}
    if len(settings) > 1:
        raise ArtifactError(
            f"the logs under {folder} come from {len(settings)} env settings; "
            "compute statistics of one setting at a time"
        )
    order = []
    table = os.path.join(folder, "compare.json")
    if os.path.exists(table):
        fix = "rerun `ado-gym compare` or delete it"
        doc = json_type(read_json(table, "table", fix), "the document", dict, table, "table", fix)
        rows = json_type(doc.get("rows", []), "rows", list, table, "table", fix)
        order = [
            json_type(r, "rows[]", dict, table, "table", fix).get("selector", "") for r in rows
        ]
        order = [s for s in order if isinstance(s, str) and s]
    by_selector: dict[str, list[dict]] = {s: [] for s in order}
    for meta in metas:
        by_selector.setdefault(meta["selector"], []).append(meta)
    return {s: v for s, v in by_selector.items() if v}, metas[0]["env_id"]


def curve_iqm(returns, reps: int = REPS, seed: int = 0, name: str = "") -> dict:
    """The IQM over seeds at each evaluation point of learning curves, with its 95 %
    stratified bootstrap band (resampling seeds).

    Args:
        returns: (S seeds, P points) validation returns, every seed at the same points.

    Returns:
        {"iqm", "low", "high"}: lists of P floats (the band is the IQM itself for S < 2).
    """
    from rliable import library

    x = np.asarray(returns, np.float64)
    if x.ndim != 2 or x.size == 0:
        raise ValueError(f"learning curves must be (seeds, points), got shape {x.shape}")

    def per_point(scores):  # (S, 1, P) -> (P,)
        return np.array([_iqm(scores[:, :, p])[0] for p in range(scores.shape[2])])

    point = per_point(x[:, None, :])
    low = high = point
    if x.shape[0] >= 2:
        with seeded(seed, "curve", name):
            _, ci = library.get_interval_estimates({"c": x[:, None, :]}, per_point, reps=reps)
        low, high = ci["c"][0], ci["c"][1]
    return {
        "iqm": point.tolist(),
        "low": np.asarray(low).tolist(),
        "high": np.asarray(high).tolist(),
    }
