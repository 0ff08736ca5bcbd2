"""Counterfactual branches: what each model would have done from decision points of
recorded episodes, for learners that should see consequences (the file format is
``envs.branch_data``).

At every ``every``-th decision of an episode the env is snapshotted (``env.snapshot()``);
each library model then drives from the restored state for ``branch_seconds``, and its
outcome (``through``, ``stranded``, ``rolled``, ``none``), progress, mean prediction error,
inference per cycle and wall and CPU time are recorded, with the observation at the point. The
episode then continues from the restored point with its own next action.

Restores are the fast kind (``restore(snap, exact=False)``: Bullet's ``restoreState``
and every piece's ``set_state``), so every branch of a point starts from the same
restored state and a point costs its branches only. The price: from the first point on,
the driven line is the recorded actions continued from restored states, not the
recorded trajectory bit for bit (its drift from the recording is measured per episode,
``progress_drift_m``; docs/env.md, "Snapshots and restore"). An exact restore of every
point would re-simulate the episode from its reset each time (quadratic in its length).

Two sources of episodes:

- ``make_branches``: a selector drives training-split courses live (``seeds``);
- ``branches_for_dataset``: the episodes of a replay dataset (``ado-gym dataset``),
  re-driven from their seeds and logged actions; the points are keyed by the dataset's
  episode and step, so ``ADOOffroadReplay-v0(branches=FOLDER)`` charges the chosen
  model's branch consequence.
"""

from __future__ import annotations

import dataclasses
import json
import math
import time

import gymnasium as gym
import numpy as np

import ado_gym
from ado_gym.config import SimConfig
from ado_gym.envs.branch_data import (
    JSON_NAME,
    NPZ_NAME,
    OUTCOMES,
    STRANDED_PROGRESS_M,
    BranchData,
    branch_timing,
    load_branches,
    write_branches,
)
from ado_gym.envs.config import EnvConfig
from ado_gym.envs.observation import UNSCORED
from ado_gym.errors import ConfigError
from ado_gym.io import check_install_target
from ado_gym.orchestration.latency import latency_mode
from ado_gym.terrain.courses import course_spec

#: What branches run on unless told otherwise: training-split hazard courses with the
#: fast planner and privileged perception, a decision every 10 cycles (0.2 s), zero-shot
#: (the shipped prior is fitted to camera clusters, not to privileged perception).
BRANCH_ENV_ID = "ADOOffroadProcedural-v0"
BRANCH_ENV_KWARGS = {
    "planner": "fast",
    "perception": "privileged",
    "decision_every": 10,
    "course_split": "train",
    "competence_prior": None,
}
#: Env outcomes -> branch outcomes (anything else, e.g. None or timeout, is decided by
#: the branch's progress).
_OUTCOME_OF = {
    "success": "through",
    "rollover": "rolled",
    "stuck": "stranded",
    "off_map": "stranded",
}


@dataclasses.dataclass(frozen=True)
class BranchSettings:
    """How branches are taken.

    Attributes:
        branch_seconds: simulated length of a branch, s (rounded up to whole decisions).
        every: a decision point every this many decisions, from the first (decision 0).
        max_decisions: stop an episode's main line after this many decisions (None: its
            end).
    """

    branch_seconds: float = 2.0
    every: int = 5
    max_decisions: int | None = None

    def __post_init__(self) -> None:
        b = self.branch_seconds
        if isinstance(b, bool) or not isinstance(b, (int, float)) or not 0 < b <= 60:
            raise ConfigError(f"branch_seconds must be in (0, 60] s, got {b!r}")
        for name in ("every", "max_decisions"):
            v = getattr(self, name)
            if v is None and name == "max_decisions":
                continue
            if isinstance(v, bool) or not isinstance(v, int) or not 1 <= v <= 100_000:
                raise ConfigError(f"{name} must be an integer in [1, 100000], got {v!r}")

    def decisions(self, env) -> int:
        """Decisions of ``env`` (an ``ADOOffroadEnv``) in one branch."""
        step_s = env.config.decision_every * SimConfig().control_period
        return max(1, math.ceil(round(self.branch_seconds / step_s, 9)))


