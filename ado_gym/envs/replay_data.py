"""The datasets of the log-replay env: Minari datasets of recorded episodes, read and prepared.

A dataset is a Minari dataset (``minari.load_dataset`` reads it) written by
``ado-gym dataset`` from per-episode logs (``eval.logs``, format 2). Its id follows
Minari's ``namespace/name-vN`` scheme, ``ado-gym/<course>/<selectors>-v<N>``, e.g.
``ado-gym/proving_ground/mixed-v1``; the version goes up when the recording env or the fields
change. Besides Minari's own fields (observations, actions, rewards, terminations,
truncations, infos; ``env_spec`` is the online env that recorded it) the dataset's
metadata holds an ``ado_gym`` block (``DATASET_FORMAT``, the recording env's settings,
model names and latencies) and every step's ``infos`` the counterfactuals (see
``INFO_FIELDS``).

``load_replay_data`` reads one and precomputes, for every step, what the step does to
the competence map under each choice of model, so that the env's step is a handful of
numpy operations:

- Per step, model i is updated on every window of the step's control cycles when it is
  the chosen (active) model, and on the windows of its inactive schedule otherwise
  (``orchestration.schedule``): two update sequences per (step, model).
- ``orchestration.competence.fold_error`` (the one implementation of the EMAs) is affine
  in the starting E and V and quadratic in E, given whether the entry already has an
  estimate: ``E' = P E + Q``, ``V' = PV V + A + B E + D E^2``, ``W' = W + dW``. The
  coefficients are read off by folding each sequence from four probe states
  (E, V) = (0, 0), (1, 0), (-1, 0), (0, 1), for entries with and without an estimate.
- C folds the chosen model's latency the same way (``fold_cost``).

Memory: about 4 KB per step (3 models, 5 clusters), shared by every env of a process.
A missing, foreign or corrupt dataset raises one ``ArtifactError`` that names the file
and the command that rebuilds it.
"""

from __future__ import annotations

import dataclasses
import os
import threading

import numpy as np

from ado_gym.artifacts import json_type, read_json
from ado_gym.config import check_number, from_dict
from ado_gym.dynamics.library import MAX_MODELS
from ado_gym.envs.config import MAX_CYCLES, RewardConfig, speed_limit
from ado_gym.envs.observation import UNSCORED
from ado_gym.errors import ArtifactError, ConfigError
from ado_gym.orchestration.competence import MAX_CLUSTERS, CompetenceMap, fold_cost, fold_error
from ado_gym.orchestration.latency import MAX_MS
from ado_gym.orchestration.schedule import inactive_due

#: Version of the ``ado_gym`` metadata block and of ``INFO_FIELDS``.
DATASET_FORMAT = 1
#: Key of the ado-gym block in a dataset's Minari metadata.
METADATA_KEY = "ado_gym"
#: The folder of the datasets that ship with the package (a Minari datasets root).
SHIPPED_ROOT = os.path.join(os.path.dirname(__file__), "datasets")
#: The dataset ``gym.make("ADOOffroadReplay-v0")`` replays (shipped).
DEFAULT_DATASET = "ado-gym/proving_ground/mixed-v1"
#: Told to the user when a dataset cannot be used (and no recorded command is known).
HOW_TO_REBUILD = "rebuild it with `ado-gym dataset LOGS... --out DIR --id NAME`"

#: Per-step ``infos`` of a dataset: name -> what it holds. n models, K clusters, D =
#: ``decision_every`` control cycles (a shorter last step is padded with -1 / 0 / False).
#: Index 0 is the reset, index t + 1 the step t.
INFO_FIELDS = {
    "errors": "(n,) every model's latest counterfactual error e_i after the step, -1 unscored",
    "latency_ms": "planning latency of the active model per cycle, ms",
    "overhead_ms": "perception + replay overhead per cycle, mean over the step, ms",
    "terrain_class": "terrain class under the robot (index into terrain.classes)",
    "progress_m": "arc length reached along the reference path, m",
    "time_s": "simulated time, s",
    "cycles": "control cycles in the step (D but at the end of an episode)",
    "counterfactual_errors": "(D, n) every model's residual error e on each cycle's window, "
    "-1 without a window",
    "window_terrain": "(D, K) P(k | xi) at each window's start (weights of E_k, V_k), "
    "0 without a window",
    "replayed": "(D, n) bool, the models the online schedule replayed (active + due)",
    "cycle_overhead_ms": "(D,) the charged overhead of each cycle, ms",
}
#: Coefficients of the competence update per (step, model, regime, known, entry).
#: With X = (E, V, W) of an entry: ``X' = (P, PV, 1) X + (Q, A, dW)``, then
#: ``V' += (B + D E) E`` (E before the update): two multiply-adds over the whole map.
COEFFICIENTS = ("P", "PV", "one", "Q", "A", "dW", "B", "D")
_PROBES = np.array([[0.0, 0.0], [1.0, 0.0], [-1.0, 0.0], [0.0, 1.0]])  # (E0, V0)
#: Steps per chunk of the precomputation (bounds its temporary memory to ~100 MB).
_CHUNK = 2048


