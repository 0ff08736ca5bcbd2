"""Per-episode metrics to per-selector summaries: means with 95 % confidence intervals.

The metrics are the paper's Table I columns: traversal
time, error e (mean active-model counterfactual error), its variance,
inference time per cycle (planning latency + ADO's overheads), success rate,
and the episode return: the rows of ``envs.episode_metrics.METRICS``, which say how each
is read from an episode, its title, decimals and direction.
"""

from __future__ import annotations

import math

import numpy as np

from ado_gym.envs import episode_metrics as table

#: (key in a summary row, key in the env's episode_metrics, column title) of
#: ``envs.episode_metrics.METRICS``: the CSV columns of ``compare``
COLUMNS = tuple((m.key, m.source, m.title) for m in table.METRICS)


def mean_ci(values, confidence: float = 0.95) -> tuple[float, float]:
    """(mean, half-width of the Student-t confidence interval); half-width NaN for n < 2."""
    x = np.asarray(values, dtype=np.float64)
    x = x[np.isfinite(x)]
    if len(x) == 0:
        return math.nan, math.nan
    if len(x) < 2:
        return float(x.mean()), math.nan
    from scipy.stats import t

    half = t.ppf(0.5 + confidence / 2, len(x) - 1) * x.std(ddof=1) / math.sqrt(len(x))
    return float(x.mean()), float(half)


def episode_values(metrics: dict) -> dict[str, float]:
    """One episode's metrics in summary keys (``Metric.value``): unscored errors (-1) and
    the traversal time of an episode that did not reach the goal become NaN."""
    return {m.key: m.value(metrics) for m in table.METRICS}


def summarize(selector: str, metas: list[dict]) -> dict:
    """A summary row: for each column ``key`` the mean and ``key_ci`` (95 % half-width),
    plus ``episodes``, the model share and the outcomes."""
    rows = [episode_values(m["metrics"]) for m in metas]
    out: dict = {"selector": selector, "episodes": len(metas)}
    for key in table.by_key():
        out[key], out[f"{key}_ci"] = mean_ci([r[key] for r in rows])
    outcomes: dict[str, int] = {}
    for m in metas:
        o = str(m["metrics"]["outcome"])
        outcomes[o] = outcomes.get(o, 0) + 1
    out["outcomes"] = outcomes
    return out


def format_cell(mean: float, ci: float, digits: int) -> str:
    if not math.isfinite(mean):
        return "-"
    if not math.isfinite(ci):
        return f"{mean:.{digits}f}"
    return f"{mean:.{digits}f} ± {ci:.{digits}f}"


def format_table(rows: list[dict]) -> str:
    """Markdown table of summary rows (mean ± 95 % CI over episodes), with the model share
    (the models named in the header when the rows share a library) and, for rows of a
    joint-action env, the budgets used."""
    names = {tuple(r.get("model_names", ())) for r in rows}
    share_title = "model share"
    if len(names) == 1 and next(iter(names)):
        share_title += " " + " / ".join(next(iter(names)))
    joint = any("budget_share" in r for r in rows)
    metrics = table.METRICS
    head = "| selector | episodes | " + " | ".join(m.title for m in metrics)
    head += f" | outcomes | {share_title} |" + (" budget share |" if joint else "")
    lines = [head, "|---|---:|" + "---:|" * len(metrics) + "---|---|" + ("---|" if joint else "")]
    for r in rows:
        cells = [format_cell(r[m.key], r[f"{m.key}_ci"], m.digits) for m in metrics]
        share = " / ".join(f"{v:.0%}" for v in r.get("model_share", []))
        outcomes = ", ".join(f"{n} {o}" for o, n in sorted(r.get("outcomes", {}).items()))
        line = f"| {r['selector']} | {r['episodes']} | " + " | ".join(cells)
        line += f" | {outcomes} | {share} |"
        if joint:
            line += f" {format_budget_share(r)} |"
        lines.append(line)
    return "\n".join(lines)


def format_budget_share(row: dict) -> str:
    """``"250x15 62%, 2000x30 38%"``: the budgets a row used, in budget order (1 % or more)."""
    pairs = zip(row.get("budget_names", []), row.get("budget_share", []), strict=True)
    used = [f"{name} {share:.0%}" for name, share in pairs if share >= 0.005]
    return ", ".join(used) or "-"
