"""``ado-gym switch-points``: where a selector changed model, against the hazards' onsets.

For every hazard of the course (``Course.hazards``: its kind and arc-length span
[s_start, s_end] along the path, m) and every episode that reached it:

- ``entered_on``: the model driving when the progress first passed ``s_start``;
- ``model``: the model driven most on the span (the one the selector chose for it);
- ``lead_m``: ``s_start`` minus the progress where the run of ``model`` that first reached
  into the span began. Positive: the selector was on it that many metres before the
  onset (a proactive switch); negative: it switched only inside the hazard.

Episodes are per-episode logs (``eval/logs``) of a named course; a procedurally drawn
course is rebuilt per episode, so it has no common hazards to line up.
"""

from __future__ import annotations

import functools
import glob
import json
import os

import numpy as np

from ado_gym.errors import ConfigError
from ado_gym.eval.logs import read_log, require_meta
from ado_gym.io import atomic_write_text, check_writable
from ado_gym.terrain.courses import course_spec, make_course


@functools.lru_cache(maxsize=4)
def course_hazards(name: str) -> tuple:
    """The hazard records of named course ``name``, built once (a course takes ~1.5 s)."""
    return tuple(make_course(name).hazards)


def log_files(paths) -> list[str]:
    """Per-episode logs (.npz) from files and folders (searched recursively), sorted."""
    files = []
    for p in paths:
        if os.path.isdir(p):
            files += glob.glob(os.path.join(p, "**", "*.npz"), recursive=True)
        elif os.path.isfile(p):
            files.append(p)
        else:
            raise ConfigError(f"{p} is neither a log file nor a folder; pass compare's --out")
    files = sorted(f for f in files if not os.path.basename(f).startswith("prior_"))
    if not files:
        raise ConfigError(f"no episode logs (.npz) under {', '.join(map(str, paths))}")
    return files


def hazard_leads(arrays: dict, hazards) -> list[dict]:
    """One row per hazard reached: kind, span (m), entered_on, model and lead_m (module doc).

    Args:
        arrays: an episode log's arrays (``progress_m`` (T,), ``action`` (T,) model index
            per env step, or (T, 2) model and budget on a joint env).
        hazards: the course's ``Hazard`` records.
    """
    prog = np.asarray(arrays["progress_m"], dtype=np.float64)
    act = np.asarray(arrays["action"])
    act = act[:, 0] if act.ndim == 2 else act
    rows = []
    for h in hazards:
        inside = np.flatnonzero((prog >= h.s_start) & (prog <= h.s_end))
        if len(inside) == 0:
            continue
        model = int(np.bincount(act[inside]).argmax())
        first = int(inside[np.argmax(act[inside] == model)])  # first step on it in the span
        start = first
        while start > 0 and act[start - 1] == model:  # back to where that run began
            start -= 1
        # progress at the end of the step before the run: where the switch was made
        switched_at = float(prog[start - 1]) if start > 0 else 0.0
        rows.append(
            {
                "kind": h.kind,
                "s_start": round(float(h.s_start), 2),
                "s_end": round(float(h.s_end), 2),
                "entered_on": int(act[inside[0]]),
                "model": model,
                "lead_m": round(float(h.s_start) - switched_at, 2),
            }
        )
    return rows


