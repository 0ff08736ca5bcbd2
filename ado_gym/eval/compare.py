"""``ado-gym compare``: the paper's Table I for every selector, on one env.

Writes into OUT: ``logs/`` (one log per episode, reused by reruns),
``compare.md`` / ``compare.csv`` / ``compare.json`` (the table of means), ``bars.png``,
``scatter.png`` and ``trajectories.jpg`` (first seed of each selector, on the course it
drove; JPEG because textured terrain makes a PNG of many tiles several MB), and the
rliable statistics of ``eval.stats``: ``stats.md`` / ``stats.json`` (IQM and probability
of improvement with bootstrap intervals) and ``performance_profile.png``.
"""

from __future__ import annotations

import csv
import io
import json
import os
import sys

import numpy as np

import ado_gym
from ado_gym.backends import check_backend
from ado_gym.config import check_number
from ado_gym.errors import ConfigError
from ado_gym.eval import plots
from ado_gym.eval.batch import plan_jobs, read_logs, run_jobs
from ado_gym.eval.metrics import COLUMNS, format_table, summarize
from ado_gym.eval.stats import write_stats
from ado_gym.io import atomic_write_text, holds_out_lock
from ado_gym.policies.base import make_selector
from ado_gym.terrain.courses import course_spec, make_course

#: The quick start's set: Table I's rows, the paper's baselines and proactive ADO (reactive
#: ADO has its own comparison, docs/results.md).
DEFAULT_SELECTORS = ("fixed-m3", "ado-proactive", "fixed-m1", "fixed-m2")


def check_selectors(selectors) -> None:
    """Build each selector once so a bad name fails before any episode runs."""

    for s in selectors:
        make_selector(s)


#: Most episodes per selector: one is 5-60 s of CPU, so 100,000 are days on every core;
#: the run plans one job (and one log) per episode before the first one starts.
MAX_EPISODES = 100_000
#: Largest episode seed (32-bit, as ``drive_episode`` and numpy's seeding take).
MAX_SEED = 2**32 - 1


def check_run(env_id: str, episodes: int) -> None:
    """A registered env id and 1 to ``MAX_EPISODES`` episodes, or a ConfigError naming the
    fix."""

    if env_id not in ado_gym.ENV_IDS:
        raise ConfigError(f"unknown env {env_id!r}; valid: {', '.join(ado_gym.ENV_IDS)}")
    check_number("--episodes", episodes, 1, MAX_EPISODES, integer=True)


@holds_out_lock("ado-gym compare")
def compare(
    env_id: str,
    selectors=DEFAULT_SELECTORS,
    episodes: int = 1,
    out: str = "runs/compare",
    workers: int = 2,
    env_kwargs: dict | None = None,
    first_seed: int = 0,
    progress: bool = True,
    backend: str = "local",
    address: str | None = None,
) -> list[dict]:
    """Run (or reuse) ``episodes`` seeds of each selector and write the table and figures.

    ``backend``, ``address``: where the episodes run (``backends.run_tasks``); the logs
    and tables are the same on every backend.

    Returns the summary rows (``eval.metrics.summarize`` plus ``model_share``).
    """
    check_run(env_id, episodes)
    check_backend(backend, address)
    check_number("--first-seed", first_seed, 0, MAX_SEED - episodes + 1, integer=True)
    selectors = list(dict.fromkeys(selectors))
    check_selectors(selectors)
    seeds = range(first_seed, first_seed + episodes)
    jobs = plan_jobs(env_id, selectors, seeds, out, env_kwargs)
    run_jobs(jobs, workers=workers, progress=progress, backend=backend, address=address)
    # one read per log: None where unreadable (read_logs reports it)
    logs = {j.path: next(iter(read_logs([j.path])), None) for j in jobs}
    rows, metas = [], {}
    for s in selectors:
        mine = [logs[j.path] for j in jobs if j.selector == s and logs[j.path] is not None]
        row = summarize(s, [meta for _, meta in mine])
        row.update(shares([arrays for arrays, _ in mine]))
        rows.append(row)
        if mine:
            metas[s] = [meta for _, meta in mine]
    write_outputs(rows, [lg for lg in logs.values() if lg is not None], out, env_id)
    if metas:
        write_stats(metas, out, env_id)
    return rows


