"""``ado-gym collect``: drive the simulator exploratorily and record a dynamics dataset.

One episode per (course, seed): the crawler drives with ``Explorer`` commands
at the control rate; every cycle records the state before the command, the
command, and the terrain classes under the chassis and the wheels. Each
episode is written as its own shard (atomically) in ``OUT.parts/``, so an
interrupted collection resumes where it stopped; the shards are then merged
into one compressed ``.npz`` that also holds every course's height and label
grids (what M3 needs).

Courses are split by course, never by time: training courses are ``hazards`` courses of
the frozen training split (``terrain.hazard_courses.TRAIN_SEEDS``); held-out courses are
courses of the validation split plus the ``proving_ground`` (which the models therefore
never see in training).

When the crawler is stranded (no speed for a few seconds), rolls over or leaves the map,
the episode goes on from a new pose along the route: a new *segment* (``segment`` in the
shard), so one episode records several of the hazards' outcomes and no window spans a
restart.
"""

from __future__ import annotations

import dataclasses
import io
import json
import os
import sys

import numpy as np

from ado_gym.config import check_number
from ado_gym.errors import AdoGymError, ArtifactError, ConfigError
from ado_gym.io import FolderLock, atomic_write_bytes, check_writable, clean_stale_temps
from ado_gym.terrain.hazard_courses import TRAIN_SEEDS, VALIDATION_SEEDS

#: Seconds without speed that count as stranded (the segment restarts).
STRANDED_S = 4.0


@dataclasses.dataclass(frozen=True)
class Episode:
    """One collection run: a course, a split, a seed for the commands, a duration (s)."""

    course: str
    course_seed: int | None
    split: str
    seed: int
    seconds: float

    @property
    def key(self) -> str:
        return f"{self.course}-{self.course_seed}-{self.seed}"


#: Longest episode, s: its samples are held in memory until the shard is written (an hour
#: at the 50 Hz control rate is 180,000 rows), and the crawler rarely stays up that long.
MAX_EPISODE_SECONDS = 3600.0
#: Most episodes per named course.
MAX_REPEATS = 100
#: Largest plan seed: episode seeds are seed * 1000 + i (i < 1000), and must be 32-bit.
MAX_PLAN_SEED = (2**32 - 1) // 1000 - 1


def plan_episodes(
    train_procedural: int = 60,
    heldout_procedural: int = 8,
    seconds: float = 60.0,
    seed: int = 0,
    named_repeats: int = 3,
) -> list[Episode]:
    """The default collection plan (about 1.2 h of driving with the defaults).

    Args:
        train_procedural: ``hazards`` courses of the training split (its first seeds).
        heldout_procedural: ``hazards`` courses of the validation split.
        named_repeats: held-out episodes on the ``proving_ground``.

    Raises:
        ConfigError: a count beyond its course split (or ``MAX_REPEATS``), a duration
            outside (0, ``MAX_EPISODE_SECONDS``] or a seed whose episode seeds (seed * 1000
            + i) would not be 32-bit.
    """
    check_number("--train-courses", train_procedural, 0, len(TRAIN_SEEDS), integer=True)
    check_number("--heldout-courses", heldout_procedural, 0, len(VALIDATION_SEEDS), integer=True)
    check_number("--named-repeats", named_repeats, 0, MAX_REPEATS, integer=True)
    check_number("--seed", seed, 0, MAX_PLAN_SEED, integer=True)
    _check_seconds(seconds)
    eps = [
        Episode("hazards", TRAIN_SEEDS[i], "train", seed * 1000 + i, seconds)
        for i in range(train_procedural)
    ]
    eps += [
        Episode("hazards", VALIDATION_SEEDS[i], "heldout", seed * 1000 + 700 + i, seconds)
        for i in range(heldout_procedural)
    ]
    eps += [
        Episode("proving_ground", None, "heldout", seed * 1000 + 900 + r, seconds)
        for r in range(named_repeats)
    ]
    return eps