def resolve_dataset(spec: str | os.PathLike | None) -> str:
    """The data folder (with ``metadata.json``) of a dataset given by id or path.

    ``None`` is ``DEFAULT_DATASET``, shipped. A path may be the dataset's folder or its
    ``data`` folder. An id is looked up under ``MINARI_DATASETS_PATH`` (Minari's local
    root), then among the shipped datasets.

    Raises:
        ArtifactError: no such dataset.
    """
    if spec is None:
        return os.path.join(SHIPPED_ROOT, DEFAULT_DATASET, "data")
    if not isinstance(spec, (str, os.PathLike)) or not os.fspath(spec):
        raise ArtifactError(f"dataset must be a dataset id or a folder, got {spec!r}")
    spec = os.fspath(spec)
    candidates = [spec, os.path.join(spec, "data")]
    if not os.path.isabs(spec):
        roots = [os.environ.get("MINARI_DATASETS_PATH"), SHIPPED_ROOT]
        candidates += [os.path.join(r, spec, "data") for r in roots if r]
    for path in candidates:
        # exists, not isfile: a FIFO or a folder there is refused by name when it is read
        if os.path.exists(os.path.join(path, "metadata.json")):
            return path
    if os.path.isfile(spec):
        raise ArtifactError(
            f"dataset {spec} is a file; give the dataset's folder (it holds data/metadata.json)"
        )
    raise ArtifactError(
        f"dataset {spec} not found: not a folder with data/metadata.json, nor a dataset id "
        f"under MINARI_DATASETS_PATH or {SHIPPED_ROOT}; {HOW_TO_REBUILD}"
    )


def read_metadata(path: str) -> dict:
    """The Minari metadata of the dataset in data folder ``path``, with its ado-gym block.

    Read through ``artifacts.read_json``: a regular file of bounded size and nesting.

    Raises:
        ArtifactError: unreadable JSON, no ado-gym block, or a newer format.
    """
    meta_path = os.path.join(path, "metadata.json")
    meta = read_json(meta_path, "dataset metadata", HOW_TO_REBUILD)
    block = meta.get(METADATA_KEY) if isinstance(meta, dict) else None
    if not isinstance(block, dict):
        raise ArtifactError(
            f"{meta_path} is not an ado-gym dataset (no {METADATA_KEY!r} block in its "
            f"metadata); {HOW_TO_REBUILD}"
        )
    fmt = block.get("format")
    if fmt != DATASET_FORMAT:
        raise ArtifactError(
            f"dataset {meta_path} has format {fmt!r}, this ado-gym reads format "
            f"{DATASET_FORMAT}; {rebuild_hint(block)}"
        )
    return meta


@dataclasses.dataclass(frozen=True)
class RecordingSettings:
    """The recording env's settings, from a dataset's ado-gym block (``read_settings``).

    Attributes:
        model_names: the n models, in action order. n_clusters: K terrain clusters.
        decision_every: D control cycles per step. inactive_every: control cycles between
            replays of an inactive model. control_period_s: one control cycle, s.
        eta: the competence learning rate. speed_limit_gain: c of ``envs.config.speed_limit``.
        model_latency_ms, charged_replay_ms: (n,) float64, each model's planning latency and
            charged replay time per cycle, ms. reward: the recording env's reward weights.
    """

    model_names: tuple
    n_clusters: int
    decision_every: int
    inactive_every: int
    control_period_s: float
    eta: float
    speed_limit_gain: float
    model_latency_ms: np.ndarray
    charged_replay_ms: np.ndarray
    reward: RewardConfig


