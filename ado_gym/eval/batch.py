"""Many episodes of many selectors, in worker processes or on a Ray cluster, resumable.

Each (selector, seed) episode writes one log (``eval.logs``) under
``OUT/logs/<selector>/seed_<n>.npz``. A worker runs the episode and returns the log's
bytes; this process (the driver) writes them atomically, so a worker on another node
needs no shared file system and a worker killed mid-episode leaves nothing behind. A
rerun with the same output folder skips episodes whose log is already there and
readable, so an interrupted run loses at most the episodes in flight; a corrupt log is
reported by name and recorded again. Where the episodes run is ``backends.run_tasks``'s
``backend`` (local processes or Ray).
"""

from __future__ import annotations

import atexit
import dataclasses
import json
import os
import re
import sys
import time

import ado_gym
from ado_gym.backends import check_backend, run_tasks
from ado_gym.dynamics.library import DEFAULT_MODELS, load_library
from ado_gym.envs.config import EnvConfig
from ado_gym.errors import ConfigError
from ado_gym.eval.env_pool import EnvPool
from ado_gym.eval.logs import LogError, encode_log, read_log
from ado_gym.io import atomic_write_bytes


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


def check_env_kwargs(env_id: str, env_kwargs: dict | None) -> None:
    """The env's settings, checked in this process before any worker builds a world.

    Raises:
        ConfigError: an unknown env id, kwargs that are not a JSON object, a bad key, or
            a plug-in model that does not build or breaks the rollout protocol.
    """
    if env_id not in ado_gym.ENV_SPECS:
        raise ConfigError(f"unknown env {env_id!r}; valid: {', '.join(ado_gym.ENV_IDS)}")
    if env_kwargs is not None and not isinstance(env_kwargs, dict):
        raise ConfigError(f"env kwargs must be a JSON object, got {env_kwargs!r}")
    cfg = EnvConfig.from_kwargs(**{**ado_gym.ENV_SPECS[env_id], **(env_kwargs or {})})
    if cfg.models != DEFAULT_MODELS:  # plug-ins: built and probed here, not in every worker
        load_library(models=cfg.models)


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
    check_env_kwargs(env_id, env_kwargs)
    kw = json.dumps(env_kwargs or {}, sort_keys=True)
    opt = json.dumps(options or {}, sort_keys=True)
    folders: dict[str, str] = {}
    for s in selectors:
        other = folders.setdefault(selector_slug(s), s)
        if other != s:
            raise ConfigError(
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


#: The envs of the episodes this process runs (``run_job``): opened by the first episode
#: (after ``_init_worker``), closed by ``_close_pool`` when the process is done with them.
_POOL: EnvPool | None = None
_closed_at_exit = False  # whether ``_close_pool`` is registered with atexit


def _open_pool() -> EnvPool:
    """This process's env pool, opened if there is none (or it was closed)."""
    global _POOL, _closed_at_exit
    if _POOL is None or _POOL.closed:
        _POOL = EnvPool()
        if not _closed_at_exit:
            # a worker process ends through sys.exit (the process pool's and Ray's do):
            # its envs are closed then; the driver closes its own after the run
            atexit.register(_close_pool)
            _closed_at_exit = True
    return _POOL


def _close_pool() -> None:
    """Close this process's envs, if it has any."""
    global _POOL
    pool, _POOL = _POOL, None
    if pool is not None:
        pool.close()


def _init_worker() -> None:
    import torch

    torch.set_num_threads(1)  # one process per core; more threads thrash on 2 cores
    _open_pool()


def run_job(job: Job) -> tuple[dict, bytes]:
    """Run one episode; returns the log's meta (with ``metrics``) and the log file's bytes
    (``logs.encode_log``), which the driver writes to ``job.path``."""
    from ado_gym.eval.runner import run_episode
    from ado_gym.policies.base import make_selector

    env = _open_pool().get(job.env_id, job.env_kwargs_json)
    selector = make_selector(job.selector)
    if hasattr(selector, "check_space"):
        selector.check_space(env.observation_space)
    options = json.loads(job.options_json) or None
    t0 = time.perf_counter()
    record = run_episode(env, selector, seed=job.seed, options=options, record_log=True)
    wall_s = time.perf_counter() - t0
    base = env.unwrapped
    meta = {
        "env_id": job.env_id,
        "env_kwargs": json.loads(job.env_kwargs_json),
        "selector": job.selector,
        "selector_identity": selector_identity(selector),
        "seed": job.seed,
        "options": options or {},
        "course": base.course.name,
        "course_seed": base.course.seed,  # None on a fixed course
        "metrics": record.metrics,
        "wall_s": wall_s,  # the episode's wall time in its worker (what training budgets add)
    }
    return meta, encode_log(record.log, meta)


def run_jobs(
    jobs: list[Job],
    workers: int = 2,
    progress: bool = True,
    backend: str = "local",
    address: str | None = None,
) -> list[dict]:
    """Run the jobs whose logs are missing or corrupt; returns every job's meta, in order.

    Each finished episode's log is written here as it arrives. SIGINT or SIGTERM stops
    every worker (``backends.run_tasks``) and raises ``Interrupted``; logs already
    written stay and are reused next time. ``backend``, ``address``: see ``run_tasks``.
    """
    from tqdm import tqdm

    from ado_gym.policies.base import make_selector

    check_backend(backend, address)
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

        def done(i: int, result: tuple[dict, bytes]) -> None:
            meta, data = result
            atomic_write_bytes(todo[i].path, data)
            metas[todo[i].path] = meta
            bar.update()

        try:
            run_tasks(
                run_job,
                todo,
                workers,
                backend=backend,
                address=address,
                on_result=done,
                what="episodes",
                initializer=_init_worker,
            )
        finally:
            bar.close()
            _close_pool()  # the envs of episodes run in this process (one worker or one job)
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
        raise ConfigError(
            f"{job.path} was recorded for another run ({diff}, as (logged, "
            "asked)); use another --out folder or delete the old logs"
        )


def read_logs(paths, warn=True, required=False) -> list[tuple[dict, dict]]:
    """(arrays, meta) of every readable log; unreadable ones are reported by name, skipped.

    Args:
        required: the caller needs at least one log: if none is readable, the first
            unreadable one's error is raised (one line, with the count) instead of a
            warning per log followed by the caller's own "no logs" error.

    Raises:
        LogError: with ``required``, ``paths`` held logs and none was readable.
    """
    paths = list(paths)
    out, errors = [], []
    for p in paths:
        try:
            out.append(read_log(p))
        except LogError as exc:
            errors.append(exc)
    if required and errors and not out:
        more = f" (and {len(errors) - 1} more unreadable logs)" if len(errors) > 1 else ""
        raise LogError(f"no readable log: {errors[0]}{more}") from errors[0]
    if warn:
        for exc in errors:
            print(f"warning: skipping {exc}", file=sys.stderr)
    return out
