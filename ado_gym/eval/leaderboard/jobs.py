"""The leaderboard's episodes: one job per row and course, run and grouped by row."""

from __future__ import annotations

import json
import os

from ado_gym.eval.batch import Job, run_jobs, selector_slug
from ado_gym.eval.leaderboard.protocol import Protocol


def phase_jobs(p: Protocol, out: str, split: str, courses, rows) -> list[Job]:
    """One job per row x course, course-major (an interrupted phase covers every row on
    the first courses). The episode seed is the course seed."""
    jobs = []
    for c in courses:
        for row in rows:
            kwargs = {**p.course_kwargs(split, c), **row.env_kwargs}
            path = os.path.join(out, "logs", selector_slug(row.label), f"seed_{int(c):03d}.npz")
            jobs.append(Job(p.env_id, json.dumps(kwargs, sort_keys=True), row.spec, int(c), path))
    return jobs


def run_phase(jobs, label_of, workers, backend, address, progress) -> dict[str, list[dict]]:
    """Run (or reuse) the jobs; returns {row label: metas}."""
    metas = run_jobs(jobs, workers=workers, progress=progress, backend=backend, address=address)
    out: dict[str, list[dict]] = {}
    for job, meta in zip(jobs, metas, strict=True):
        out.setdefault(label_of[job.path], []).append(meta)
    return out


def row_labels(jobs, rows) -> dict[str, str]:
    per_folder = {selector_slug(r.label): r.label for r in rows}
    return {j.path: per_folder[os.path.basename(os.path.dirname(j.path))] for j in jobs}


def cost(metas: list[dict]) -> dict:
    """Episodes, env steps and CPU seconds (each episode's wall time on one core)."""
    return {
        "episodes": len(metas),
        "env_steps": int(sum(m["metrics"].get("decisions", 0) for m in metas)),
        "cpu_s": float(sum(m.get("wall_s", 0.0) for m in metas)),
    }