def read_settings(path: str, block: dict) -> RecordingSettings:
    """The recording env's settings in the ado-gym ``block`` of the dataset at ``path``,
    each checked with ``config.check_number`` before anything is sized by it.

    Raises:
        ArtifactError: a missing key, a value of the wrong JSON type, or a number out of
            range (one line naming the key, the file and the command that rebuilds it).
    """
    fix = rebuild_hint(block)
    what = f"dataset {path}:"
    in_file = {"error": ArtifactError, "where": f"{what} {METADATA_KEY} ", "fix": fix}
    names = json_type(
        block.get("model_names"), f"{METADATA_KEY} model_names", list, path, "dataset", fix
    )
    if not 1 <= len(names) <= MAX_MODELS or not all(isinstance(m, str) for m in names):
        raise ArtifactError(
            f"{what} {METADATA_KEY} model_names must be 1 to {MAX_MODELS} names; {fix}"
        )
    n = len(names)

    def per_model(key: str) -> np.ndarray:
        values = json_type(block.get(key), f"{METADATA_KEY} {key}", list, path, "dataset", fix)
        if len(values) != n:
            raise ArtifactError(
                f"{what} {METADATA_KEY} {key} has {len(values)} values for {n} models; {fix}"
            )
        return np.array(
            [check_number(f"{key}[{i}]", v, 0.0, MAX_MS, **in_file) for i, v in enumerate(values)]
        )

    try:
        reward = from_dict(RewardConfig, block.get("reward"))
    except ConfigError as exc:
        raise ArtifactError(f"{what} {METADATA_KEY} reward: {exc}; {fix}") from None
    cycles = {"low": 1, "high": MAX_CYCLES, "integer": True, **in_file}
    return RecordingSettings(
        model_names=tuple(names),
        n_clusters=check_number(
            "n_clusters", block.get("n_clusters"), 1, MAX_CLUSTERS, integer=True, **in_file
        ),
        decision_every=check_number("decision_every", block.get("decision_every"), **cycles),
        inactive_every=check_number("inactive_every", block.get("inactive_every"), **cycles),
        control_period_s=check_number(
            "control_period_s", block.get("control_period_s"), 0.0, low_open=True, **in_file
        ),
        eta=check_number("eta", block.get("eta"), 0.0, 1.0, low_open=True, **in_file),
        speed_limit_gain=check_number(
            "speed_limit_gain", block.get("speed_limit_gain"), 0.0, **in_file
        ),
        model_latency_ms=per_model("model_latency_ms"),
        charged_replay_ms=per_model("charged_replay_ms"),
        reward=reward,
    )


def rebuild_hint(block: dict) -> str:
    """What to do about an unusable dataset: rerun the command that made it, if known."""
    command = block.get("command") if isinstance(block, dict) else None
    if isinstance(command, str) and command:
        return f"rebuild it with `{command}`"
    return HOW_TO_REBUILD


