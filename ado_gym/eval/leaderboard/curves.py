"""Learning curves of the board's learners: validation success against training data.

ADO's prior and the supervised selector are fitted to the first n recorded training
episodes (course-major: M1, M2, M3 on the first training course, then the next course),
for each n of ``Protocol.curve_sizes`` up to the number recorded, and each fit drives the
validation courses. The supervised selector needs episodes of every model, so it skips
the sizes that do not hold one of each. Nothing here looks at the test courses.

Written to ``OUT/curves/``: ``logs/``, the fitted files, ``curves.json``, ``curves.md``
and ``curves.png``.
"""

from __future__ import annotations

import json
import os

from ado_gym.eval.batch import read_logs
from ado_gym.eval.leaderboard.jobs import phase_jobs, row_labels, run_phase
from ado_gym.eval.leaderboard.protocol import Protocol, Row
from ado_gym.eval.leaderboard.table import wilson
from ado_gym.io import atomic_write_text


def recorded_order(out: str) -> list[str]:
    """The recorded training logs, course-major (course seed, then model)."""
    root = os.path.join(out, "train", "logs")
    paths = []
    for model in sorted(os.listdir(root)):
        folder = os.path.join(root, model)
        paths += [os.path.join(folder, f) for f in os.listdir(folder) if f.endswith(".npz")]
    return sorted(paths, key=lambda p: (os.path.basename(p), p))


def _fitted_rows(p: Protocol, out: str, threshold: float) -> list[tuple[str, int, Row]]:
    """(learner, n, row) for every curve point, fitting what is not on disk yet."""
    from ado_gym.eval.prior import fit_prior
    from ado_gym.policies.supervised import fit_supervised, save_supervised

    order = recorded_order(out)
    folder = os.path.join(out, "curves")
    os.makedirs(folder, exist_ok=True)
    points = []
    for n in sorted({min(n, len(order)) for n in p.curve_sizes}):
        first = order[:n]
        prior = os.path.abspath(os.path.join(folder, f"prior_{n}.npz"))
        if not os.path.exists(prior):
            fit_prior(first)[0].save(prior)
        env = {"competence_prior": prior, "eta": p.eta}
        points.append(("ado-proactive", n, Row(f"ado-proactive-{n}", "ado-proactive", env)))
        models = {os.path.basename(os.path.dirname(f)) for f in first}
        if len(models) < 3:  # the supervised selector needs an episode of every model
            continue
        path = os.path.abspath(os.path.join(folder, f"supervised_{n}.npz"))
        if not os.path.exists(path):
            save_supervised(path, fit_supervised(read_logs(first)))
        spec = f"supervised:path={path},threshold={threshold:g}"
        points.append(("supervised", n, Row(f"supervised-{n}", spec, env)))
    return points


def learning_curves(p: Protocol, out: str, threshold: float, **run) -> dict:
    """Run every curve point on the validation courses; returns and writes the curves."""
    points = _fitted_rows(p, out, threshold)
    rows = [row for _, _, row in points]
    jobs = phase_jobs(p, os.path.join(out, "curves"), "validation", p.validation, rows)
    metas = run_phase(jobs, row_labels(jobs, rows), **run)
    curves: dict[str, list[dict]] = {}
    for learner, n, row in points:
        ms = metas[row.label]
        k = sum(bool(m["metrics"]["success"]) for m in ms)
        low, high = wilson(k, len(ms))
        curves.setdefault(learner, []).append(
            {"episodes": n, "successes": k, "courses": len(ms), "low": low, "high": high}
        )
    doc = {"protocol": p.name, "validation": list(p.validation), "curves": curves}
    folder = os.path.join(out, "curves")
    atomic_write_text(os.path.join(folder, "curves.json"), json.dumps(doc, indent=1) + "\n")
    lines = [
        f"Validation success against recorded training episodes ({len(p.validation)} "
        "validation courses; 95 % Wilson intervals)",
        "",
        "| learner | training episodes | successes | interval |",
        "|---|---:|---:|---|",
    ]
    for learner, pts in curves.items():
        for c in pts:
            lines.append(
                f"| {learner} | {c['episodes']} | {c['successes']}/{c['courses']} | "
                f"[{c['low']:.2f}, {c['high']:.2f}] |"
            )
    atomic_write_text(os.path.join(folder, "curves.md"), "\n".join(lines) + "\n")
    _plot(curves, os.path.join(folder, "curves.png"))
    return doc


def _plot(curves: dict, path: str) -> None:
    from ado_gym.eval.plots import _plt, _save

    plt = _plt()
    fig, ax = plt.subplots(figsize=(5.5, 3.8))
    for learner, pts in curves.items():
        n = [c["episodes"] for c in pts]
        y = [c["successes"] / c["courses"] for c in pts]
        low = [v - c["low"] for v, c in zip(y, pts, strict=True)]
        high = [c["high"] - v for v, c in zip(y, pts, strict=True)]
        ax.errorbar(n, y, yerr=[low, high], marker="o", capsize=3, label=learner)
    ax.set_xscale("log")
    ax.set_xlabel("recorded training episodes")
    ax.set_ylabel("validation success rate")
    ax.set_ylim(-0.05, 1.05)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    _save(fig, path)
