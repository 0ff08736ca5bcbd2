"""Learning curves over seeds: the IQM band of ``train-selector --seeds`` runs.

Reads each run's ``seeds.json`` (``training.seeds``): every seed's validation return at
every evaluation. Writes one figure with, per run (algorithm), the IQM over seeds at each
evaluation and its 95 % stratified bootstrap band (``stats.curve_iqm``), the seeds as
thin lines and the shipped seed marked, and returns the numbers it drew.
"""

from __future__ import annotations

import os

import numpy as np

from ado_gym.artifacts import json_type, read_json
from ado_gym.errors import ArtifactError
from ado_gym.eval.stats import REPS, curve_iqm

#: Largest validation return read: the IQM band sums and squares returns over seeds and
#: resamples, which overflows float64 near 1e154; an episode return is nowhere near this.
MAX_RETURN = 1e100


def read_seeds(run: str) -> dict:
    """A multi-seed run's ``seeds.json``.

    Raises:
        ArtifactError: no ``seeds.json`` (not a ``train-selector --seeds`` folder), a key
            missing or of the wrong JSON type (``algo`` a string, ``selected_seed`` an int,
            ``seeds`` an object of int keys, each with int ``timesteps`` and numeric
            ``validation_return`` lists of one length, returns finite and at most
            ``MAX_RETURN`` in size, ``selected_seed`` one of them), or seeds evaluated at
            different timesteps.
    """
    path = os.path.join(run, "seeds.json")
    if not os.path.exists(path):
        raise ArtifactError(f"{run} has no seeds.json; pass the --out of `train-selector --seeds`")
    fix = "rerun `ado-gym train-selector --seeds`"

    def typed(value, name, kind):
        return json_type(value, name, kind, path, "seeds file", fix)

    doc = typed(read_json(path, "seeds file", fix), "the document", dict)
    typed(doc.get("algo"), "algo", str)
    typed(doc.get("selected_seed"), "selected_seed", int)
    seeds = typed(doc.get("seeds"), "seeds", dict)
    if not seeds:
        raise ArtifactError(f"seeds file {path} lists no seeds; {fix}")
    for key, entry in seeds.items():
        if not key.isdigit():
            raise ArtifactError(f"seeds file {path}: seed {key[:40]!r} is not an int; {fix}")
        entry = typed(entry, f"seeds.{key}", dict)
        steps = typed(entry.get("timesteps"), f"seeds.{key}.timesteps", list)
        returns = typed(entry.get("validation_return"), f"seeds.{key}.validation_return", list)
        for i, t in enumerate(steps):
            typed(t, f"seeds.{key}.timesteps[{i}]", int)
        for i, r in enumerate(returns):
            typed(r, f"seeds.{key}.validation_return[{i}]", (int, float))
            if not abs(r) <= MAX_RETURN:  # NaN fails too
                raise ArtifactError(
                    f"seeds file {path}: seeds.{key}.validation_return[{i}] is {r!r}, not a "
                    f"finite return of at most {MAX_RETURN:g} in size; {fix}"
                )
        if len(returns) != len(steps):
            raise ArtifactError(
                f"seeds file {path}: seed {key} has {len(returns)} returns for "
                f"{len(steps)} timesteps; {fix}"
            )
    if str(doc["selected_seed"]) not in seeds:
        raise ArtifactError(
            f"seeds file {path}: selected_seed {doc['selected_seed']} is not one of the seeds; "
            f"{fix}"
        )
    steps = {tuple(s["timesteps"]) for s in seeds.values()}
    if len(steps) != 1:
        raise ArtifactError(f"{path}: the seeds were evaluated at different timesteps")
    return doc


def summarize_curves(runs, reps: int = REPS, seed: int = 0) -> list[dict]:
    """Per run: {"run", "algo", "timesteps", "returns" (S, P), "seeds", "selected_seed",
    "iqm", "low", "high"} (the band of ``stats.curve_iqm``)."""
    out = []
    for run in runs:
        doc = read_seeds(run)
        seeds = sorted(doc["seeds"], key=int)
        returns = [doc["seeds"][s]["validation_return"] for s in seeds]
        band = curve_iqm(returns, reps, seed, run)
        out.append(
            {
                "run": run,
                "algo": doc["algo"],
                "timesteps": doc["seeds"][seeds[0]]["timesteps"],
                "returns": returns,
                "seeds": [int(s) for s in seeds],
                "selected_seed": doc["selected_seed"],
                **band,
            }
        )
    return out


def plot_curves(curves: list[dict], path: str) -> None:
    """IQM band per run against env steps; thin lines the seeds, dashed the shipped one."""
    from ado_gym.eval.plots import _plt, _save

    plt = _plt()
    fig, ax = plt.subplots(figsize=(6.4, 3.8))
    for c in curves:
        t = np.asarray(c["timesteps"], float)
        label = f"{c['algo'].upper()} IQM of {len(c['seeds'])} seeds"
        (line,) = ax.plot(t, c["iqm"], lw=2, label=label)
        ax.fill_between(t, c["low"], c["high"], color=line.get_color(), alpha=0.2)
        for s, r in zip(c["seeds"], c["returns"], strict=True):
            shipped = s == c["selected_seed"]
            ax.plot(
                t,
                r,
                "--" if shipped else "-",
                color=line.get_color(),
                lw=1.2 if shipped else 0.5,
                alpha=0.9 if shipped else 0.35,
                label=f"{c['algo'].upper()} seed {s} (shipped)" if shipped else None,
            )
    ax.set_xlabel("env steps (decisions)")
    ax.set_ylabel("validation return")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7)
    fig.tight_layout()
    _save(fig, path)


def format_curves(curves: list[dict]) -> str:
    """Markdown: per run, the IQM [CI] at the first and last evaluation and the shipped seed."""
    lines = [
        "| run | algo | seeds | first eval: steps, IQM [95 % CI] | last eval: steps, IQM "
        "[95 % CI] | shipped seed (its last return) |",
        "|---|---|---:|---|---|---|",
    ]
    for c in curves:
        cells = []
        for i in (0, -1):
            cells.append(
                f"{c['timesteps'][i]:,}: {c['iqm'][i]:.2f} [{c['low'][i]:.2f}, {c['high'][i]:.2f}]"
            )
        k = c["seeds"].index(c["selected_seed"])
        lines.append(
            f"| {c['run']} | {c['algo']} | {len(c['seeds'])} | {cells[0]} | {cells[1]} | "
            f"{c['selected_seed']} ({c['returns'][k][-1]:.2f}) |"
        )
    return "\n".join(lines)
