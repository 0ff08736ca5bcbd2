"""The learning curves' files: ``curves.json``, ``curves.md`` and ``curves.png``.

One curve per learner: its budget unit (``curves.UNITS``: recorded episodes, online
episodes, replay steps) and, per point, the budget n
in that unit, the validation successes out of the validation courses and their 95 %
Wilson interval. The plot has one panel per unit (the units do not share an axis).
"""

from __future__ import annotations

import json
import os

from ado_gym.eval.leaderboard.table import wilson
from ado_gym.io import atomic_write_text


def curves_doc(p, points, metas: dict) -> dict:
    """{protocol, validation, curves: {learner: {unit, points: [{budget, successes,
    courses, low, high}]}}} from the curve points (learner, unit, n, row) and each row's
    validation metas."""
    curves: dict[str, dict] = {}
    for learner, unit, n, row in points:
        ms = metas[row.label]
        k = sum(bool(m["metrics"]["success"]) for m in ms)
        low, high = wilson(k, len(ms))
        curve = curves.setdefault(learner, {"unit": unit, "points": []})
        curve["points"].append(
            {"budget": int(n), "successes": k, "courses": len(ms), "low": low, "high": high}
        )
    return {"protocol": p.name, "validation": [int(c) for c in p.validation], "curves": curves}


def format_curves(doc: dict) -> str:
    lines = [
        f"Validation success against training budget ({len(doc['validation'])} validation "
        "courses; 95 % Wilson intervals)",
        "",
        "| learner | budget | unit | successes | interval |",
        "|---|---:|---|---:|---|",
    ]
    for learner, curve in _by_unit(doc):
        for c in curve["points"]:
            lines.append(
                f"| {learner} | {c['budget']} | {curve['unit']} | "
                f"{c['successes']}/{c['courses']} | [{c['low']:.2f}, {c['high']:.2f}] |"
            )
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