def make_env(env_id: str = BRANCH_ENV_ID, env_kwargs: dict | None = None, defaults: bool = True):
    """The unwrapped env branches run on (``BRANCH_ENV_KWARGS`` under ``env_kwargs`` where
    ``defaults``; a dataset's episodes re-drive on exactly the env that recorded them).

    Raises:
        ConfigError: a joint-action env (branches are per model), the test split (it is
            for reporting only), ``save_competence`` (branches would write it), or
            measured latency (not reproducible), besides the env's own checks.
    """
    if env_id not in ado_gym.ENV_SPECS:
        raise ConfigError(f"unknown env id {env_id!r}; valid: {', '.join(ado_gym.ENV_IDS)}")
    under = BRANCH_ENV_KWARGS if defaults and env_id == BRANCH_ENV_ID else {}
    kwargs = {**under, **(env_kwargs or {})}
    # checked on the config first: refused before the library and the world are built
    cfg = EnvConfig.from_kwargs(**{**ado_gym.ENV_SPECS[env_id], **kwargs})
    problem = None
    if cfg.budgets is not None:
        problem = "branches drive one model each; a joint-action env (budgets) is not supported"
    elif course_spec(cfg.course).draw == "split" and cfg.course_split == "test":
        problem = "branches are training data; the test split is for reporting only"
    elif cfg.save_competence:
        problem = "save_competence would be written by every branch that ends the episode"
    elif not latency_mode(cfg.latency).reproducible:
        problem = (
            f"latency={cfg.latency!r} does not reproduce (its charges vary from run to "
            "run); use 'jetson' or 'zero'"
        )
    if problem:
        raise ConfigError(problem)
    return gym.make(env_id, **kwargs).unwrapped


def branch_episode(env, seed: int, settings: BranchSettings, selector=None, actions=None) -> dict:
    """One episode of ``env`` from ``reset(seed=seed)`` with branches at its decision
    points; its actions come from ``selector`` (live) or ``actions`` (recorded).

    Returns:
        ``{"points": [...], "episode": {...}}``: per point the observation vector, the
        decision index, time, progress, the episode's own action and per model the
        branch's outcome code, progress, error, inference ms, wall and CPU s; the episode's
        seed, decisions, outcome and the progress it reached after each decision.
    """
    if (selector is None) == (actions is None):
        raise ConfigError("give either a selector or the recorded actions")
    obs, info = env.reset(seed=seed)
    if selector is not None:
        selector.reset(seed)
    n, decisions = env.n, settings.decisions(env)
    limit = settings.max_decisions or env.max_episode_steps
    if actions is not None:
        limit = min(limit, len(actions))
    points, progress, outcome, t = [], [], None, 0
    while t < limit:
        if t % settings.every == 0:
            snap = env.snapshot()
            branches = [_branch(env, snap, m, decisions, info["progress_m"]) for m in range(n)]
            env.restore(snap, exact=False)
            env.release(snap)
        action = int(actions[t]) if actions is not None else int(selector.select(obs, info))
        if t % settings.every == 0:
            points.append(_point(env, obs, info, t, action, branches))
        next_obs, reward, terminated, truncated, info = env.step(action)
        if selector is not None:
            selector.update(obs, action, reward, next_obs, info)
        obs, t = next_obs, t + 1
        progress.append(float(info["progress_m"]))
        if terminated or truncated:
            outcome = info["outcome"]
            break
    episode = {"seed": int(seed), "decisions": t, "outcome": outcome, "progress_m": progress}
    return {"points": points, "episode": episode}


def classify(env_outcome: str | None, gained_m: float) -> str:
    """The branch outcome (``OUTCOMES``) of a branch that ended with the env's
    ``env_outcome`` (None: still going) after gaining ``gained_m`` of arc length (m)."""
    outcome = _OUTCOME_OF.get(env_outcome)
    if outcome is None:
        outcome = "stranded" if gained_m < STRANDED_PROGRESS_M else "none"
    return outcome


def _point(env, obs: dict, info: dict, t: int, action: int, branches: list) -> dict:
    return {
        "obs": gym.spaces.flatten(env.observation_space, obs).astype(np.float32),
        "step": t,
        "time_s": float(info["time_s"]),
        "progress_m": float(info["progress_m"]),
        "action": action,
        "branches": branches,
    }


def _branch(env, snap, model: int, decisions: int, progress0: float) -> dict:
    """Model ``model`` driving ``decisions`` decisions from ``snap`` (fast restore)."""
    start, cpu = time.perf_counter(), time.process_time()
    env.restore(snap, exact=False)
    errors, cycle_ms, cycles, info = [], 0.0, 0, None
    for _ in range(decisions):
        _, _, terminated, truncated, info = env.step(model)
        e = float(info["errors"][model])
        if e != UNSCORED:
            errors.append(e)
        d = len(info["cycle_overhead_ms"])
        cycle_ms += d * info["latency_ms"] + float(np.sum(info["cycle_overhead_ms"]))
        cycles += d
        if terminated or truncated:
            break
    gained = float(info["progress_m"]) - progress0
    return {
        "outcome": OUTCOMES.index(classify(info["outcome"], gained)),
        "branch_progress_m": gained,
        "error": float(np.mean(errors)) if errors else UNSCORED,
        "inference_ms": cycle_ms / max(cycles, 1),
        "wall_s": time.perf_counter() - start,
        "cpu_s": time.process_time() - cpu,
    }


