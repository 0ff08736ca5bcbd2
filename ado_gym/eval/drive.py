"""``ado-gym drive`` and ``ado-gym drive-table``: selectors driving courses through the env.

Both use the env's own control cycle (``eval.runner.run_episode``), so a fixed
model, ADO and a learned selector are driven by exactly the same loop.
"""

from __future__ import annotations

from concurrent.futures import ProcessPoolExecutor

import numpy as np

from ado_gym.dynamics.library import MODEL_NAMES


def selector_for(model_or_selector: str) -> str:
    """``M1`` -> ``fixed-m1``; selector specs pass through."""
    if model_or_selector in MODEL_NAMES:
        return f"fixed-{model_or_selector.lower()}"
    return model_or_selector


def make_env(course: str, planner: str = "paper", perception: str = "camera",
             course_seed: int | None = None, **kwargs):
    import gymnasium as gym

    import ado_gym  # noqa: F401 - registers the ids

    env_id = "ADOOffroadProcedural-v0" if course == "procedural" else "ADOOffroad-v0"
    return gym.make(env_id, course=course, planner=planner, perception=perception, **kwargs)


def drive_episode(course: str, selector_spec: str, seed: int = 0, planner: str = "paper",
                  perception: str = "camera", **env_kwargs):
    """One episode; returns (EpisodeRecord, course)."""
    from ado_gym.eval.runner import run_episode
    from ado_gym.policies.base import make_selector

    selector = make_selector(selector_for(selector_spec))
    env = make_env(course, planner, perception, **env_kwargs)
    try:
        record = run_episode(env, selector, seed=seed)
        return record, env.unwrapped._loop.loop.course
    finally:
        env.close()


def switch_points(record, course) -> list[dict]:
    """Where the selector switched: position, new model, class under the robot, progress."""
    out = []
    for step in record.switches:
        out.append({"step": step, "model": MODEL_NAMES[int(record.actions[step])],
                    "progress_m": float(record.progress_m[step - 1]),
                    "terrain": int(record.terrain[step - 1])})
    return out


def _job(job):
    import torch

    torch.set_num_threads(1)  # one process per core
    course, spec, seed, planner, perception = job
    record, _ = drive_episode(course, spec, seed, planner, perception)
    m = dict(record.metrics)
    m.update(course=course, selector=record.selector, seed=seed,
             model_share=np.bincount(record.actions, minlength=len(MODEL_NAMES)).tolist())
    return m


def drive_table(courses, selectors, seeds: int, planner: str, perception: str,
                workers: int = 2) -> list[dict]:
    """Every (course, selector, seed) episode's metrics."""
    from tqdm import tqdm

    from ado_gym.policies.base import make_selector

    for s in selectors:
        make_selector(selector_for(s))  # fail early on bad names
    jobs = [(c, s, k, planner, perception) for c in courses for s in selectors
            for k in range(seeds)]
    if workers <= 1:
        return [_job(j) for j in tqdm(jobs, desc="drive")]
    with ProcessPoolExecutor(max_workers=workers) as pool:
        return list(tqdm(pool.map(_job, jobs), total=len(jobs), desc="drive"))


def format_drive_table(rows: list[dict]) -> str:
    """Markdown: success, traversal, rollovers, error, inference time per (course, selector)."""
    keys = []
    for r in rows:
        if (r["course"], r["selector"]) not in keys:
            keys.append((r["course"], r["selector"]))
    lines = ["| course | selector | success | traversal s (successes) | rollovers | "
             "error e | inference ms/cycle |", "|---|---|---:|---:|---:|---:|---:|"]
    for course, sel in keys:
        rs = [r for r in rows if r["course"] == course and r["selector"] == sel]
        ok = [r["traversal_s"] for r in rs if r["success"]]
        lines.append(
            f"| {course} | {sel} | {sum(r['success'] for r in rs)}/{len(rs)} | "
            f"{np.mean(ok):.1f} |" if ok else
            f"| {course} | {sel} | 0/{len(rs)} | - |")
        lines[-1] += (f" {sum(r['outcome'] == 'rollover' for r in rs)} | "
                      f"{np.nanmean([r['error_mean'] for r in rs]):.3f} | "
                      f"{np.mean([r['inference_ms'] for r in rs]):.1f} |")
    return "\n".join(lines)
