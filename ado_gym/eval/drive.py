"""``ado-gym drive`` and ``ado-gym drive-table``: selectors driving courses through the env.

Both use the env's own control cycle (``eval.runner.run_episode``), so a fixed
model, ADO and a learned selector are driven by exactly the same loop.
"""

from __future__ import annotations

import numpy as np

import ado_gym
from ado_gym.backends import check_backend, run_tasks
from ado_gym.config import check_number
from ado_gym.dynamics.library import MODEL_NAMES
from ado_gym.envs.config import EnvConfig
from ado_gym.terrain.courses import course_spec
from ado_gym.workers import interruptible


def selector_for(model_or_selector: str) -> str:
    """``M1`` -> ``fixed-m1``; selector specs pass through."""
    if model_or_selector in MODEL_NAMES:
        return f"fixed-{model_or_selector.lower()}"
    return model_or_selector


def env_id_for(course: str | None, env_id: str | None = None) -> str:
    """``env_id``, or without one the id whose course is ``course``'s kind: the procedural
    id for a course drawn per reset, ``ADOOffroad-v0`` otherwise."""
    if env_id is not None:
        return env_id
    drawn = course is not None and course_spec(course).drawn_per_reset
    return "ADOOffroadProcedural-v0" if drawn else "ADOOffroad-v0"


def env_kwargs_for(
    course: str | None, planner: str | None, perception: str | None, env_kwargs: dict | None
) -> dict:
    """``env_kwargs`` with the shortcuts that are not None set on top (None: the env's)."""
    shortcuts = {"course": course, "planner": planner, "perception": perception}
    return {**(env_kwargs or {}), **{k: v for k, v in shortcuts.items() if v is not None}}


def make_env(
    course: str | None = None,
    planner: str | None = None,
    perception: str | None = None,
    env_id: str | None = None,
    **kwargs,
):
    """``gym.make(env_id_for(course, env_id), **kwargs)`` with the shortcuts that are given
    (``course``, ``planner``, ``perception``; None keeps the env's value)."""
    import gymnasium as gym

    return gym.make(
        env_id_for(course, env_id), **env_kwargs_for(course, planner, perception, kwargs)
    )


def drive_episode(
    course: str | None,
    selector_spec: str,
    seed: int = 0,
    planner: str | None = None,
    perception: str | None = None,
    env_id: str | None = None,
    **env_kwargs,
):
    """One episode; returns (EpisodeRecord, course).

    ``course``, ``planner``, ``perception``: shortcuts for those env kwargs (None: the
    env's); ``env_id``: the registered id (default ``env_id_for(course)``); ``env_kwargs``:
    more ``gym.make`` kwargs.

    Raises:
        Interrupted: SIGINT or SIGTERM arrived (``workers.interruptible``).
    """
    from ado_gym.eval.runner import run_episode
    from ado_gym.policies.base import make_selector

    check_number("--seed", seed, 0, 2**32 - 1, integer=True)
    selector = make_selector(selector_for(selector_spec))
    with interruptible("drive", resumable=False):
        env = make_env(course, planner, perception, env_id, **env_kwargs)
        try:
            record = run_episode(env, selector, seed=seed)
            return record, env.unwrapped.course
        finally:
            env.close()


#: Classes where the cheap model's error is large (see the README's accuracy table).
HARD_CLASSES = ("sand", "stone_dust", "rock")


def terrain_changes(course, spacing: float = 0.05) -> list[float]:
    """Arc lengths (m) along the reference path where easy terrain turns into hard terrain."""
    s, smooth = classes_along_path(course, HARD_CLASSES, spacing)
    return [float(s[i]) for i in np.nonzero(~smooth[:-1] & smooth[1:])[0] + 1]


def classes_along_path(course, classes, spacing: float = 0.05) -> tuple[np.ndarray, np.ndarray]:
    """(arc lengths s (m), bool: the path is on one of ``classes`` there), sampled every
    ``spacing`` m; flickers shorter than 0.3 m are smoothed away (class-border noise)."""
    from ado_gym.planning.path import ReferencePath
    from ado_gym.terrain.classes import terrain_class

    path = ReferencePath(course.waypoints)
    s = np.arange(0.0, path.length, spacing)
    pts = np.array([path.point_at(v) for v in s])
    on = np.isin(course.label_at(pts), [terrain_class(c).id for c in classes])
    k = max(1, int(0.3 / spacing))
    return s, np.convolve(on.astype(float), np.ones(k) / k, mode="same") > 0.5


def switch_points(record, course) -> list[dict]:
    """Where the selector switched: new model, progress along the path, class under the
    robot, and the distance (m) ahead to the next easy-to-hard terrain change (negative:
    the change was already passed, i.e. the switch came late)."""
    changes = terrain_changes(course)
    out = []
    for step in record.switches:
        s = float(record.progress_m[step - 1])
        nearest = min(changes, key=lambda c: abs(c - s)) if changes else float("nan")
        out.append(
            {
                "step": step,
                "model": MODEL_NAMES[int(record.actions[step])],
                "progress_m": s,
                "terrain": int(record.terrain[step - 1]),
                "to_change_m": nearest - s,
            }
        )
    return out