def _assemble(env, env_id: str, env_kwargs: dict, settings, episodes: list, source) -> tuple:
    """(meta, arrays) of ``write_branches`` from ``branch_episode`` results."""
    pts = [(e, p) for e, ep in enumerate(episodes) for p in ep["points"]]
    dim = gym.spaces.flatdim(env.observation_space)
    arrays = {
        "obs": np.array([p["obs"] for _, p in pts], np.float32).reshape(len(pts), dim),
        "episode": np.array([e for e, _ in pts], np.int64),
        "step": np.array([p["step"] for _, p in pts], np.int64),
        "time_s": np.array([p["time_s"] for _, p in pts], np.float64),
        "progress_m": np.array([p["progress_m"] for _, p in pts], np.float64),
        "action": np.array([p["action"] for _, p in pts], np.int64),
    }
    for key, dtype in (
        ("outcome", np.int8),
        ("branch_progress_m", np.float64),
        ("error", np.float64),
        ("inference_ms", np.float64),
        ("wall_s", np.float64),
        ("cpu_s", np.float64),
    ):
        rows = [[b[key] for b in p["branches"]] for _, p in pts]
        arrays[key] = np.array(rows, dtype).reshape(len(pts), env.n)
    layout, start = {}, 0
    for key, space in env.observation_space.spaces.items():  # Dict keeps its keys sorted
        size = gym.spaces.flatdim(space)
        layout[key] = [start, start + size]
        start += size
    meta = {
        "env_id": env_id,
        "env_kwargs": env_kwargs,
        "model_names": list(env.model_names),
        "outcomes": list(OUTCOMES),
        "branch_seconds": settings.branch_seconds,
        "branch_decisions": settings.decisions(env),
        "every": settings.every,
        "max_decisions": settings.max_decisions,
        "restore": "fast (restoreState + set_state); docs/env.md, Snapshots and restore",
        "obs_layout": layout,
        "source": source,
        "episodes": [ep["episode"] for ep in episodes],
        "timing": branch_timing(arrays),
    }
    return meta, arrays


def make_branches(
    out,
    seeds,
    selector: str = "fixed-m3",
    env_id: str = BRANCH_ENV_ID,
    env_kwargs: dict | None = None,
    settings: BranchSettings | None = None,
) -> BranchData:
    """Branches along episodes that ``selector`` drives live, one per reset seed, written
    to the folder ``out`` (``envs.branch_data``). The default selector, M3, drives the
    hazard courses through, so its points cover the whole course.

    Raises:
        ConfigError: bad settings, seeds or env (``make_env``).
    """
    from ado_gym.policies.base import make_selector

    settings = settings or BranchSettings()
    seeds = _check_seeds(seeds)
    check_install_target(out, (NPZ_NAME, JSON_NAME))  # refused before any work
    env = make_env(env_id, env_kwargs)
    try:
        episodes = []
        for seed in seeds:
            chooser = make_selector(selector)
            ep = branch_episode(env, seed, settings, selector=chooser)
            ep["episode"].update(selector=selector, dataset_episode=None)
            episodes.append(ep)
        meta, arrays = _assemble(env, env_id, env_kwargs or {}, settings, episodes, None)
    finally:
        env.close()
    write_branches(out, meta, arrays)
    return load_branches(out)


def branches_for_dataset(
    out,
    dataset=None,
    episodes=None,
    settings: BranchSettings | None = None,
    env_kwargs: dict | None = None,
    episode_env_kwargs=None,
) -> BranchData:
    """Branches along the episodes of a replay dataset (id or folder; None: the shipped
    one), re-driven on the env that recorded them from their seeds and logged actions.
    Each episode's ``progress_drift_m`` is the largest gap between the re-driven and the
    logged progress (m), and ``progress_drift_first_m`` that gap over the decisions
    before the second branch point (after one fast restore only): there, centimetres
    mean the env is not the one that recorded the dataset; later the restores' millimetres
    can grow where contact is chaotic (the whole episode's gap reached 2.4 m on a board's
    recorded episodes whose first stretches stayed within 6.5 mm). ``episodes``: the
    dataset episodes to use (None: all).
    ``env_kwargs``: over the recorded ones, for what the log does not name but the id's
    defaults have changed since (e.g. ``{"planner": "lite"}`` for a recording made when
    the fast preset was K = 256, H = 20). ``episode_env_kwargs``: a function of the
    dataset episode's index giving kwargs over those for that episode alone, for what a
    dataset leaves out because it differs per episode (``eval.dataset.PER_EPISODE_KWARGS``,
    e.g. the course seed of each of a leaderboard's training episodes); the branch file
    records the shared kwargs, and each episode's own in its ``episode_env_kwargs``.

    Raises:
        ArtifactError: the dataset cannot be read. ConfigError: bad settings or episodes.
    """
    check_install_target(out, (NPZ_NAME, JSON_NAME))  # refused before any work
    meta, arrays = dataset_branches(dataset, episodes, settings, env_kwargs, episode_env_kwargs)
    write_branches(out, meta, arrays)
    return load_branches(out)


