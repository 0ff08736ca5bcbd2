"""The leaderboard table: one row per selector over the protocol's test courses.

Columns: success (successes / episodes and the 95 % Wilson interval), traversal time of
the successes, error e, inference per cycle and return (mean ± 95 % Student-t
half-width, ``eval.metrics``), the IQM of the return with its stratified-bootstrap
interval and the probability of improvement of the return over the reference row
(rliable, ``eval.stats``), and what the row's training cost. Rows are ranked by success,
then by inference per cycle (cheaper first at equal success).

Written to OUT: ``leaderboard.md``, ``leaderboard.csv``, ``leaderboard.json`` and
``leaderboard.png`` (success against inference).
"""

from __future__ import annotations

import csv
import io
import json
import math
import os

from ado_gym.envs.episode_metrics import by_key
from ado_gym.eval import plots
from ado_gym.eval.metrics import format_cell, summarize
from ado_gym.eval.stats import statistics
from ado_gym.io import atomic_write_text

#: The summary metrics the board shows, in column order (titles and decimals: ``METRICS``).
BOARD_METRICS = ("success_traversal_s", "error", "inference_ms", "return")
#: z of a two-sided 95 % interval.
Z95 = 1.959963984540054


def wilson(successes: int, n: int, z: float = Z95) -> tuple[float, float]:
    """(low, high) of the Wilson score interval of a binomial proportion; (0, 1) for n = 0.

    Unlike the normal interval it stays inside [0, 1] and is not zero-width at 0 or n
    successes, which is where the board's rows mostly are.
    """
    if n == 0:
        return 0.0, 1.0
    p = successes / n
    centre = (p + z * z / (2 * n)) / (1 + z * z / n)
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / (1 + z * z / n)
    # at 0 or n successes the bound is exactly 0 or 1; in floats centre -/+ half can land
    # a rounding step inside it (0.9999999999999999 at 14 of 14), below the point itself
    low = 0.0 if successes == 0 else max(0.0, centre - half)
    high = 1.0 if successes == n else min(1.0, centre + half)
    return low, high


def same_episodes(metas: dict[str, list[dict]]) -> list[list[str]]:
    """Groups of rows (two or more, in ``metas`` order) whose episodes have every metric
    equal on every course: rows that drove the same episodes (e.g. a learner that plays
    one arm and the fixed selector of that arm), which a table of means cannot show."""
    groups: dict[str, list[str]] = {}
    for label, ms in metas.items():
        key = json.dumps([m["metrics"] for m in ms], sort_keys=True, default=float)
        groups.setdefault(key, []).append(label)
    return [g for g in groups.values() if len(g) > 1]


def best(candidates: dict[str, list[dict]]) -> str:
    """The candidate with most successes, then least inference per cycle (then first)."""

    def key(label):
        ms = candidates[label]
        success = sum(bool(m["metrics"]["success"]) for m in ms)
        inference = sum(m["metrics"]["inference_ms"] for m in ms) / max(len(ms), 1)
        return (-success, inference)

    return min(candidates, key=key)


def board_doc(protocol, rows, metas: dict, budgets: dict, reference: str) -> dict:
    """The table as JSON-able data: protocol, reference and ranked rows."""
    ran = {r.label: metas[r.label] for r in rows if metas.get(r.label)}
    stats = statistics(ran, reference=reference if reference in ran else None)
    entries = []
    for r in rows:
        ms = ran.get(r.label)
        if not ms:
            continue
        summary = summarize(r.label, ms)
        k = sum(bool(m["metrics"]["success"]) for m in ms)
        low, high = wilson(k, len(ms))
        iqm = stats["iqm"][r.label]["return"]
        poi = stats["improvement"].get(r.label, {}).get("return")
        entries.append(
            {
                "label": r.label,
                "spec": r.spec,
                "env_kwargs": r.env_kwargs,
                "training": r.training,
                "budget": budgets.get(r.label, {}),
                "episodes": len(ms),
                "successes": k,
                "success": k / len(ms),
                "success_low": low,
                "success_high": high,
                **{key: summary[key] for key in summary if key.split("_ci")[0] in BOARD_METRICS},
                "outcomes": summary["outcomes"],
                "return_iqm": iqm,
                "return_poi": poi,
            }
        )
    entries.sort(key=lambda e: (-e["success"], e["inference_ms"]))
    for rank, e in enumerate(entries, 1):
        e["rank"] = rank
    return {
        "protocol": protocol.name,
        "env_id": protocol.env_id,
        "env_kwargs": protocol.env_kwargs,
        "courses": {
            "train": list(protocol.train),
            "validation": list(protocol.validation),
            "test": list(protocol.test),
        },
        "reference": stats["reference"],
        "rows": entries,
        "same_episodes": same_episodes(ran),
    }


