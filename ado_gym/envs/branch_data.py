"""Counterfactual branch datasets: the file format, its writer and its reader.

A branch dataset (made by ``eval.branches``) answers, at decision points of recorded
episodes, *what each library model would have done from there*: the env was restored to
the decision point and each model drove it for a few seconds. It is one folder of two
files, written as one unit (``io.install_folder``), read without pickle:

- ``branches.npz``: P decision points, n models, D the flat observation's length

  - ``obs`` (P, D) float32: the env's observation at the point, flattened with
    ``gymnasium.spaces.flatten`` (the ``Dict``'s keys in sorted order; ``obs_layout``
    in the JSON gives each key's slice), so a selector can be trained on it;
  - ``episode`` (P,) int: index into the JSON's ``episodes``; ``step`` (P,) int: the
    decision index in that episode (the point is before decision ``step``);
    ``time_s`` (P,), ``progress_m`` (P,): simulated time (s) and arc length (m) there;
    ``action`` (P,) int: the recorded episode's own choice at the point;
  - ``outcome`` (P, n) int8: index into ``OUTCOMES`` of each model's branch;
    ``branch_progress_m`` (P, n): arc length gained along the path in the branch (m);
    ``error`` (P, n): the mean of the model's latest counterfactual error over the
    branch's decisions (``UNSCORED``, -1, where it was never scored);
    ``inference_ms`` (P, n): charged planning latency plus overhead per control cycle
    (ms, as ``episode_metrics``); ``wall_s`` (P, n) and ``cpu_s`` (P, n): wall and
    CPU time of the branch in the process that made it, restore included (s; on a
    shared machine the CPU time is the cost, the wall time also holds the waiting).

- ``branches.json``: ``format``, ``env_id``, ``env_kwargs``, ``model_names``,
  ``outcomes``, ``branch_seconds``, ``branch_decisions``, ``every``, ``restore`` (how
  the points were reached), ``obs_layout`` ({key: [start, stop]}), ``source`` (the
  replay dataset the episodes came from, or null), ``episodes`` (per episode: ``seed``,
  ``selector``, ``decisions``, ``outcome``, ``dataset_episode``) and ``timing``.

Outcomes: ``through``: the branch reached the goal; ``rolled``: it rolled over;
``stranded``: it got stuck, left the map, or gained less than ``STRANDED_PROGRESS_M``
in the branch (a branch is shorter than the env's ``stuck_seconds``, so the env's own
stuck test rarely fires within one); ``none``: still on its way at the branch's end.
"""

from __future__ import annotations

import dataclasses
import io
import json
import os

import numpy as np

from ado_gym.artifacts import check_array, read_json, read_npz
from ado_gym.errors import ArtifactError, ConfigError
from ado_gym.io import check_install_target, install_folder

#: Version of the two files' layout.
BRANCH_FORMAT = 1
NPZ_NAME, JSON_NAME = "branches.npz", "branches.json"
#: Branch outcomes, in the order of the ``outcome`` codes.
OUTCOMES = ("through", "stranded", "rolled", "none")
#: The outcomes that the replay env charges as failures.
FAILED_OUTCOMES = ("stranded", "rolled")
#: Less progress than this in a branch is stranding, m (the env's stuck threshold).
STRANDED_PROGRESS_M = 0.2
#: Per-point arrays and per-(point, model) arrays, with their dtype kinds.
POINT_ARRAYS = {"episode": "iu", "step": "iu", "time_s": "f", "progress_m": "f", "action": "iu"}
BRANCH_ARRAYS = {
    "outcome": "iu",
    "branch_progress_m": "f",
    "error": "f",
    "inference_ms": "f",
    "wall_s": "f",
    "cpu_s": "f",
}
_REBUILD = "rebuild it with ado_gym.eval.branches (make_branches or branches_for_dataset)"
_WHAT = "branch dataset"