def dataset_branches(
    dataset=None, episodes=None, settings=None, env_kwargs=None, episode_env_kwargs=None
) -> tuple[dict, dict]:
    """``branches_for_dataset``'s (meta, arrays) for ``write_branches``, without writing
    them (for a worker whose caller writes the file).

    Raises:
        ArtifactError: the dataset cannot be read. ConfigError: bad settings or episodes,
            or an env whose decisions or models differ from the recording's.
    """
    from ado_gym.envs.replay_data import load_replay_data

    settings = settings or BranchSettings()
    data = load_replay_data(dataset)
    chosen = list(range(data.episodes)) if episodes is None else list(episodes)
    for e in chosen:
        if isinstance(e, bool) or not isinstance(e, (int, np.integer)):
            raise ConfigError(f"episodes must be dataset episode indices, got {e!r}")
        if not 0 <= e < data.episodes:
            raise ConfigError(f"episode {e} out of range: the dataset has {data.episodes}")
    if len(set(chosen)) != len(chosen):
        raise ConfigError(f"episodes lists a dataset episode twice: {chosen}")
    env_id = data.block["env_id"]
    kwargs = {**data.block["env_kwargs"], **(env_kwargs or {})}
    own = {e: dict(episode_env_kwargs(e)) if episode_env_kwargs else {} for e in chosen}
    envs = {}  # one env per distinct per-episode setting, built when first needed

    def env_of(e: int | None):
        mine = own.get(e, {})
        key = json.dumps(mine, sort_keys=True)
        if key not in envs:
            envs[key] = _recording_env(data, env_id, {**kwargs, **mine})
        return envs[key]

    env = env_of(chosen[0] if chosen else None)  # the one _assemble describes
    try:
        results = []
        for e in chosen:
            lo, hi = int(data.step_start[e]), int(data.step_start[e + 1])
            ep = branch_episode(
                env_of(e), int(data.seeds[e]), settings, actions=data.logged_action[lo:hi]
            )
            done = len(ep["episode"]["progress_m"])
            drift = np.abs(
                np.asarray(ep["episode"]["progress_m"]) - data.progress_m[lo : lo + done]
            )
            ep["episode"].update(
                selector=data.selectors[e],
                dataset_episode=int(e),
                progress_drift_m=float(drift.max()) if done else 0.0,
                # before the second restore: the stretch that tells the env apart
                progress_drift_first_m=float(drift[: settings.every].max()) if done else 0.0,
            )
            if own[e]:
                ep["episode"]["episode_env_kwargs"] = own[e]
            results.append(ep)
        source = {"dataset": data.dataset_id, "episodes": data.episodes, "steps": data.steps}
        meta, arrays = _assemble(env, env_id, kwargs, settings, results, source)
    finally:
        for made in envs.values():
            made.close()
    return meta, arrays


def _recording_env(data, env_id: str, kwargs: dict):
    """The env that re-drives ``data``'s episodes: ``make_env`` without the live
    defaults, refused if it decides at another period or plans with other models than
    the recording (its logged actions would then mean something else)."""
    env = make_env(env_id, kwargs, defaults=False)
    recorded = (int(data.block["decision_every"]), list(data.block["model_names"]))
    mine = (int(env.config.decision_every), list(env.model_names))
    if mine != recorded:
        env.close()
        raise ConfigError(
            f"the re-drive env decides every {mine[0]} cycles with {mine[1]}, the dataset "
            f"was recorded every {recorded[0]} with {recorded[1]}: pass env_kwargs that "
            "match its recording"
        )
    return env


def _check_seeds(seeds) -> list[int]:
    seeds = list(seeds)
    if not seeds:
        raise ConfigError("seeds must name at least one reset seed")
    for s in seeds:
        if isinstance(s, bool) or not isinstance(s, (int, np.integer)) or not 0 <= s < 2**32:
            raise ConfigError(f"seeds must be integers in [0, 2**32), got {s!r}")
    return [int(s) for s in seeds]