@dataclasses.dataclass(eq=False)
class ReplayData:
    """A dataset, prepared for ``ADOOffroadReplayEnv``: all episodes concatenated.

    Shapes: E episodes, S steps in all, n models, K clusters, D cycles per step.
    Episode e has steps ``step_start[e]:step_start[e + 1]`` and observations
    ``obs_start[e]:obs_start[e + 1]`` (one more: the last is after its last step).
    Every array is read-only.

    Attributes:
        path: the data folder. dataset_id, metadata: Minari's id and metadata; block:
            its ado-gym block. model_names, n, k, eta, min_weight: the competence map's.
        reward: the recording env's ``RewardConfig``.
        terrain_now, terrain_ahead (S + E, K), vehicle (S + E, 8): logged observations.
        logged_action (S,), logged_reward (S,): what the recorded selector did and got.
        coef (S, 8, n * 2 * 2 * (K + 1)): the ``COEFFICIENTS`` per step, over (model,
            regime: 0 inactive / 1 chosen, entry known: 0 / 1, entry: global then the K
            clusters) flattened in that order (one gather per step).
        cost (S, n, 2): (P, Q) of C when the model is chosen. last_error (S, a, n): the
            last error of model i folded in when model a is chosen (NaN: none),
            has_last (S, a, n) where it is not NaN. overhead_ms (S, n): overhead
            per cycle for each choice. compute (S, n): latency / control period.
        progress_delta, dt, cycles, terrain_class, progress_m, time_s: (S,) from the
            log, after each step (m, s, count, class index, m, s).
        start_progress_m, start_time_s, start_terrain_class: (E,) at each reset.
        outcome: (E,) the online env's ``info["outcome"]``. failure, goal: (E,) whether
            the last step earns those reward terms. terminated, truncated: (E,) how the
            episode ended. selectors, seeds: (E,) who recorded it.
        latency_ms (n,), throttle (n,): each model's latency and speed limit;
        c_init (n,): C at the reset.
    """

    path: str
    dataset_id: str
    metadata: dict
    block: dict
    model_names: tuple
    n: int
    k: int
    eta: float
    min_weight: float
    reward: RewardConfig
    step_start: np.ndarray
    obs_start: np.ndarray
    terrain_now: np.ndarray
    terrain_ahead: np.ndarray
    vehicle: np.ndarray
    logged_action: np.ndarray
    logged_reward: np.ndarray
    coef: np.ndarray
    cost: np.ndarray
    last_error: np.ndarray
    has_last: np.ndarray
    overhead_ms: np.ndarray
    compute: np.ndarray
    progress_delta: np.ndarray
    dt: np.ndarray
    cycles: np.ndarray
    terrain_class: np.ndarray
    progress_m: np.ndarray
    time_s: np.ndarray
    start_progress_m: np.ndarray
    start_time_s: np.ndarray
    start_terrain_class: np.ndarray
    outcome: tuple
    failure: np.ndarray
    goal: np.ndarray
    terminated: np.ndarray
    truncated: np.ndarray
    selectors: tuple
    seeds: np.ndarray
    latency_ms: np.ndarray
    throttle: np.ndarray
    c_init: np.ndarray

    @property
    def episodes(self) -> int:
        return len(self.step_start) - 1

    @property
    def steps(self) -> int:
        return int(self.step_start[-1])


_CACHE: dict = {}
_CACHE_LOCK = threading.Lock()


def load_replay_data(spec: str | os.PathLike | None = None) -> ReplayData:
    """The dataset ``spec`` (id, path or None: the shipped default) prepared for replay.

    Cached per process by the files' sizes and modification times, so vector envs share
    one copy.

    Raises:
        ArtifactError: missing, foreign, corrupt or inconsistent dataset (one line naming
            the file and the command that rebuilds it).
    """
    path = os.path.abspath(resolve_dataset(spec))
    meta = read_metadata(path)
    stamp = []
    for name in sorted(os.listdir(path)):
        st = os.stat(os.path.join(path, name))
        stamp.append((name, st.st_size, st.st_mtime_ns))
    key = (path, tuple(stamp))
    with _CACHE_LOCK:
        if key not in _CACHE:
            _CACHE.clear()  # one dataset at a time: they can be large
            _CACHE[key] = _prepare(path, meta)
        return _CACHE[key]


def _read_episodes(path: str, meta: dict) -> tuple[list[dict], list[dict]]:
    """(episodes, episode metadata) through Minari; any failure is an ``ArtifactError``."""
    block = meta[METADATA_KEY]
    try:
        import minari
    except ImportError as exc:  # pragma: no cover - a dependency
        raise ArtifactError(
            f"reading dataset {path} needs minari[hdf5]: pip install 'minari[hdf5]'"
        ) from exc
    try:
        ds = minari.MinariDataset(path)
        episodes = [
            {
                "observations": e.observations,
                "actions": np.asarray(e.actions),
                "rewards": np.asarray(e.rewards),
                "terminations": np.asarray(e.terminations),
                "truncations": np.asarray(e.truncations),
                "infos": e.infos,
            }
            for e in ds.iterate_episodes()
        ]
        episode_meta = list(ds.storage.get_episode_metadata(range(ds.total_episodes)))
    except Exception as exc:  # noqa: BLE001 - h5py, minari and numpy raise anything here
        text = " ".join(str(exc).split())[:200]
        raise ArtifactError(
            f"dataset {path} is corrupt or unreadable ({type(exc).__name__}: {text}); "
            f"{rebuild_hint(block)}"
        ) from exc
    if not episodes:
        raise ArtifactError(f"dataset {path} has no episodes; {rebuild_hint(block)}")
    return episodes, episode_meta