@dataclasses.dataclass
class BranchData:
    """A branch dataset in memory (shapes in the module docstring).

    Attributes:
        meta: the JSON document. arrays: the npz's arrays by name.
    """

    meta: dict
    arrays: dict

    @property
    def points(self) -> int:
        return len(self.arrays["step"])

    @property
    def model_names(self) -> tuple[str, ...]:
        return tuple(self.meta["model_names"])

    def observation(self, point: int) -> dict[str, np.ndarray]:
        """The observation ``Dict`` at ``point``, unflattened by ``obs_layout`` (every key
        of the branch env's observation is a vector), as a selector's ``select`` takes it."""
        row = self.arrays["obs"][point]
        return {k: row[lo:hi].copy() for k, (lo, hi) in self.meta["obs_layout"].items()}

    def outcome_names(self) -> np.ndarray:
        """(P, n) the outcome names of every branch."""
        return np.asarray(OUTCOMES)[self.arrays["outcome"]]

    def lookup(self) -> dict[tuple[int, int], int]:
        """{(dataset episode, step): point index}: where the replay env finds a step's
        branches (episodes without a ``dataset_episode`` are left out)."""
        eps = self.meta["episodes"]
        out = {}
        for p, (e, t) in enumerate(zip(self.arrays["episode"], self.arrays["step"], strict=True)):
            d = eps[int(e)].get("dataset_episode")
            if d is not None:
                out[(int(d), int(t))] = p
        return out


def write_branches(folder: str | os.PathLike, meta: dict, arrays: dict) -> None:
    """Write ``folder``/branches.npz and branches.json as one unit (checked first).

    Raises:
        ArtifactError: the arrays do not have the documented shapes.
        ConfigError / AdoGymError: ``folder`` cannot take them (``io.install_folder``).
    """
    data = BranchData({**meta, "format": BRANCH_FORMAT}, dict(arrays))
    _check(data, os.fspath(folder))
    buf = io.BytesIO()
    np.savez_compressed(buf, **data.arrays)
    text = json.dumps(data.meta, indent=1, sort_keys=True)
    install_folder(folder, {NPZ_NAME: buf.getvalue(), JSON_NAME: text.encode("utf-8")})


def load_branches(folder: str | os.PathLike) -> BranchData:
    """The branch dataset in ``folder``, checked.

    Raises:
        ArtifactError: a file is missing, corrupt, of another format, or its arrays do
            not agree with each other or with the JSON (the message names the file).
    """
    folder = os.fspath(folder)
    meta = read_json(os.path.join(folder, JSON_NAME), _WHAT, _REBUILD)
    required = ("obs", *POINT_ARRAYS, *BRANCH_ARRAYS)
    arrays = read_npz(os.path.join(folder, NPZ_NAME), _WHAT, _REBUILD, required)
    data = BranchData(meta, arrays)
    _check(data, folder)
    return data


def _check(data: BranchData, where: str) -> None:
    meta, a = data.meta, data.arrays
    if not isinstance(meta, dict) or meta.get("format") != BRANCH_FORMAT:
        got = meta.get("format") if isinstance(meta, dict) else type(meta).__name__
        raise ArtifactError(
            f"{_WHAT} {where}: format {got!r}, this version reads {BRANCH_FORMAT}; {_REBUILD}"
        )
    names, episodes = meta.get("model_names"), meta.get("episodes")
    if not (isinstance(names, list) and names and all(isinstance(n, str) for n in names)):
        raise ArtifactError(f"{_WHAT} {where}: model_names must be a list of names; {_REBUILD}")
    if not (isinstance(episodes, list) and all(isinstance(e, dict) for e in episodes)):
        raise ArtifactError(f"{_WHAT} {where}: episodes must be a list of objects; {_REBUILD}")
    obs = check_array(a.get("obs"), "obs", where, _WHAT, _REBUILD, (None, None))
    layout = meta.get("obs_layout")
    spans = list(layout.values()) if isinstance(layout, dict) else None
    if not spans or not all(
        isinstance(v, list)
        and len(v) == 2
        and all(isinstance(i, int) and not isinstance(i, bool) for i in v)
        and 0 <= v[0] < v[1] <= obs.shape[1]
        for v in spans
    ):
        raise ArtifactError(
            f"{_WHAT} {where}: obs_layout must map each observation key to [start, stop] "
            f"within the {obs.shape[1]} columns of obs; {_REBUILD}"
        )
    p, n = obs.shape[0], len(names)
    for key, kind in POINT_ARRAYS.items():
        check_array(a.get(key), key, where, _WHAT, _REBUILD, (p,), kind)
    for key, kind in BRANCH_ARRAYS.items():
        check_array(a.get(key), key, where, _WHAT, _REBUILD, (p, n), kind)
    checks = (
        ("episode", len(episodes)),
        ("outcome", len(OUTCOMES)),
        ("action", n),
    )
    for key, bound in checks:
        if a[key].size and not (a[key].min() >= 0 and a[key].max() < bound):
            raise ArtifactError(f"{_WHAT} {where}: {key} out of [0, {bound}); {_REBUILD}")