def escalations(record, course, window_m: float = 3.0) -> list[dict]:
    """For each easy-to-hard terrain change on the path: where the selector first moved
    up from M1 within ``window_m`` of it (``lead_m`` > 0: that far before the change)."""
    out = []
    acts, prog = record.actions, record.progress_m
    for c in terrain_changes(course):
        lead = None
        for i in range(1, len(acts)):
            if abs(prog[i - 1] - c) <= window_m and acts[i] > 0 and acts[i - 1] == 0:
                lead = float(c - prog[i - 1])
                break
        out.append({"change_m": c, "lead_m": lead})
    return out


def _job(job):
    course, spec, seed, planner, perception, env_id, env_kwargs = job
    record, _ = drive_episode(course, spec, seed, planner, perception, env_id, **env_kwargs)
    m = dict(record.metrics)
    m.update(
        course=course,
        selector=record.selector,
        seed=seed,
        model_share=np.bincount(record.actions, minlength=len(MODEL_NAMES)).tolist(),
    )
    return m


def drive_table(
    courses=("flat", "testbed", "rocky"),
    selectors=("M1", "M2", "M3"),
    episodes: int = 5,
    planner: str | None = None,
    perception: str | None = None,
    workers: int = 2,
    first_seed: int = 0,
    backend: str = "local",
    address: str | None = None,
    env_id: str | None = None,
    env_kwargs: dict | None = None,
) -> list[dict]:
    """Every (course, selector, seed) episode's metrics, seeds first_seed .. + episodes - 1.

    Nothing is written: the rows are returned (``ado-gym drive-table --json-file`` writes them
    as JSON); episodes are not logged (``ado-gym compare`` logs its episodes).

    ``planner``, ``perception``: shortcuts for those env kwargs (None: the env's);
    ``env_id``: the registered id (default ``env_id_for(course)`` per course);
    ``env_kwargs``: more ``gym.make`` kwargs; ``backend``, ``address``: where the episodes
    run (``backends.run_tasks``).
    """
    from tqdm import tqdm

    from ado_gym.policies.base import make_selector

    check_number("--episodes", episodes, 1, integer=True)
    check_number("--first-seed", first_seed, 0, integer=True)
    check_number("--workers", workers, 1, integer=True)
    check_backend(backend, address)
    env_kwargs = dict(env_kwargs or {})
    for c in courses:  # fail early on bad names, before any worker starts
        spec = ado_gym.ENV_SPECS[env_id_for(c, env_id)]
        EnvConfig.from_kwargs(**{**spec, **env_kwargs_for(c, planner, perception, env_kwargs)})
    for s in selectors:
        make_selector(selector_for(s))
    jobs = [
        (c, s, k, planner, perception, env_id, env_kwargs)
        for c in courses
        for s in selectors
        for k in range(first_seed, first_seed + episodes)
    ]
    with tqdm(total=len(jobs), desc="drive") as bar:
        return run_tasks(
            _job,
            jobs,
            workers,
            backend=backend,
            address=address,
            on_result=lambda i, r: bar.update(),
            what="drive-table",
            resumable=False,
        )


def format_drive_table(rows: list[dict]) -> str:
    """Markdown: success, traversal, rollovers, error, inference time per (course, selector)."""
    keys = []
    for r in rows:
        if (r["course"], r["selector"]) not in keys:
            keys.append((r["course"], r["selector"]))
    lines = [
        "| course | selector | success | traversal s (successes) | rollovers | "
        "cross-track m | error e | error variance | inference ms/cycle | model share |",
        "|---|---|---:|---:|---:|---:|---:|---:|---:|---|",
    ]
    for course, sel in keys:
        rs = [r for r in rows if r["course"] == course and r["selector"] == sel]
        ok = [r["traversal_s"] for r in rs if r["success"]]
        lines.append(
            f"| {course} | {sel} | {sum(r['success'] for r in rs)}/{len(rs)} | {np.mean(ok):.1f} |"
            if ok
            else f"| {course} | {sel} | 0/{len(rs)} | - |"
        )
        share = np.sum([r["model_share"] for r in rs], axis=0)
        share = " / ".join(f"{v:.0%}" for v in share / max(share.sum(), 1))
        lines[-1] += (
            f" {sum(r['outcome'] == 'rollover' for r in rs)} | "
            f"{np.nanmean([r.get('cross_track_m', np.nan) for r in rs]):.3f} | "
            f"{np.mean([r['error_mean'] for r in rs]):.3f} | "
            f"{np.mean([r['error_var'] for r in rs]):.4f} | "
            f"{np.mean([r['inference_ms'] for r in rs]):.1f} | {share} |"
        )
    return "\n".join(lines)