def _field(ep: dict, group: str, key: str, shape: tuple, where: str, fix: str, kind="fiub"):
    """``ep[group][key]`` as an array of ``shape`` (None: free), else an ``ArtifactError``."""
    try:
        a = np.asarray(ep[group][key]) if key else np.asarray(ep[group])
    except (KeyError, TypeError):
        raise ArtifactError(f"{where} has no {group}/{key}; {fix}") from None
    if (
        a.dtype.kind not in kind
        or a.ndim != len(shape)
        or any(s is not None and s != d for s, d in zip(shape, a.shape, strict=True))
    ):
        want = tuple("*" if s is None else s for s in shape)
        name = f"{group}/{key}" if key else group
        raise ArtifactError(
            f"{where}: {name} has shape {a.shape} {a.dtype}, expected {want}; {fix}"
        )
    return a


def _prepare(path: str, meta: dict) -> ReplayData:
    block = meta[METADATA_KEY]
    fix = rebuild_hint(block)
    settings = read_settings(path, block)
    names = settings.model_names
    n, k, D = len(names), settings.n_clusters, settings.decision_every
    latency_ms, replay_ms = settings.model_latency_ms, settings.charged_replay_ms
    every, period = settings.inactive_every, settings.control_period_s
    eta, gain, reward = settings.eta, settings.speed_limit_gain, settings.reward
    min_weight = CompetenceMap(names, k, eta).min_weight
    episodes, episode_meta = _read_episodes(path, meta)

    parts: dict[str, list] = {key: [] for key in _STEP_PARTS + _OBS_PARTS}
    outcomes, ends, starts, selectors, seeds, lengths = [], [], [], [], [], []
    for e, (ep, em) in enumerate(zip(episodes, episode_meta, strict=True)):
        where = f"dataset {path} episode {e}"
        T = len(_field(ep, "actions", "", (None,), where, fix, "iu"))
        if T < 1:
            raise ArtifactError(f"{where} has no steps; {fix}")
        for key in ("terrain_now", "terrain_ahead"):
            parts[key].append(_field(ep, "observations", key, (T + 1, k), where, fix, "f"))
        parts["vehicle"].append(_field(ep, "observations", "vehicle", (T + 1, 8), where, fix, "f"))
        step = {
            "logged_action": ep["actions"].astype(np.int64),
            "logged_reward": _field(ep, "rewards", "", (T,), where, fix, "f"),
        }
        info = {
            key: _field(ep, "infos", key, (T + 1, *shape), where, fix)
            for key, shape in (
                ("progress_m", ()),
                ("time_s", ()),
                ("cycles", ()),
                ("terrain_class", ()),
                ("counterfactual_errors", (D, n)),
                ("window_terrain", (D, k)),
                ("replayed", (D, n)),
                ("cycle_overhead_ms", (D,)),
            )
        }
        cycles = info["cycles"][1:].astype(np.int64)
        actions = step["logged_action"]
        if (cycles < 1).any() or (cycles > D).any() or (actions < 0).any() or (actions >= n).any():
            raise ArtifactError(f"{where}: cycles or actions out of range; {fix}")
        for key in ("progress_m", "time_s", "counterfactual_errors", "window_terrain"):
            a = info[key]
            if not np.isfinite(a).all():
                raise ArtifactError(f"{where}: infos/{key} has non-finite values; {fix}")
        step.update(
            _episode_steps(
                info,
                cycles,
                step["logged_action"],
                latency_ms,
                replay_ms,
                every,
                period,
                where,
                fix,
            )
        )
        for key, value in step.items():
            parts[key].append(value)
        outcome, failure, goal = em.get("outcome"), em.get("failure"), em.get("success")
        if not isinstance(outcome, str) or failure not in (0, 1) or goal not in (0, 1):
            raise ArtifactError(f"{where}: episode metadata needs outcome, failure, success; {fix}")
        outcomes.append(outcome)
        starts.append(
            (float(info["progress_m"][0]), float(info["time_s"][0]), int(info["terrain_class"][0]))
        )
        ends.append(
            (bool(failure), bool(goal), bool(ep["terminations"][-1]), bool(ep["truncations"][-1]))
        )
        selectors.append(str(em.get("selector", "")))
        seeds.append(int(em.get("seed", -1)))
        lengths.append(T)

    cat = {key: np.concatenate(v) for key, v in parts.items()}
    cost = cat.pop("cost_each")
    competence = _competence_coefficients(cat.pop("cf"), cat.pop("p_ext"), cat.pop("mask"), eta)
    c_probe = _cost_coefficients(cost, cat.pop("valid"), eta)
    data = ReplayData(
        path=path,
        dataset_id=str(meta.get("dataset_id", "")),
        metadata=meta,
        block=block,
        model_names=names,
        n=n,
        k=k,
        eta=eta,
        min_weight=min_weight,
        reward=reward,
        step_start=np.concatenate([[0], np.cumsum(lengths)]),
        obs_start=np.concatenate([[0], np.cumsum(np.asarray(lengths) + 1)]),
        coef=competence["coef"],
        last_error=competence["last_error"],
        has_last=~np.isnan(competence["last_error"]),
        cost=c_probe,
        start_progress_m=np.array([x[0] for x in starts]),
        start_time_s=np.array([x[1] for x in starts]),
        start_terrain_class=np.array([x[2] for x in starts]),
        outcome=tuple(outcomes),
        failure=np.array([e[0] for e in ends]),
        goal=np.array([e[1] for e in ends]),
        terminated=np.array([e[2] for e in ends]),
        truncated=np.array([e[3] for e in ends]),
        selectors=tuple(selectors),
        seeds=np.asarray(seeds),
        latency_ms=latency_ms,
        throttle=np.array([speed_limit(gain, m / 1000.0, period) for m in latency_ms]),
        c_init=np.asarray(fold_cost(np.zeros(n), latency_ms / 1000.0 / period, eta)),
        **cat,
    )
    for f in dataclasses.fields(data):
        value = getattr(data, f.name)
        if isinstance(value, np.ndarray):
            value.setflags(write=False)
    return data