def branch_timing(arrays: dict) -> dict:
    """``branches.json``'s ``timing``: the branches' count and wall and CPU seconds."""
    walls, cpus = arrays["wall_s"], arrays["cpu_s"]
    return {
        "branches": int(walls.size),
        "wall_s_per_branch_mean": float(walls.mean()) if walls.size else 0.0,
        "wall_s_per_branch_max": float(walls.max()) if walls.size else 0.0,
        "cpu_s_per_branch_mean": float(cpus.mean()) if cpus.size else 0.0,
    }


#: The keys of ``branches.json`` that belong to one part of a merged branch dataset (its
#: episodes, their timing, the file's format); ``merge_branches`` requires the parts to
#: agree on every other key (env, models, branch length and spacing, source dataset).
PER_PART_META = ("episodes", "timing", "format")


def merge_branches(out, parts) -> BranchData:
    """One branch dataset in the folder ``out`` from the branch datasets in the folders
    ``parts``, in that order: their episodes one after the other (each point's
    ``episode`` index moved along), for a dataset's episodes branched in several runs
    (``eval.branches.branches_for_dataset`` with ``episodes=``).

    Raises:
        ArtifactError: a part cannot be read, or the parts differ in a setting (any key
            but ``PER_PART_META``).
        ConfigError: no parts, or ``out`` cannot take the files.
    """
    parts = list(parts)
    if not parts:
        raise ConfigError("merge_branches needs at least one branch folder")
    check_install_target(out, (NPZ_NAME, JSON_NAME))
    datas = [load_branches(folder) for folder in parts]
    first = datas[0].meta
    for folder, data in zip(parts[1:], datas[1:], strict=True):
        keys = (set(first) | set(data.meta)) - set(PER_PART_META)
        differ = sorted(k for k in keys if data.meta.get(k) != first.get(k))
        if differ:
            raise ArtifactError(
                f"branch folder {folder} differs from {parts[0]} in {', '.join(differ)}: "
                "merge branches made with the same settings from the same dataset"
            )
    seen = [e.get("dataset_episode") for d in datas for e in d.meta["episodes"]]
    seen = [e for e in seen if e is not None]
    if len(set(seen)) != len(seen):
        raise ArtifactError(
            f"the branch folders {parts} hold a dataset episode more than once: merge each "
            "episode's branches once"
        )
    arrays, offset = {}, 0
    for data in datas:
        for key, value in data.arrays.items():
            arrays.setdefault(key, []).append(value + offset if key == "episode" else value)
        offset += len(data.meta["episodes"])
    arrays = {key: np.concatenate(values) for key, values in arrays.items()}
    meta = {k: v for k, v in first.items() if k not in PER_PART_META}
    meta["episodes"] = [e for data in datas for e in data.meta["episodes"]]
    meta["timing"] = branch_timing(arrays)
    write_branches(out, meta, arrays)
    return load_branches(out)


#: How a failed branch ends a replayed episode: (the online env's outcome, terminated).
ENDS = {"rolled": ("rollover", True), "stranded": ("stuck", False)}


class BranchConsequences:
    """The branches of a replay dataset's steps, as ``ADOOffroadReplay-v0`` charges them.

    Args:
        branches: a ``BranchData`` made from ``replay``'s episodes
            (``eval.branches.branches_for_dataset``). replay: the env's ``ReplayData``.

    Raises:
        ArtifactError: the branches were made from another dataset or library.
    """

    def __init__(self, branches: BranchData, replay) -> None:
        source = branches.meta.get("source") or {}
        mine = {"dataset": replay.dataset_id, "episodes": replay.episodes, "steps": replay.steps}
        if source != mine:
            raise ArtifactError(
                f"{_WHAT} was made from {source or 'live episodes'}, not from the replayed "
                f"dataset {mine}; make it with branches_for_dataset on that dataset"
            )
        if branches.model_names != tuple(replay.model_names):
            raise ArtifactError(
                f"{_WHAT} has models {list(branches.model_names)}, the dataset "
                f"{list(replay.model_names)}"
            )
        self.data = branches
        self._at = branches.lookup()
        self._names = branches.outcome_names()

    def outcome(self, episode: int, step: int, model: int) -> str | None:
        """The outcome of ``model``'s branch before decision ``step`` of dataset episode
        ``episode`` (None: no branch point there)."""
        p = self._at.get((episode, step))
        return None if p is None else str(self._names[p, model])

    @staticmethod
    def ends(outcome: str | None) -> tuple[str, bool] | None:
        """(outcome, terminated) the episode ends with after a branch ``outcome``, or
        None where it goes on (``through``, ``none``, no branch)."""
        return ENDS.get(outcome)
