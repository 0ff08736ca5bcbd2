"""``ADOOffroadReplayEnv``: model selection on recorded episodes (spec in the class)."""

from __future__ import annotations

import dataclasses

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from ado_gym.config import from_dict
from ado_gym.envs.branch_data import BranchConsequences, load_branches
from ado_gym.envs.config import RewardConfig, reset_options
from ado_gym.envs.episode_metrics import EpisodeRecord
from ado_gym.envs.observation import UNSCORED, observation_space, pack_competence
from ado_gym.envs.replay_data import ReplayData, load_replay_data
from ado_gym.errors import AdoGymError, ConfigError
from ado_gym.orchestration.competence import with_fallback


@dataclasses.dataclass(frozen=True)
class ReplayConfig:
    """What an ``ADOOffroadReplayEnv`` replays.

    Attributes:
        dataset: a dataset id (``namespace/name-vN``, under ``MINARI_DATASETS_PATH`` or
            shipped) or folder; None: the shipped ``envs.dataset_reader.DEFAULT_DATASET``.
        reward: reward weights (``RewardConfig`` fields as a dict); None: those of the
            env that recorded the dataset.
        branches: a branch dataset of this dataset's episodes (``envs.branch_data``, made
            by ``eval.branches.branches_for_dataset``); None: the log's consequences only.
    """

    dataset: str | None = None
    reward: dict | None = None
    branches: str | None = None

    def __post_init__(self) -> None:
        if self.dataset is not None and not (isinstance(self.dataset, str) and self.dataset):
            raise ConfigError(f"dataset must be a dataset id or folder, got {self.dataset!r}")
        if self.reward is not None:
            if not isinstance(self.reward, dict):
                raise ConfigError(f"reward must be an object of weights, got {self.reward!r}")
            try:
                from_dict(RewardConfig, self.reward)
            except ConfigError as exc:
                raise ConfigError(f"reward: {exc}") from exc
        if self.branches is not None and not (isinstance(self.branches, str) and self.branches):
            raise ConfigError(f"branches must be a branch dataset folder, got {self.branches!r}")


#: Action types taken without conversion (bool is not among them).
_INTS = (int, np.int64, np.int32, np.intp)