def shares(logs: list[dict]) -> dict:
    """The share of decisions per model (``model_share``, with ``model_names``) and, for
    joint-action logs, per budget (``budget_share``, with ``budget_names`` "KxH")."""
    if not logs:
        return {"model_share": [], "model_names": []}
    names = [str(n) for n in logs[0]["model_names"]]
    actions = np.concatenate([a["action"] for a in logs]).astype(np.int64)
    total = max(len(actions), 1)
    out = {
        "model_share": (np.bincount(actions, minlength=len(names)) / total).tolist(),
        "model_names": names,
    }
    if all("budget" in a for a in logs):
        pairs = np.asarray(logs[0]["budgets"]).reshape(-1, 2)
        budget = np.concatenate([a["budget"] for a in logs]).astype(np.int64)
        out["budget_share"] = (np.bincount(budget, minlength=len(pairs)) / total).tolist()
        out["budget_names"] = [f"{k}x{h}" for k, h in pairs]
    return out


def rows_to_csv(rows: list[dict]) -> str:
    """The summary rows as CSV; shares as space-separated fractions in the order of the
    ``model_names`` (and ``budget_names``) columns."""
    keys = ["selector", "episodes"] + [x for k, _, _ in COLUMNS for x in (k, f"{k}_ci")]
    joint = any("budget_share" in r for r in rows)
    shares_ = ["model_share", "model_names"] + (["budget_share", "budget_names"] if joint else [])
    buf = io.StringIO()
    w = csv.writer(buf)
    w.writerow(keys + shares_)
    for r in rows:
        cells = []
        for key in shares_:
            values = r.get(key, [])
            cells.append(" ".join(f"{v:.4f}" if key.endswith("share") else v for v in values))
        w.writerow([r[k] for k in keys] + cells)
    return buf.getvalue()


def write_outputs(rows: list[dict], logs: list, out: str, env_id: str) -> None:
    """The table as markdown, CSV and JSON, and the three figures."""

    os.makedirs(out, exist_ok=True)
    table = format_table(rows)
    atomic_write_text(
        os.path.join(out, "compare.md"),
        f"Table I analogue on {env_id} (mean ± 95 % CI over episodes)\n\n{table}\n",
    )
    atomic_write_text(os.path.join(out, "compare.csv"), rows_to_csv(rows))
    atomic_write_text(
        os.path.join(out, "compare.json"),
        json.dumps({"env_id": env_id, "rows": rows}, indent=2, default=float) + "\n",
    )
    plots.bar_chart(rows, os.path.join(out, "bars.png"))
    per_episode: dict[str, list] = {}
    for _, meta in logs:
        m = meta["metrics"]
        if m["error_mean"] >= 0:
            per_episode.setdefault(meta["selector"], []).append(
                (m["error_mean"], m["inference_ms"])
            )
    plots.scatter(rows, per_episode, os.path.join(out, "scatter.png"))
    _trajectories(rows, logs, os.path.join(out, "trajectories.jpg"))


def _trajectories(rows, logs, path: str) -> None:
    """The first seed of each selector, each on the course it drove: the log's ``course``
    and, for a course drawn per reset, its ``course_seed``. A log that cannot name its
    course (a drawn course's log without ``course_seed``, or an unknown course) is left
    out of the picture with a note on stderr saying why."""

    first: dict[str, tuple] = {}
    for arrays, meta in sorted(logs, key=lambda lg: lg[1]["seed"]):
        first.setdefault(meta["selector"], (arrays, meta))
    picked = [first[r["selector"]] for r in rows if r["selector"] in first]
    courses: dict[tuple, object] = {}  # (name, seed) -> Course: selectors share a seed's
    paths, left_out = [], []
    for arrays, meta in picked:
        key = _course_driven(meta)
        if isinstance(key, str):
            left_out.append(f"{meta['selector']} seed {meta['seed']}: {key}")
            continue
        if key not in courses:
            courses[key] = make_course(*key)
        label = plots.short_label(meta["selector"])
        paths.append((label, courses[key], arrays["states"][:, :2], arrays["cycle_model"][:-1]))
    if left_out:
        print(f"note: {path} leaves out {'; '.join(left_out)}", file=sys.stderr)
    plots.trajectories(paths, path)


def _course_driven(meta: dict) -> tuple[str, int | None] | str:
    """(course name, course seed) of a log's episode, for ``make_course``, or why the
    course cannot be rebuilt."""
    name, seed = meta.get("course"), meta.get("course_seed")
    try:
        spec = course_spec(name)
    except ConfigError as exc:
        return str(exc)
    if not spec.drawn_per_reset:
        return name, None
    if seed is None or seed < 0:  # META_TYPES checked it is an int or null
        return (
            f"its {name!r} course is drawn per reset and the log has no course_seed "
            "(recorded before logs held it; record it again to draw it)"
        )
    return name, seed
