"""A replay dataset prepared for ``ADOOffroadReplayEnv``: every episode concatenated, and
for every step the coefficients of what it does to the competence map under each choice
of model (``envs.replay_coefficients``).

``load_replay_data`` finds and reads the dataset (``envs.dataset_reader``), checks every
episode's arrays and prepares them, once per process. Memory: about 4 KB per step (3
models, 5 clusters), shared by every env of a process. A missing, foreign, corrupt or
inconsistent dataset raises one ``ArtifactError`` that names the file and the command
that rebuilds it.
"""

from __future__ import annotations

import dataclasses
import os
import threading

import numpy as np

from ado_gym.envs.config import RewardConfig, speed_limit
from ado_gym.envs.dataset_reader import (
    METADATA_KEY,
    episode_field,
    read_episodes,
    read_metadata,
    read_settings,
    rebuild_hint,
    resolve_dataset,
)
from ado_gym.envs.replay_coefficients import (
    competence_coefficients,
    cost_coefficients,
    episode_steps,
)
from ado_gym.errors import ArtifactError
from ado_gym.orchestration.competence import CompetenceMap, fold_cost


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
        coef (S, 8, n * 2 * 2 * (K + 1)): the ``replay_coefficients.COEFFICIENTS`` per
            step, over (model, regime: 0 inactive / 1 chosen, entry known: 0 / 1, entry:
            global then the K clusters) flattened in that order (one gather per step).
        cost (S, n, 2): (P, Q) of C when the model is chosen. last_error (S, a, n): the
            last error of model i folded in when model a is chosen (NaN: none),
            has_last (S, a, n) where it is not NaN. overhead_ms (S, n): overhead
            per cycle for each choice. compute (S, n): latency / control period.
        progress_delta, dt, cycles, terrain_class, progress_m, time_s: (S,) from the
            log, after each step (m, s, count, class index, m, s).
        start_progress_m, start_time_s, start_terrain_class: (E,) at each reset.
        outcome: (E,) the online env's ``info["outcome"]``. failure, goal: (E,) whether
            the last step earns those reward terms. terminated, truncated: (E,) how the
            episode ended. selectors, seeds: (E,) who recorded it. logs: (E,) each
            episode's log, as the dataset names it (``<selector>/<file>.npz`` under the
            folder it was made from; "" where a dataset does not say).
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
    logs: tuple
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
    episodes, episode_meta = read_episodes(path, meta)

    parts: dict[str, list] = {key: [] for key in _STEP_PARTS + _OBS_PARTS}
    outcomes, ends, starts, selectors, seeds, logs, lengths = [], [], [], [], [], [], []
    for e, (ep, em) in enumerate(zip(episodes, episode_meta, strict=True)):
        where = f"dataset {path} episode {e}"
        T = len(episode_field(ep, "actions", "", (None,), where, fix, "iu"))
        if T < 1:
            raise ArtifactError(f"{where} has no steps; {fix}")
        for key in ("terrain_now", "terrain_ahead"):
            parts[key].append(episode_field(ep, "observations", key, (T + 1, k), where, fix, "f"))
        parts["vehicle"].append(
            episode_field(ep, "observations", "vehicle", (T + 1, 8), where, fix, "f")
        )
        step = {
            "logged_action": ep["actions"].astype(np.int64),
            "logged_reward": episode_field(ep, "rewards", "", (T,), where, fix, "f"),
        }
        info = {
            key: episode_field(ep, "infos", key, (T + 1, *shape), where, fix)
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
            episode_steps(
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
        logs.append(str(em.get("log", "")))
        lengths.append(T)

    cat = {key: np.concatenate(v) for key, v in parts.items()}
    cost = cat.pop("cost_each")
    competence = competence_coefficients(cat.pop("cf"), cat.pop("p_ext"), cat.pop("mask"), eta)
    c_probe = cost_coefficients(cost, cat.pop("valid"), eta)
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
        logs=tuple(logs),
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