def switch_points(paths, selector: str | None = None, out: str | None = None) -> dict:
    """Hazard leads of every episode under ``paths`` (of ``selector`` only, if given).

    Args:
        out: the output folder ``write_switch_points`` will use, checked before any log
            is read (a file there is refused up front, not after the work).

    Returns:
        ``{"course", "model_names", "episodes": [{"selector", "seed", "outcome",
        "switches": [(progress m, from, to), ...], "hazards": [hazard_leads rows]}]}``.

    Raises:
        ConfigError: no logs, logs of a drawn course, or of several courses, or an
            ``out`` that cannot be a folder.
        ArtifactError: a log without a selector, course or seed in its meta.
    """
    if out is not None:
        check_writable(out, "--out", folder=True)
    episodes, course_name, names = [], None, None
    for f in log_files(paths):
        arrays, meta = read_log(f)
        require_meta(meta, f, "selector", "course", "seed")
        if selector is not None and meta["selector"] != selector:
            continue
        if course_spec(meta["course"]).drawn_per_reset:
            raise ConfigError(
                f"{f} drove a drawn {meta['course']!r} course: switch-points needs a named "
                "course (e.g. the logs of compare on ADOOffroad-v0)"
            )
        if course_name not in (None, meta["course"]):
            raise ConfigError(
                f"logs of two courses ({course_name}, {meta['course']}); pass one course's logs"
            )
        course_name = meta["course"]
        names = [str(n) for n in arrays["model_names"]]
        act = np.asarray(arrays["action"])
        act = act[:, 0] if act.ndim == 2 else act
        change = np.flatnonzero(np.diff(act)) + 1
        prog = np.asarray(arrays["progress_m"], dtype=np.float64)
        episodes.append(
            {
                "selector": meta["selector"],
                "seed": int(meta["seed"]),
                "outcome": str(meta["metrics"].get("outcome", "?")),
                "switches": [
                    (round(float(prog[i - 1]), 2), int(act[i - 1]), int(act[i])) for i in change
                ],
                "hazards": hazard_leads(arrays, course_hazards(course_name)),
                "_trace": (prog, act),
            }
        )
    if not episodes:
        raise ConfigError(f"no episode of selector {selector!r} under {', '.join(paths)}")
    return {"course": course_name, "model_names": names, "episodes": episodes}


def format_switch_points(result: dict) -> str:
    """Markdown: per hazard, over the episodes that reached it, the lead (mean, min, max),
    how many entered on the model they drove it with, and the model shares."""
    names = result["model_names"]
    by_hazard: dict[tuple, list[dict]] = {}
    for ep in result["episodes"]:
        for row in ep["hazards"]:
            by_hazard.setdefault((row["kind"], row["s_start"], row["s_end"]), []).append(row)
    lines = [
        "| hazard | span m | episodes reaching it | lead m (mean, min..max) | "
        "entered on its model | model driven on it |",
        "|---|---|---:|---:|---:|---|",
    ]
    for (kind, a, b), rows in sorted(by_hazard.items(), key=lambda kv: kv[0][1]):
        leads = np.array([r["lead_m"] for r in rows])
        ready = sum(r["entered_on"] == r["model"] for r in rows)
        counts = np.bincount([r["model"] for r in rows], minlength=len(names))
        shares = ", ".join(f"{names[i]} {c}" for i, c in enumerate(counts) if c)
        lines.append(
            f"| {kind} | {a:.1f}-{b:.1f} | {len(rows)} | {leads.mean():+.2f} "
            f"({leads.min():+.2f}..{leads.max():+.2f}) | {ready} of {len(rows)} | {shares} |"
        )
    return "\n".join(lines)


def write_switch_points(result: dict, out: str) -> None:
    """switches.md, switches.json and switches.png (the first episode) into ``out``."""
    from ado_gym.eval.plots import switch_figure

    check_writable(out, "--out", folder=True)
    os.makedirs(out, exist_ok=True)
    eps = result["episodes"]
    selectors = sorted({e["selector"] for e in eps})
    atomic_write_text(
        os.path.join(out, "switches.md"),
        f"Switch points of {', '.join(selectors)} on {result['course']} "
        f"({len(eps)} episodes): lead = metres before the hazard's onset at which the "
        "model it was driven with took over (negative: inside it)\n\n"
        f"{format_switch_points(result)}\n",
    )
    public = {**result, "episodes": [{k: v for k, v in e.items() if k != "_trace"} for e in eps]}
    atomic_write_text(os.path.join(out, "switches.json"), json.dumps(public, indent=2) + "\n")
    first = eps[0]
    switch_figure(
        *first["_trace"],
        course_hazards(result["course"]),
        result["model_names"],
        f"{first['selector']} seed {first['seed']} on {result['course']} ({first['outcome']})",
        os.path.join(out, "switches.png"),
    )