def run_episode(ep: Episode) -> dict[str, np.ndarray]:
    """Drive one episode; returns its arrays (at the control rate)."""
    from ado_gym.sim.world import World
    from ado_gym.terrain.courses import make_course
    from ado_gym.training.explore import Explorer

    course = make_course(ep.course, seed=ep.course_seed)
    rng = np.random.default_rng(ep.seed)
    wp = course.waypoints
    with World(course) as world:
        period = world.sim_config.control_period
        rows: dict[str, list] = {
            k: [] for k in ("t", "states", "controls", "classes", "wheel_classes", "segment")
        }
        segment, t_offset, explorer, slow = -1, 0.0, None, 0.0
        steps = int(round(ep.seconds / period))
        for _ in range(steps):
            if explorer is None:
                # (re)start somewhere along the route, heading along it, so the episode
                # covers the course; the clock runs on across segments
                t_offset += world.time + (period if segment >= 0 else 0.0)
                i = int(rng.integers(0, max(1, len(wp) - 3)))
                heading = np.arctan2(*(wp[i + 1] - wp[i])[::-1]) + rng.normal(0, 0.3)
                world.reset(pose=(wp[i, 0], wp[i, 1], float(heading)))
                explorer = Explorer(course, rng, period)
                segment, slow = segment + 1, 0.0
            state = world.state()
            throttle, steer = explorer(state)
            rows["t"].append(t_offset + world.time)
            rows["states"].append(state)
            rows["controls"].append((throttle, steer))
            rows["classes"].append(course.label_at(state[:2]))
            rows["wheel_classes"].append(world.wheel_classes())
            rows["segment"].append(segment)
            world.apply(throttle, steer)
            world.simulate(period)
            slow = slow + period if abs(state[6]) < 0.03 else 0.0
            if world.out_of_map(margin=0.15) or world.rolled_over() or slow > STRANDED_S:
                explorer = None
    return {
        "t": np.asarray(rows["t"], np.float32),
        "states": np.asarray(rows["states"], np.float32),
        "controls": np.asarray(rows["controls"], np.float32),
        "classes": np.asarray(rows["classes"], np.uint8),
        "wheel_classes": np.clip(np.asarray(rows["wheel_classes"]), 0, 255).astype(np.uint8),
        "segment": np.asarray(rows["segment"], np.int32),
    }


def _npz_bytes(arrays: dict[str, np.ndarray]) -> bytes:
    buf = io.BytesIO()
    np.savez_compressed(buf, **arrays)
    return buf.getvalue()


def _shard_path(parts: str, ep: Episode) -> str:
    return os.path.join(parts, f"{ep.key}.npz")


def _episode_json(ep: Episode) -> str:
    """The settings a shard was recorded with (stored in it, checked on resume)."""
    return json.dumps(dataclasses.asdict(ep), sort_keys=True)


def _collect_one(args: tuple[Episode, str]) -> str:
    ep, parts = args
    path = _shard_path(parts, ep)
    arrays = run_episode(ep)
    arrays["episode_settings"] = np.asarray(_episode_json(ep))
    atomic_write_bytes(path, _npz_bytes(arrays))
    return path


def _check_seconds(seconds) -> None:
    """Refuse a duration outside (0, ``MAX_EPISODE_SECONDS``] (``ConfigError``)."""
    check_number("--seconds", seconds, 0.0, MAX_EPISODE_SECONDS, low_open=True)


def _check_plan(episodes: list[Episode]) -> None:
    """At least one episode, each with a finite positive duration and a known split."""
    if not episodes:
        raise ConfigError("the collection plan has no episodes; ask for at least one course")
    for ep in episodes:
        _check_seconds(ep.seconds)
        if ep.split not in ("train", "heldout"):
            raise ConfigError(f"episode {ep.key}: split must be train or heldout, got {ep.split!r}")


def _shard_is_current(parts: str, ep: Episode) -> bool:
    """Whether the shard of ``ep`` exists, is readable and was recorded with the same
    settings; a stale or corrupt one is reported and recorded again."""
    from ado_gym.artifacts import read_npz

    path = _shard_path(parts, ep)
    if not os.path.exists(path):
        return False
    try:
        shard = read_npz(path, "shard", "it is recorded again")
    except ArtifactError as exc:
        print(f"warning: {exc}", file=sys.stderr)
        return False
    stored = shard.get("episode_settings")
    settings = str(stored) if stored is not None and stored.ndim == 0 else None
    if settings != _episode_json(ep):
        print(
            f"note: {path} was recorded with other settings ({settings or 'unknown'}, now "
            f"{_episode_json(ep)}); recording it again",
            file=sys.stderr,
        )
        return False
    return True


