"""The learning curves' files: ``curves.json``, ``curves.md`` and ``curves.png``.

One curve per learner: its budget unit (``curves.UNITS``: recorded episodes, online
episodes, replay steps, online env steps) and, per point, the budget n in that unit, the
validation successes out of the validation courses, their 95 % Wilson interval, and the
mean inference per cycle (ms) and error of the point's episodes. ``best_learned`` names
the learned selector that did best on validation at its largest budget. The plot has one
panel per unit (the units do not share an axis).
"""

from __future__ import annotations

import json
import os

import numpy as np

from ado_gym.envs.episode_metrics import by_key
from ado_gym.eval.leaderboard.table import best, wilson
from ado_gym.io import atomic_write_text

#: Curves that are not candidates of ``best_learned``: ADO's prior, the reference the
#: learned selectors are measured against, and the branch route's PPO and DQN, which have
#: no row on the board (so no test result).
NOT_CANDIDATES = ("ado-proactive", "ppo-branches", "dqn-branches")


def curves_doc(p, points, metas: dict) -> dict:
    """{protocol, validation, curves: {learner: {unit, points: [{budget, successes,
    courses, low, high, inference_ms, error}]}}, best} from the curve points (learner,
    unit, n, row) and each row's validation metas; ``best`` is ``best_learned``'s."""
    curves: dict[str, dict] = {}
    for learner, unit, n, row in points:
        ms = metas[row.label]
        k = sum(bool(m["metrics"]["success"]) for m in ms)
        low, high = wilson(k, len(ms))
        curve = curves.setdefault(learner, {"unit": unit, "points": []})
        curve["points"].append(
            {
                "budget": int(n),
                "successes": k,
                "courses": len(ms),
                "low": low,
                "high": high,
                "inference_ms": _mean(ms, "inference_ms"),
                "error": _mean(ms, "error"),
            }
        )
    doc = {"protocol": p.name, "validation": [int(c) for c in p.validation], "curves": curves}
    return {**doc, "best": best_learned(doc, points, metas)}


def _mean(metas: list, key: str) -> float:
    """Mean of a ``METRICS`` entry over ``metas``, the episodes where it counts (an
    unscored error is left out); NaN where it counts in none."""
    values = [by_key()[key].value(m["metrics"]) for m in metas]
    values = [v for v in values if not np.isnan(v)]
    return float(np.mean(values)) if values else float("nan")


def last_points(points: list[tuple]) -> list[tuple]:
    """The points (learner, unit, n, row) at each learner's largest budget n."""
    largest: dict[str, int] = {}
    for learner, _, n, _ in points:
        largest[learner] = max(n, largest.get(learner, n))
    return [pt for pt in points if pt[2] == largest[pt[0]]]


def best_learned(doc: dict, points, metas: dict) -> dict | None:
    """The learned row that did best on the validation courses: each learner's point at
    its largest budget (the board row's budget where the protocol's largest curve size
    equals it, as the standard protocol's do), ranked as the board ranks (``table.best``:
    most successes, then least inference per cycle, a wall-clock measure); the curves
    of ``NOT_CANDIDATES`` are not candidates. {learner, unit, budget, successes,
    courses, inference_ms} from ``doc``'s curves and {spec, env_kwargs} of the point's
    row, or None without a candidate.
    """
    rows = {pt[0]: pt[3] for pt in last_points(points) if pt[0] not in NOT_CANDIDATES}
    if not rows:
        return None
    learner = best({k: metas[row.label] for k, row in rows.items()})
    curve = doc["curves"][learner]
    last = max(curve["points"], key=lambda c: c["budget"])
    keys = ("budget", "successes", "courses", "inference_ms")
    row = rows[learner]
    return {
        "learner": learner,
        "unit": curve["unit"],
        **{k: last[k] for k in keys},
        "spec": row.spec,
        "env_kwargs": dict(row.env_kwargs),
    }


def format_curves(doc: dict) -> str:
    lines = [
        f"Validation success against training budget ({len(doc['validation'])} validation "
        "courses; 95 % Wilson intervals)",
        "",
        "| learner | budget | unit | successes | interval | inference ms/cycle | error |",
        "|---|---:|---|---:|---|---:|---:|",
    ]
    for learner, curve in _by_unit(doc):
        for c in curve["points"]:
            lines.append(
                f"| {learner} | {c['budget']} | {curve['unit']} | "
                f"{c['successes']}/{c['courses']} | [{c['low']:.2f}, {c['high']:.2f}] | "
                f"{c['inference_ms']:.1f} | {c['error']:.3f} |"
            )
    best = doc.get("best")
    if best:
        lines += [
            "",
            f"Best learned selector on validation (largest budget of each; most successes, "
            f"then least inference): {best['learner']} ({best['budget']} {best['unit']}, "
            f"{best['successes']}/{best['courses']}, {best['inference_ms']:.1f} ms/cycle)",
        ]
    return "\n".join(lines)


def _units(doc: dict) -> list[str]:
    """The curves' units in the order they first appear."""
    return list(dict.fromkeys(c["unit"] for c in doc["curves"].values()))


def _by_unit(doc: dict) -> list[tuple[str, dict]]:
    """The curves grouped by unit (``_units``), then as they were made."""
    units = _units(doc)
    return sorted(doc["curves"].items(), key=lambda kv: units.index(kv[1]["unit"]))


def write_curves(p, points, metas: dict, folder: str) -> dict:
    """``curves_doc`` written to ``folder`` as JSON, markdown and the figure; returns it."""
    doc = curves_doc(p, points, metas)
    os.makedirs(folder, exist_ok=True)
    atomic_write_text(os.path.join(folder, "curves.json"), json.dumps(doc, indent=1) + "\n")
    atomic_write_text(os.path.join(folder, "curves.md"), format_curves(doc) + "\n")
    plot_curves(doc, os.path.join(folder, "curves.png"))
    return doc


def plot_curves(doc: dict, path: str) -> None:
    """Validation success rate against budget with Wilson intervals, one panel per unit
    (log x)."""
    from ado_gym.eval.plots import _plt, _save

    plt = _plt()
    units = _units(doc)
    fig, axes = plt.subplots(
        1, max(len(units), 1), figsize=(4.2 * max(len(units), 1), 3.8), squeeze=False
    )
    for ax, unit in zip(axes[0], units, strict=False):
        for learner, curve in doc["curves"].items():
            if curve["unit"] != unit:
                continue
            pts = curve["points"]
            n = [c["budget"] for c in pts]
            y = [c["successes"] / max(c["courses"], 1) for c in pts]
            low = [v - c["low"] for v, c in zip(y, pts, strict=True)]
            high = [c["high"] - v for v, c in zip(y, pts, strict=True)]
            ax.errorbar(n, y, yerr=[low, high], marker="o", capsize=3, label=learner)
        ax.set_xscale("log")
        ax.set_xlabel(unit)
        ax.set_ylim(-0.05, 1.05)
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7)
    axes[0][0].set_ylabel("validation success rate")
    fig.tight_layout()
    _save(fig, path)