class ADOOffroadReplayEnv(gym.Env):
    """Model selection for MPPI, replayed from recorded episodes (offline RL).

    ## Description

    Each episode is one recorded episode of ``ADOOffroad*`` (a Minari dataset made by
    ``ado-gym dataset``; ``envs.replay_data``). The logs hold, for every control cycle,
    every model's counterfactual error on the window of executed controls ending there.
    The agent's action picks the model whose error and latency are charged, and the
    competence observations are recomputed as the online env computes them for that
    choice: the chosen model's error folded into the competence map on every cycle's
    window, each other model's on its inactive schedule (every ``inactive_every``
    cycles), with the online env's own update rule (``orchestration.competence``). No
    physics, no planner, no torch: a step is a few numpy operations (tens of thousands
    of steps per second), so selectors can be trained and evaluated on a million
    decisions in minutes.

    **Blind spot.** The trajectory is the logged one, as in the paper's offline sweep:
    the action cannot change where the robot goes, how fast, whether it gets stuck or
    rolls over, what the terrain ahead is, or when the episode ends. A model that would
    have driven differently (a slower, latency-limited M3; an M1 that slides off a
    slope) is scored on windows it did not drive. The replay return of a selector is
    an off-policy estimate of its online return; ``ado-gym ope`` measures how well the
    two agree.

    ## Action Space

    ``Discrete(n)``: the model index, 0 = M1 ... as in ``ADOOffroadEnv``.

    ## Observation Space

    The ``Dict`` of ``ADOOffroadEnv`` (``envs.observation``) without ``image``:
    ``competence`` and ``competence_map`` recomputed for the agent's choices,
    ``terrain_now`` and ``terrain_ahead`` as logged, ``vehicle`` as logged but its
    throttle limit that of the agent's last choice, ``active_model`` its one-hot.

    ## Rewards

    The named terms of ``RewardConfig`` (those of the recording env unless ``reward``
    is given), each in ``info["reward_terms"]``: ``progress`` and ``time`` from the
    log; ``error`` from the chosen model's latest counterfactual error, ``compute``
    from its latency; ``failure`` and ``goal`` from the logged outcome on the last step.

    **Branch consequences** (``branches=FOLDER``, a branch dataset of this dataset's
    episodes made by ``eval.branches.branches_for_dataset``): at a step that has a branch
    point, the chosen model's branch outcome is charged. A branch that ``stranded`` or
    ``rolled`` adds the ``failure`` term and ends the episode as the online env would
    (rolled: terminated with outcome ``rollover``; stranded: truncated with ``stuck``);
    ``through`` and ``none`` go on. This closes the blind spot above at the branch
    points only: between them the trajectory is still the logged one.

    ## Starting State

    A recorded episode drawn uniformly from ``np_random`` (same seed, same episode),
    or the one ``options={"episode": i}`` names; the competence map starts empty with
    each model's cost C from its latency, as online.

    ## Episode End

    After the logged number of decisions: terminated if the recorded episode was
    (success, rollover, off the map), truncated otherwise (stuck, timeout); with
    ``branches``, also at a branch point where the chosen model's branch failed.
    ``info["episode_metrics"]`` holds the online env's metrics for the replayed choices
    (error, inference ms per cycle, return) and the logged ones (traversal, outcome).

    ## Info

    The online env's keys that a log can give: ``errors`` (each model's latest
    counterfactual error, -1 unscored), ``active_model``, ``latency_ms``, ``overhead_ms``
    (for the choice), ``terrain_class``, ``time_s``, ``progress_m`` (logged),
    ``success``, ``outcome``, ``reward_terms``; and ``dataset_episode`` (the replayed
    episode's index) and ``logged_action`` (what the recorded selector chose); with
    ``branches``, ``branch_outcome``: the chosen model's branch outcome at this step
    (``through``, ``stranded``, ``rolled``, ``none``; None without a branch point).

    ## Arguments

    ``gym.make("ADOOffroadReplay-v0", dataset=None, reward=None, branches=None)``:
    ``ReplayConfig``. A branch dataset of another dataset (or of live episodes) is
    refused with an ``ArtifactError``.

    ## Reset Arguments

    ``seed``; ``options={"episode": i}`` replays episode i of the dataset.

    ## Version History

    - v0: replays format 1 datasets; the default is the shipped
      ``ado-gym/proving_ground/mixed-v1``, recorded on ``ADOOffroadFast-v0`` (the proving ground).
      The ``branches`` option charges counterfactual branch consequences; without it the
      env is unchanged. Misuse (a step before a reset or after the end) raises
      ``AdoGymError``.
    """

    metadata = {"render_modes": []}

    def __init__(self, render_mode: str | None = None, **kwargs) -> None:
        if render_mode is not None:
            raise ConfigError("the replay env renders nothing; render_mode must be None")
        self.config = from_dict(ReplayConfig, kwargs)
        self.data: ReplayData = load_replay_data(self.config.dataset)
        d = self.data
        self.model_names = d.model_names
        self.n, self.k = d.n, d.k
        self.reward_config = (
            d.reward if self.config.reward is None else from_dict(RewardConfig, self.config.reward)
        )
        self.action_space = spaces.Discrete(self.n)
        self.observation_space = observation_space(self.n, self.k)
        k1 = self.k + 1
        # flat index into a step's coefficients of (model i, regime, known, entry): the
        # entries of the unknown regime-r rows, per chosen model a (n, n, K + 1)
        regime = np.eye(self.n, dtype=np.intp)
        self._base = (np.arange(self.n)[:, None] * 4 + 2 * regime[:, :, None]) * k1 + np.arange(k1)
        self._k1 = k1
        self._rows = np.arange(self.n)
        self._regime = regime
        self._onehot = np.eye(self.n, dtype=np.float32)
        self._episode: int | None = None
        self._branches = None if self.config.branches is None else self._load_branches()
        # (outcome, terminated) of a failed branch that ended the episode, else None
        self._consequence: tuple[str, bool] | None = None

    def _load_branches(self) -> BranchConsequences:
        return BranchConsequences(load_branches(self.config.branches), self.data)

    @property
    def driven_path(self) -> tuple[np.ndarray, np.ndarray]:
        """``(xy (0, 2), models (0,))``, read-only: the replay env drives no path of its own
        (the online env's ``driven_path`` has the same layout)."""
        xy, models = np.zeros((0, 2)), np.zeros(0, np.int64)
        xy.flags.writeable = models.flags.writeable = False
        return xy, models

    # -- gymnasium API --------------------------------------------------------------------

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        options = reset_options(options, ("episode",))
        d = self.data
        if "episode" in options:
            e = options["episode"]
            if (
                isinstance(e, bool)
                or not isinstance(e, (int, np.integer))
                or not (0 <= e < d.episodes)
            ):
                raise ConfigError(f"episode must be an int in [0, {d.episodes - 1}], got {e!r}")
        else:
            e = self.np_random.integers(d.episodes)
        self._episode = int(e)
        self._s = int(d.step_start[e])  # the next step's row
        self._o = int(d.obs_start[e])  # the observation's row
        self._end = int(d.step_start[e + 1])
        shape = (self.n, self.k + 1)  # entries: global, then the K clusters
        self._X = np.zeros((3, *shape))  # E, V, W of every entry
        self._known = np.zeros(shape, np.intp)  # k1 where the entry has an estimate, else 0
        self._C = d.c_init.copy()
        self._latest = np.full(self.n, UNSCORED)
        self._active = 0
        self._throttle = 1.0  # the online env's limit before the first decision
        self._actions: list[int] = []
        self._chosen_errors: list[float] = []
        self._return = 0.0
        self._consequence = None
        return self._observation(), self._info(None, None, {}, {})

    def step(self, action):
        if self._episode is None:
            raise AdoGymError("call reset() before step()")
        if self._s >= self._end or self._consequence is not None:
            raise AdoGymError("the episode has ended; call reset()")
        a = self._check_action(action)
        d, s = self.data, self._s
        # the competence update of this step for the choice: one gather, then the affine
        # (E) and quadratic (V) maps of envs.replay_coefficients
        c = d.coef[s][:, self._base[a] + self._known]  # (8, n, K + 1)
        X = self._X  # (E, V, W), each (n, K + 1)
        new = c[0:3] * X + c[3:6]
        new[1] += (c[6] + c[7] * X[0]) * X[0]
        self._X = new
        self._known = (new[2] > 0) * self._k1
        P, Q = d.cost[s, a]
        self._C[a] = P * self._C[a] + Q
        np.copyto(self._latest, d.last_error[s, a], where=d.has_last[s, a])
        self._active = a
        self._throttle = float(d.throttle[a])
        self._s += 1
        self._o += 1
        e = self._episode
        extra = {"logged_action": int(d.logged_action[s])}
        if self._branches is not None:
            branch = self._branches.outcome(e, s - int(d.step_start[e]), a)
            self._consequence = self._branches.ends(branch)
            extra["branch_outcome"] = branch
        end = self._ended()
        terms = self._reward_terms(a, s, end)
        reward = float(sum(terms.values()))
        self._record(a, reward)
        if self._consequence is not None:
            terminated = self._consequence[1]
        else:
            terminated = bool(end and d.terminated[e])
        truncated = bool(end and not terminated)
        info = self._info(a, s, terms, extra)
        if end:
            info["episode_metrics"] = self.episode_metrics()
        return self._observation(), reward, terminated, truncated, info

    # -- step hooks -----------------------------------------------------------------------

    def _ended(self) -> bool:
        """Whether the episode is over: the log's end, or a failed branch's."""
        return self._s == self._end or self._consequence is not None

    def _outcome(self) -> str | None:
        """The episode's outcome once it is over (the branch's, else the log's)."""
        if not self._ended():
            return None
        if self._consequence is not None:
            return self._consequence[0]
        return self.data.outcome[self._episode]

    def _reward_terms(self, a: int, s: int, end: bool) -> dict[str, float]:
        d, e = self.data, self._episode
        logged_end = end and self._consequence is None
        return self.reward_config.terms(
            d.progress_delta[s],
            d.dt[s],
            self._latest[a],
            d.compute[s, a],
            failed=bool(self._consequence is not None or (logged_end and d.failure[e])),
            reached=bool(logged_end and d.goal[e]),
        )

    def _record(self, a: int, reward: float) -> None:
        """One step into the episode's metrics (summed up by ``episode_metrics``)."""
        self._actions.append(a)
        self._chosen_errors.append(self._latest[a])
        self._return += reward

    def _check_action(self, action) -> int:
        if type(action) in _INTS and 0 <= action < self.n:  # the common case, fast
            return int(action)
        a = np.asarray(action)
        if a.shape not in ((), (1,)):
            raise AdoGymError(f"action must be a single model index, got shape {a.shape}")
        a = a.reshape(())
        if a.dtype.kind == "f" and float(a).is_integer():
            a = a.astype(np.int64)
        if a.dtype.kind not in "iu" or not 0 <= int(a) < self.n:
            raise AdoGymError(
                f"action must be an int model index in [0, {self.n - 1}] "
                f"({', '.join(self.model_names)}), got {action!r}"
            )
        return int(a)

    def _observation(self) -> dict:
        d, o = self.data, self._o
        X = self._X
        # E_k and V_k at once: (2, n, K)
        k = with_fallback(X[:2, :, 1:], X[:2, :, 0], X[2, :, 1:], d.min_weight)
        vehicle = d.vehicle[o].copy()
        vehicle[7] = self._throttle
        return {
            **pack_competence(X[0, :, 0], X[1, :, 0], self._C, k[0], k[1]),
            "terrain_now": d.terrain_now[o].copy(),  # new arrays: callers may keep them
            "terrain_ahead": d.terrain_ahead[o].copy(),
            "vehicle": vehicle,
            "active_model": self._onehot[self._active].copy(),
        }

    def _info(self, a: int | None, s: int | None, terms: dict, extra: dict) -> dict:
        d, e = self.data, self._episode
        end = s is not None and self._ended()
        return {
            "errors": self._latest.copy(),
            "active_model": self._active,
            "latency_ms": 0.0 if a is None else float(d.latency_ms[a]),
            "overhead_ms": 0.0 if a is None else float(d.overhead_ms[s, a]),
            "terrain_class": int(d.start_terrain_class[e] if s is None else d.terrain_class[s]),
            "success": bool(end and self._outcome() == "success"),
            "outcome": self._outcome() if end else None,
            "reward_terms": terms,
            "time_s": float(d.start_time_s[e] if s is None else d.time_s[s]),
            "progress_m": float(d.start_progress_m[e] if s is None else d.progress_m[s]),
            "dataset_episode": e,  # not "episode": Monitor and SB3 use that key
            **extra,
        }

    def episode_metrics(self, outcome: str | None = None) -> dict:
        """The online env's episode metrics (``ADOOffroadEnv.episode_metrics``) for the
        replayed choices so far: the error, inference time and return of the choices,
        the traversal time, cross-track error and outcome of the logged trajectory
        (``outcome`` before the episode's end, e.g. ``"limit"``; else the logged one)."""
        d, e = self.data, self._episode
        first, steps = int(d.step_start[e]), len(self._actions)
        rows, acts = np.arange(first, first + steps), np.asarray(self._actions, np.intp)
        errors = [float(v) for v in self._chosen_errors if v != UNSCORED]
        cycles = d.cycles[rows]
        cycle_ms = (cycles * (d.latency_ms[acts] + d.overhead_ms[rows, acts])).sum()
        # the vehicle observation after each step holds its cross-track error (m)
        cross = np.abs(d.vehicle[int(d.obs_start[e]) + 1 : self._o + 1, 4])
        return EpisodeRecord(
            time_s=float(d.time_s[self._s - 1]) if steps else 0.0,
            errors=errors,
            cross_track_m=cross,
            outcome=self._outcome() if self._ended() else outcome,
            episode_return=self._return,
            decisions=steps,
            inference_total_ms=cycle_ms,
            cycles=cycles.sum(),
        ).metrics()