def _interval(d: dict | None, digits: int) -> str:
    if not d or d.get("low") is None:
        return "-"
    point = d.get("iqm", d.get("p"))
    return f"{point:.{digits}f} [{d['low']:.{digits}f}, {d['high']:.{digits}f}]"


def _budget(b: dict) -> str:
    if not b.get("episodes"):
        return "none"
    if b.get("shipped"):
        return f"{b['episodes']} ep (the shipped prior's)"
    text = f"{b['episodes']} ep, {b['env_steps']} steps, {b['cpu_s'] / 3600:.2f} CPU-h"
    if b.get("replay_steps"):
        text += f", {b['replay_steps']} replay steps"
    tuning = b.get("tuning", {})
    if tuning.get("episodes"):
        text += f"; tuned: {tuning['episodes']} validation ep, {tuning['cpu_s'] / 3600:.2f} CPU-h"
    return text


HEADER = (
    "| # | selector | trained on | success | "
    + " | ".join(by_key()[k].title for k in BOARD_METRICS)
    + " | IQM return | P(return > ref) |"
)


def format_same(doc: dict) -> str:
    """The line under the table naming rows with the same episodes ('' if none)."""
    groups = doc.get("same_episodes") or []
    if not groups:
        return ""
    names = "; ".join(" = ".join(f"`{label}`" for label in g) for g in groups)
    return f"Rows with the same episodes on every course (every metric equal): {names}."


def format_board(doc: dict) -> str:
    digits = {k: m.digits for k, m in by_key().items()}
    lines = [HEADER, "|---:|---|---|---:|" + "---:|" * len(BOARD_METRICS) + "---:|---:|"]
    for e in doc["rows"]:
        lines.append(
            f"| {e['rank']} | {e['label']} | {_budget(e['budget'])} | "
            f"{e['successes']}/{e['episodes']} [{e['success_low']:.2f}, "
            f"{e['success_high']:.2f}] | "
            + "".join(f"{format_cell(e[k], e[f'{k}_ci'], digits[k])} | " for k in BOARD_METRICS)
            + f"{_interval(e['return_iqm'], 1)} | {_interval(e['return_poi'], 2)} |"
        )
    return "\n".join(lines)


CSV_KEYS = (
    "rank",
    "label",
    "spec",
    "training",
    "episodes",
    "successes",
    "success",
    "success_low",
    "success_high",
    *(x for k in BOARD_METRICS for x in (k, f"{k}_ci")),
)


def to_csv(doc: dict) -> str:
    buf = io.StringIO()
    w = csv.writer(buf)
    w.writerow(
        [*CSV_KEYS, "train_episodes", "train_env_steps", "train_cpu_s"]
        + ["tune_episodes", "tune_cpu_s", "return_poi"]
    )
    for e in doc["rows"]:
        b, poi = e["budget"], e["return_poi"] or {}
        tune = b.get("tuning", {})
        w.writerow(
            [e[k] for k in CSV_KEYS]
            + [b.get("episodes", 0), b.get("env_steps", 0), b.get("cpu_s", 0.0)]
            + [tune.get("episodes", 0), tune.get("cpu_s", 0.0), poi.get("p")]
        )
    return buf.getvalue()


def write_board(
    protocol, rows, metas: dict, budgets: dict, out: str, reference: str, planned=None, absent=()
) -> dict:
    """``board_doc`` written to OUT as markdown, CSV, JSON and the figure; returns it.

    ``planned``: the protocol's number of test courses when ``protocol.test`` holds only
    those finished so far (``eval.leaderboard.report``); the title says it is partial.
    ``absent``: rows of the board with no test episode yet, named in a partial title.
    """
    doc = board_doc(protocol, rows, metas, budgets, reference)
    os.makedirs(out, exist_ok=True)
    n = len(protocol.test)
    courses = f"{n} test courses" if planned is None else f"{n} of {planned} test courses"
    title = (
        f"Selector leaderboard, protocol {protocol.name!r}: {protocol.env_id}, {courses} "
        f"(seeds {protocol.test[0]}-{protocol.test[-1]}), one episode each; "
        f"probability of improvement against {doc['reference']}"
    )
    if planned is not None:
        doc["planned_test_courses"] = int(planned)
        doc["rows_not_run_yet"] = list(absent)
        behind = f"; not run yet: {', '.join(absent)}" if absent else ""
        title = f"PARTIAL ({n} of {planned} test courses{behind}). {title}"
    same = format_same(doc)
    body = format_board(doc) + (f"\n\n{same}" if same else "")
    atomic_write_text(os.path.join(out, "leaderboard.md"), f"{title}\n\n{body}\n")
    atomic_write_text(os.path.join(out, "leaderboard.csv"), to_csv(doc))
    atomic_write_text(
        os.path.join(out, "leaderboard.json"), json.dumps(doc, indent=1, default=float) + "\n"
    )
    plots.success_inference(doc["rows"], os.path.join(out, "leaderboard.png"))
    return doc
