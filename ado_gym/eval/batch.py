"""Many episodes of many selectors, in worker processes, resumable.

Each (selector, seed) episode writes one log (``eval.logs``) under
``OUT/logs/<selector>/seed_<n>.npz``. A rerun with the same output folder
skips episodes whose log is already there and readable, so an interrupted run
loses at most the episodes in flight; a corrupt log is reported by name and
recorded again.
"""

from __future__ import annotations

import dataclasses
import json
import os
import re
import sys
from concurrent.futures import ProcessPoolExecutor, as_completed

from ado_gym.eval.logs import LogError, read_log, write_log


@dataclasses.dataclass(frozen=True)
class Job:
    """One episode to run.

    Attributes:
        env_id: registered env id. env_kwargs_json: ``gym.make`` kwargs as JSON (hashable).
        selector: selector spec (``make_selector``). seed: episode seed. path: log file.
        options_json: ``env.reset`` options as JSON.
    """

    env_id: str
    env_kwargs_json: str
    selector: str
    seed: int
    path: str
    options_json: str = "{}"


def selector_slug(spec: str) -> str:
    """File-name-safe folder name of a selector spec: ``ppo:runs/a.zip`` -> ``ppo_runs_a.zip``."""
    return re.sub(r"[^A-Za-z0-9._=-]+", "_", spec).strip("_")


def log_path(out_dir: str, spec: str, seed: int) -> str:
    return os.path.join(out_dir, "logs", selector_slug(spec), f"seed_{seed:03d}.npz")


def plan_jobs(
    env_id: str,
    selectors,
    seeds,
    out_dir: str,
    env_kwargs: dict | None = None,
    options: dict | None = None,
) -> list[Job]:
    """Jobs for every selector x seed, seed-major: an interrupted run has covered every
    selector on the first seeds rather than a few selectors on all seeds."""
    kw = json.dumps(env_kwargs or {}, sort_keys=True)
    opt = json.dumps(options or {}, sort_keys=True)
    folders: dict[str, str] = {}
    for s in selectors:
        other = folders.setdefault(selector_slug(s), s)
        if other != s:
            raise ValueError(
                f"selectors {other!r} and {s!r} would share the log folder "
                f"{selector_slug(s)!r}; give one of them a different spelling"
            )
    return [
        Job(env_id, kw, s, int(seed), log_path(out_dir, s, seed), opt)
        for seed in seeds
        for s in selectors
    ]


def selector_identity(selector) -> str:
    """What a selector really runs: its weights or the hash of its file, not just its spec.

    A log is reused only if this is unchanged, so rerunning ``sweep`` or retraining into
    the same path invalidates the episodes recorded with the old weights.
    """
    import hashlib

    path = getattr(selector, "path", None)
    if path:
        with open(path, "rb") as fh:
            return f"{selector.name} sha256:{hashlib.sha256(fh.read()).hexdigest()[:16]}"
    weights = [getattr(selector, k) for k in ("alpha", "beta", "gamma") if hasattr(selector, k)]
    return f"{selector.name} {weights}" if weights else selector.name


_ENVS: dict = {}


def _env_for(env_id: str, kwargs_json: str):
    """One env per (id, kwargs) per process: building the library and the world is slow."""
    key = (env_id, kwargs_json)
    if key not in _ENVS:
        import gymnasium as gym

        import ado_gym  # noqa: F401 - registers the ids in a fresh process

        _ENVS[key] = gym.make(env_id, **json.loads(kwargs_json))
    return _ENVS[key]


def _init_worker() -> None:
    import torch

    torch.set_num_threads(1)  # one process per core; more threads thrash on 2 cores


def run_job(job: Job) -> dict:
    """Run one episode, write its log; returns the log's meta (with ``metrics``)."""
    from ado_gym.eval.runner import run_episode
    from ado_gym.policies.base import make_selector

    env = _env_for(job.env_id, job.env_kwargs_json)
    selector = make_selector(job.selector)
    if hasattr(selector, "check_space"):
        selector.check_space(env.observation_space)
    options = json.loads(job.options_json) or None
    record = run_episode(env, selector, seed=job.seed, options=options, record_log=True)
    base = env.unwrapped
    meta = {
        "env_id": job.env_id,
        "env_kwargs": json.loads(job.env_kwargs_json),
        "selector": job.selector,
        "selector_identity": selector_identity(selector),
        "seed": job.seed,
        "options": options or {},
        "course": base.course.name,
        "metrics": record.metrics,
    }
    write_log(job.path, record.log, meta)
    return meta


def run_jobs(jobs: list[Job], workers: int = 2, progress: bool = True) -> list[dict]:
    """Run the jobs whose logs are missing or corrupt; returns every job's meta, in order.

    A KeyboardInterrupt stops the pool; logs already written stay and are reused next time.
    """
    from tqdm import tqdm

    from ado_gym.policies.base import make_selector

    metas: dict[str, dict] = {}
    todo = []
    identity: dict[str, str] = {}
    for job in jobs:
        if os.path.exists(job.path):
            try:
                meta = read_log(job.path)[1]
            except LogError as exc:
                print(f"warning: {exc}; recording it again", file=sys.stderr)
            else:
                _check_same_run(job, meta)
                if job.selector not in identity:
                    identity[job.selector] = selector_identity(make_selector(job.selector))
                if meta.get("selector_identity", identity[job.selector]) == identity[job.selector]:
                    metas[job.path] = meta
                    continue
                print(
                    f"note: {job.path} was recorded with {meta['selector_identity']}, "
                    f"now {identity[job.selector]}; recording it again",
                    file=sys.stderr,
                )
        todo.append(job)
    if todo:
        bar = tqdm(total=len(todo), desc="episodes", disable=not progress)
        if workers <= 1 or len(todo) == 1:
            _init_worker()
            for job in todo:
                metas[job.path] = run_job(job)
                bar.update()
        else:
            import multiprocessing as mp

            with ProcessPoolExecutor(
                max_workers=min(workers, len(todo)),
                mp_context=mp.get_context("spawn"),
                initializer=_init_worker,
            ) as pool:
                try:
                    futures = {pool.submit(run_job, j): j for j in todo}
                    for fut in as_completed(futures):
                        metas[futures[fut].path] = fut.result()
                        bar.update()
                except BaseException:
                    pool.shutdown(wait=False, cancel_futures=True)
                    raise
        bar.close()
    return [metas[j.path] for j in jobs]


def _check_same_run(job: Job, meta: dict) -> None:
    """A finished log is reused only for the same env, kwargs, options, selector and seed."""
    want = {
        "env_id": job.env_id,
        "env_kwargs": json.loads(job.env_kwargs_json),
        "options": json.loads(job.options_json),
        "selector": job.selector,
        "seed": job.seed,
    }
    have = {k: meta.get(k) for k in want}
    have["options"] = have["options"] or {}
    if have != want:
        diff = {k: (have[k], want[k]) for k in want if have[k] != want[k]}
        raise ValueError(
            f"{job.path} was recorded for another run ({diff}, as (logged, "
            "asked)); use another --out folder or delete the old logs"
        )


def read_logs(paths, warn=True) -> list[tuple[dict, dict]]:
    """(arrays, meta) of every readable log; unreadable ones are reported by name, skipped."""
    out = []
    for p in paths:
        try:
            out.append(read_log(p))
        except LogError as exc:
            if warn:
                print(f"warning: skipping {exc}", file=sys.stderr)
    return out