def collect(
    out: str, episodes: list[Episode], workers: int = 2, command: str = "", progress: bool = True
) -> dict:
    """Run (or resume) the episodes and merge them into ``out``.

    A rerun reuses the shards in ``OUT.parts/`` recorded with the same settings (course,
    seeds, split, duration) and records the others again. One collection at a time may
    use an output (``FolderLock`` on ``OUT.parts``); SIGINT or SIGTERM stops every worker
    (``workers.run_pool``) and keeps the finished shards.

    Returns:
        A summary: episodes, samples, seconds of driving, per-split and per-class counts.
    """
    from tqdm import tqdm

    from ado_gym.workers import run_pool

    _check_plan(episodes)
    check_writable(out, "--out")
    parts = out + ".parts"
    check_writable(parts, "--out", folder=True)
    with FolderLock(parts, "another ado-gym collect"):
        clean_stale_temps(parts, min_age_s=0)
        todo = [ep for ep in episodes if not _shard_is_current(parts, ep)]
        with tqdm(
            total=len(episodes),
            initial=len(episodes) - len(todo),
            desc="collect",
            unit="episode",
            disable=not progress,
        ) as bar:
            run_pool(
                _collect_one,
                [(ep, parts) for ep in todo],
                workers,
                on_result=lambda i, r: bar.update(),
                what="collect",
            )
        return merge(out, episodes, parts, command)


def merge(out: str, episodes: list[Episode], parts: str, command: str) -> dict:
    """Concatenate the shards of ``episodes`` and the course grids into ``out`` (atomic)."""
    from ado_gym.artifacts import read_npz
    from ado_gym.terrain.courses import make_course

    course_keys: list[tuple[str, int | None]] = []
    for ep in episodes:
        if (ep.course, ep.course_seed) not in course_keys:
            course_keys.append((ep.course, ep.course_seed))
    courses = [make_course(name, seed=seed) for name, seed in course_keys]
    arrays: dict[str, list] = {
        k: [] for k in ("t", "states", "controls", "classes", "wheel_classes", "segment", "episode")
    }
    ep_course, ep_seed = [], []
    for e, ep in enumerate(episodes):
        shard = read_npz(_shard_path(parts, ep), "shard", "rerun the same collect command")
        for k in ("t", "states", "controls", "classes", "wheel_classes", "segment"):
            arrays[k].append(shard[k])
        arrays["episode"].append(np.full(len(shard["t"]), e, np.int32))
        ep_course.append(course_keys.index((ep.course, ep.course_seed)))
        ep_seed.append(ep.seed)
    split = {(ep.course, ep.course_seed): ep.split for ep in episodes}
    data = {k: np.concatenate(v) for k, v in arrays.items()}
    n = sum(len(x) for x in arrays["t"])
    if n == 0:
        raise AdoGymError(
            f"the episodes recorded no samples (each ended at once); nothing written to {out}"
        )
    summary = {
        "command": command,
        "episodes": len(episodes),
        "samples": int(n),
        "driving_s": round(float(n) * 0.02, 1),
        "courses": {
            "train": sum(1 for k in course_keys if split[k] == "train"),
            "heldout": sum(1 for k in course_keys if split[k] == "heldout"),
        },
        "class_counts": np.bincount(data["classes"], minlength=5).tolist(),
    }
    data.update(
        episode_course=np.asarray(ep_course, np.int32),
        episode_seed=np.asarray(ep_seed, np.int64),
        course_names=np.asarray([f"{c}:{s}" if s is not None else c for c, s in course_keys]),
        course_split=np.asarray([split[k] for k in course_keys]),
        course_heights=np.stack([c.heights for c in courses]).astype(np.float32),
        course_labels=np.stack([c.labels for c in courses]).astype(np.uint8),
        course_origin=np.asarray([c.origin for c in courses], np.float32),
        course_resolution=np.asarray([c.resolution for c in courses], np.float32),
        summary=np.asarray(json.dumps(summary)),
    )
    atomic_write_bytes(out, _npz_bytes(data))
    return summary
