"""``ado-gym adapt``: the paper's Table II — adapting on the hard stretch, with and without
prior knowledge.

Conditions (each over the same seeds), named in the table's ``prior`` column:

- ``none``: every selector in ``selectors``, zero-shot (``competence_prior=None``);
- ``previous run``: every selector in ``prior_selectors``, starting from the competence
  map that one earlier zero-shot episode (the "previous run", seed ``prior_seed``) of
  ``ado-proactive`` left behind, as the paper's second run over the same route;
- ``shipped``: every selector in ``shipped_selectors`` with the env's own competence prior
  (the id's default, ``hazards-train`` on ``ADOOffroad-v0``, or the ``competence_prior`` of
  ``env_kwargs``); left out when the env has none.

Metrics are computed on the hard stretch only: the steps whose arc-length progress lies in
``hard_stretch(course)``; an episode stranded before it adds nothing to them, and the share
that got through the stretch and to the goal is reported beside them.
"""

from __future__ import annotations

import json
import os

import numpy as np

import ado_gym
from ado_gym.backends import check_backend
from ado_gym.envs.config import EnvConfig
from ado_gym.eval.batch import log_path, plan_jobs, read_logs, run_jobs
from ado_gym.eval.compare import check_run, check_selectors
from ado_gym.eval.drive import classes_along_path
from ado_gym.eval.metrics import format_cell, mean_ci
from ado_gym.io import atomic_write_text, holds_out_lock
from ado_gym.terrain.courses import course_spec, make_course

#: Metres of approach before the hard terrain that count: a proactive switch happens there.
LEAD_M = 1.0


def hard_stretch(
    course, cls: str = "rock", lead_m: float = LEAD_M, spacing: float = 0.05
) -> tuple[float, float]:
    """(start, end) arc length (m) of the longest contiguous run of ``cls`` along the path,
    starting ``lead_m`` early. On the testbed: the rocky hill (about 9.8 .. 13.4 m)."""

    s, on = classes_along_path(course, [cls], spacing)
    if not on.any():
        raise ValueError(f"course {course.name!r} has no {cls} on its path")
    best, start = (0, 0), None
    for i, v in enumerate(np.append(on, False)):
        if v and start is None:
            start = i
        elif not v and start is not None:
            if i - start > best[1] - best[0]:
                best = (start, i)
            start = None
    return max(0.0, float(s[best[0]]) - lead_m), float(s[best[1] - 1])


def stretch_metrics(arrays: dict, meta: dict, stretch: tuple[float, float]) -> dict:
    """Error e, its variance, inference ms/cycle and time spent (s) on the stretch."""
    s0, s1 = stretch
    prog = arrays["progress_m"]
    on = (prog >= s0) & (prog <= s1)
    err = arrays["errors"][np.arange(len(prog)), arrays["action"]]
    scored = on & (err >= 0)
    # time_s is the end of each step: the stretch starts at the end of the step before
    first = int(np.argmax(on)) if on.any() else 0
    t0 = arrays["time_s"][first - 1] if first > 0 else 0.0
    times = np.concatenate([[t0], arrays["time_s"][on]]) if on.any() else np.zeros(0)
    acts = arrays["action"][on]
    return {
        "error": float(err[scored].mean()) if scored.any() else np.nan,
        "error_var": float(err[scored].var()) if scored.any() else np.nan,
        "inference_ms": (
            float((arrays["latency_ms"] + arrays["overhead_ms"])[on].mean()) if on.any() else np.nan
        ),
        "stretch_s": float(times[-1] - times[0]) if len(times) > 1 else np.nan,
        "switches": int(np.count_nonzero(np.diff(acts))) if len(acts) > 1 else 0,
        "reached_end": bool(prog.max() >= s1),
        "success": bool(meta["metrics"]["success"]),
    }