_OBS_PARTS = ("terrain_now", "terrain_ahead", "vehicle")
_STEP_PARTS = (
    "logged_action",
    "logged_reward",
    "cf",
    "p_ext",
    "mask",
    "valid",
    "cost_each",
    "overhead_ms",
    "compute",
    "progress_delta",
    "dt",
    "cycles",
    "terrain_class",
    "progress_m",
    "time_s",
)


def _episode_steps(
    info: dict,
    cycles: np.ndarray,
    logged: np.ndarray,
    latency_ms: np.ndarray,
    replay_ms: np.ndarray,
    every: int,
    period: float,
    where: str,
    fix: str,
) -> dict[str, np.ndarray]:
    """One episode's per-step arrays: the update sequences and the choice-dependent costs.

    ``mask`` (T, D, n, 2): model i is updated at slot j in regime r (0 inactive, 1
    chosen); ``cf`` (T, D, n) the errors; ``p_ext`` (T, D, K + 1) the weights of the
    global entry (1) and of the clusters.
    """
    T, D, n = info["counterfactual_errors"][1:].shape
    cf = info["counterfactual_errors"][1:].astype(np.float64)
    p = info["window_terrain"][1:].astype(np.float64)
    slot = np.arange(D)
    valid = slot[None, :] < cycles[:, None]  # (T, D)
    ready = valid & (p.sum(axis=-1) > 0)  # the cycle ends a full window
    if (cf[ready] < 0).any():
        raise ArtifactError(
            f"{where} lacks some model's counterfactual error on a window (its logs were "
            f"recorded without counterfactuals=True); {fix}"
        )
    cycle = (np.cumsum(cycles) - cycles)[:, None] + slot[None, :]  # episode cycle index
    due = inactive_due(cycle, n, every) & ready[..., None]  # (T, D, n) inactive schedule
    mask = np.stack([due, np.broadcast_to(ready[..., None], due.shape)], axis=-1)
    replayed = info["replayed"][1:].astype(bool)
    # the charged overhead less the scheduled replays is the perception's share
    perception = info["cycle_overhead_ms"][1:] - (replayed * replay_ms).sum(-1)
    per_choice = (due * replay_ms).sum(-1)[..., None] + (ready[..., None] & ~due) * replay_ms
    overhead = np.where(valid[..., None], perception[..., None] + per_choice, 0.0)
    progress = info["progress_m"].astype(np.float64)
    time_s = info["time_s"].astype(np.float64)
    return {
        "cf": np.where(ready[..., None], cf, 0.0),
        "p_ext": np.concatenate([np.ones((T, D, 1)), np.where(ready[..., None], p, 0.0)], axis=-1),
        "mask": mask,
        "valid": valid,
        "cost_each": np.broadcast_to(latency_ms / 1000.0 / period, (T, n)),
        "overhead_ms": overhead.sum(1) / cycles[:, None],
        "compute": np.broadcast_to(latency_ms / 1000.0 / period, (T, n)),
        "progress_delta": np.diff(progress),
        "dt": np.diff(time_s),
        "cycles": cycles,
        "terrain_class": info["terrain_class"][1:].astype(np.int64),
        "progress_m": progress[1:],
        "time_s": time_s[1:],
    }