@holds_out_lock("ado-gym adapt")
def adapt(
    env_id: str,
    out: str,
    episodes: int = 3,
    selectors=("ado-reactive", "ado-proactive"),
    prior_selectors=("ado-proactive",),
    workers: int = 2,
    prior_seed: int = 1000,
    env_kwargs: dict | None = None,
    progress: bool = True,
    backend: str = "local",
    address: str | None = None,
    shipped_selectors=("ado-proactive",),
) -> list[dict]:
    """Run the conditions and write ``adapt.md`` / ``adapt.json``; returns the rows.

    ``backend``, ``address``: where the episodes run (``backends.run_tasks``). The prior
    run is one episode in this process; the episodes that start from its competence map
    read it from ``OUT/prior_competence.npz``, so on a cluster of several machines OUT
    must be on a file system every node sees.
    """

    check_run(env_id, episodes)
    check_backend(backend, address)
    course = {**ado_gym.ENV_SPECS[env_id], **(env_kwargs or {})}.get("course")
    if course_spec(course).drawn_per_reset:
        raise ValueError(
            "adapt needs a named course (each procedural episode drives its own "
            "course, so there is no common hard stretch); use ADOOffroad-v0 or "
            '--env-kwargs \'{"course": "rocky"}\''
        )
    check_selectors(list(selectors) + list(prior_selectors) + list(shipped_selectors))
    env_kwargs = dict(env_kwargs or {})
    own_prior = EnvConfig.from_kwargs(
        **{**ado_gym.ENV_SPECS[env_id], **env_kwargs}
    ).competence_prior
    zero_shot = {**env_kwargs, "competence_prior": None}
    prior_path = os.path.abspath(os.path.join(out, "prior_competence.npz"))
    prior_dir = os.path.join(out, "prior_run")
    seeds = range(episodes)
    # the previous run: one proactive episode that leaves its competence map behind
    prior_job = plan_jobs(
        env_id,
        ["ado-proactive"],
        [prior_seed],
        prior_dir,
        {**zero_shot, "save_competence": prior_path},
    )
    if not os.path.exists(prior_path) and os.path.exists(prior_job[0].path):
        os.unlink(prior_job[0].path)  # its map is gone: record the run again
    run_jobs(prior_job, workers=1, progress=False)
    conditions = [(s, "none") for s in selectors] + [(s, "previous run") for s in prior_selectors]
    if own_prior:
        conditions += [(s, "shipped") for s in shipped_selectors]
    # condition -> (log folder, env kwargs, reset options)
    setups = {
        "none": ("no_prior", zero_shot, None),
        "previous run": ("prior", zero_shot, {"competence_prior": prior_path}),
        "shipped": ("shipped_prior", env_kwargs, None),
    }
    jobs = []
    for sel, prior in conditions:
        folder, kwargs, options = setups[prior]
        jobs += plan_jobs(env_id, [sel], seeds, os.path.join(out, folder), kwargs, options)
    run_jobs(jobs, workers=workers, progress=progress, backend=backend, address=address)
    rows = []
    stretch = None
    for sel, prior in conditions:
        sub = os.path.join(out, setups[prior][0])
        logs = read_logs([log_path(sub, sel, s) for s in seeds])
        if stretch is None and logs:
            stretch = hard_stretch(make_course(logs[0][1]["course"]))
        per = [stretch_metrics(a, m, stretch) for a, m in logs]
        row = {"selector": sel, "prior": prior, "episodes": len(per)}
        for key in ("error", "error_var", "inference_ms", "stretch_s", "switches"):
            row[key], row[f"{key}_ci"] = mean_ci([p[key] for p in per])
        row["success"] = float(np.mean([p["success"] for p in per])) if per else np.nan
        # on a world where a wrong model strands the crawler, not every run gets there
        row["reached"] = float(np.mean([p["reached_end"] for p in per])) if per else np.nan
        rows.append(row)
    if stretch is None:
        raise ValueError(f"no readable logs under {out}; delete the folder and rerun adapt")
    atomic_write_text(
        os.path.join(out, "adapt.md"),
        f"Table II analogue on {env_id}, hard stretch {stretch[0]:.1f}-"
        f"{stretch[1]:.1f} m of the path (mean ± 95 % CI)\n\n"
        f"{format_adapt(rows)}\n",
    )
    atomic_write_text(
        os.path.join(out, "adapt.json"),
        json.dumps({"env_id": env_id, "stretch_m": stretch, "rows": rows}, indent=2) + "\n",
    )
    return rows


def format_adapt(rows: list[dict]) -> str:
    lines = [
        "| selector | prior | episodes | error e | variance | inference ms/cycle | "
        "time on stretch s | switches | got through the stretch | success |",
        "|---|---|---:|---:|---:|---:|---:|---:|---:|---:|",
    ]
    for r in rows:
        lines.append(
            f"| {r['selector']} | {r['prior']} | {r['episodes']} | "
            f"{format_cell(r['error'], r['error_ci'], 3)} | "
            f"{format_cell(r['error_var'], r['error_var_ci'], 4)} | "
            f"{format_cell(r['inference_ms'], r['inference_ms_ci'], 1)} | "
            f"{format_cell(r['stretch_s'], r['stretch_s_ci'], 1)} | "
            f"{format_cell(r['switches'], r['switches_ci'], 1)} | {r['reached']:.2f} | "
            f"{r['success']:.2f} |"
        )
    return "\n".join(lines)