def _competence_coefficients(
    cf: np.ndarray, p_ext: np.ndarray, mask: np.ndarray, eta: float
) -> dict[str, np.ndarray]:
    """``coef`` (S, 8, n * 2 * 2 * (K + 1)) and ``last_error`` (S, a, n) by folding each
    step's update sequences from the probe states with ``fold_error`` (module docstring)."""
    S, D, n = cf.shape
    k1 = p_ext.shape[-1]
    coef = np.empty((S, len(COEFFICIENTS), n, 2, 2, k1))
    last = np.full((S, n, 2), np.nan)
    # state axes: (steps, model, regime, known, probe, entry)
    E0 = np.broadcast_to(_PROBES[:, 0][:, None], (len(_PROBES), k1))
    V0 = np.broadcast_to(_PROBES[:, 1][:, None], (len(_PROBES), k1))
    W0 = np.array([0.0, 1.0])[:, None, None]  # unknown / known entry
    for s0 in range(0, S, _CHUNK):
        sl = slice(s0, min(s0 + _CHUNK, S))
        B = sl.stop - sl.start
        shape = (B, n, 2, 2, len(_PROBES), k1)
        E = np.broadcast_to(E0, shape).copy()
        V = np.broadcast_to(V0, shape).copy()
        W = np.broadcast_to(W0, shape).copy()
        for j in range(D):
            m = mask[sl, j]  # (B, n, 2)
            e = cf[sl, j][:, :, None, None, None, None]
            p = np.where(m[:, :, :, None, None, None], p_ext[sl, j][:, None, None, None, None], 0)
            E, V, W = fold_error(E, V, W, e, p, eta)
            last[sl] = np.where(m, cf[sl, j][:, :, None], last[sl])
        q, a = E[..., 0, :], V[..., 0, :]
        coef[sl, 0] = E[..., 1, :] - q  # P
        coef[sl, 1] = V[..., 3, :] - a  # PV
        coef[sl, 2] = 1.0
        coef[sl, 3] = q  # Q
        coef[sl, 4] = a  # A
        coef[sl, 5] = W[..., 0, :] - W0[:, 0]  # dW
        coef[sl, 6] = (V[..., 1, :] - V[..., 2, :]) / 2  # B
        coef[sl, 7] = (V[..., 1, :] + V[..., 2, :]) / 2 - a  # D
    # per choice a: model i's last error in regime (i == a), (S, a, n)
    by_choice = np.where(np.eye(n, dtype=bool)[None], last[:, None, :, 1], last[:, None, :, 0])
    return {"coef": coef.reshape(S, len(COEFFICIENTS), -1), "last_error": by_choice}


def _cost_coefficients(cost: np.ndarray, valid: np.ndarray, eta: float) -> np.ndarray:
    """(S, n, 2): C' = P C + Q for the chosen model over a step's cycles (``fold_cost``
    from C = 1 and C = 2; C is never 0 after the reset unless the latency is)."""
    C = np.stack([np.ones_like(cost), 2 * np.ones_like(cost)], axis=-1)  # (S, n, 2)
    for j in range(valid.shape[1]):
        C = np.where(valid[:, j, None, None], fold_cost(C, cost[..., None], eta), C)
    P = C[..., 1] - C[..., 0]
    return np.stack([P, C[..., 0] - P], axis=-1)


def unscored_errors(n: int) -> np.ndarray:
    """(n,) the latest errors at a reset: every model unscored."""
    return np.full(n, UNSCORED)
