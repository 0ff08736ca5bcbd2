"""``ADOOffroadEnv``: model selection for MPPI as a Gymnasium environment.

The action is which model of the library (M1, M2, M3) MPPI uses for the next
``decision_every`` control cycles. Everything else (perception, planning,
latency, physics, counterfactual replay, competence map) runs inside, in
``OrchestratedLoop``; the observation exposes what ADO's score needs, so every
selector sees the same information as ADO.
"""

from __future__ import annotations

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from ado_gym.envs.config import EnvConfig
from ado_gym.errors import AdoGymError, ConfigError

#: Observation bound for errors, variances and costs; larger values are clipped.
OBS_CLIP = 10.0
#: Value of ``info["errors"][i]`` before model i has been scored in the episode.
UNSCORED = -1.0
#: Layout of the ``vehicle`` observation.
VEHICLE_FIELDS = (
    "speed_mps",
    "roll",
    "pitch",
    "yaw_rate",
    "cross_track_m",
    "heading_error",
    "progress_frac",
    "throttle_max",
)
_VEHICLE_LOW = np.array([-3.0, -np.pi, -np.pi, -10.0, -8.0, -np.pi, 0.0, 0.0], np.float32)
_VEHICLE_HIGH = np.array([3.0, np.pi, np.pi, 10.0, 8.0, np.pi, 1.0, 1.0], np.float32)


def unpack_competence(obs: dict) -> tuple[np.ndarray, ...]:
    """E, V, C (n,) and E_k, V_k (n, K) from an observation (batch dims not supported)."""
    comp = np.asarray(obs["competence"], dtype=np.float64)
    n = comp.shape[-1] // 3
    cmap = np.asarray(obs["competence_map"], dtype=np.float64)
    k = cmap.shape[-1] // (2 * n)
    return (
        comp[:n],
        comp[n : 2 * n],
        comp[2 * n :],
        cmap[: n * k].reshape(n, k),
        cmap[n * k :].reshape(n, k),
    )


class ADOOffroadEnv(gym.Env):
    """See the module docstring and ``EnvConfig`` for the options.

    Observation (Dict, float32; the competence entries are flat 1-D vectors so SB3's
    ``MultiInputPolicy`` takes them as they are: ``unpack_competence`` restores the shapes):
        competence (3 n): E (n), then V (n), then C (n) (C = latency / control period);
        competence_map (2 n K): E_k (n x K, row-major), then V_k (n x K) (unknown -> global);
        terrain_now (K): P(k | xi) at the robot; terrain_ahead (K): along the plan;
        vehicle (8): ``VEHICLE_FIELDS``; active_model (n): one-hot of the last action.
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": 10}

    def __init__(self, render_mode: str | None = None, **kwargs) -> None:
        if render_mode not in (None, "rgb_array"):
            raise ConfigError(f"render_mode must be None or 'rgb_array', got {render_mode!r}")
        self.config = EnvConfig.from_kwargs(**kwargs)
        self.render_mode = render_mode
        cfg = self.config
        from ado_gym.dynamics.library import MODEL_NAMES, load_library
        from ado_gym.orchestration.latency import LatencyModel

        self.model_names = MODEL_NAMES
        self.library = load_library()
        self.latency = LatencyModel(cfg.latency, self.model_names)
        self.n = len(self.library)
        self.k = 5
        self._loop = None  # built at the first reset (needs the course)
        self.action_space = spaces.Discrete(self.n)
        obs = {
            "competence": spaces.Box(0.0, OBS_CLIP, (3 * self.n,), np.float32),
            "competence_map": spaces.Box(0.0, OBS_CLIP, (2 * self.n * self.k,), np.float32),
            "terrain_now": spaces.Box(0.0, 1.0, (self.k,), np.float32),
            "terrain_ahead": spaces.Box(0.0, 1.0, (self.k,), np.float32),
            "vehicle": spaces.Box(_VEHICLE_LOW, _VEHICLE_HIGH, dtype=np.float32),
            "active_model": spaces.Box(0.0, 1.0, (self.n,), np.float32),
        }
        if cfg.image_obs:
            from ado_gym.config import CameraConfig

            cam = CameraConfig()
            obs["image"] = spaces.Box(0, 255, (cam.height, cam.width, 3), np.uint8)
        self.observation_space = spaces.Dict(obs)
        self._prior = None
        if cfg.competence_prior:
            from ado_gym.orchestration.competence import CompetenceMap

            self._prior = CompetenceMap.load(cfg.competence_prior, self.model_names, self.k)
        self._closed = False

    # -- construction ---------------------------------------------------------------------

    def _make_loop(self, course):
        from ado_gym.config import ResidualConfig
        from ado_gym.orchestration.loop import OrchestratedLoop
        from ado_gym.perception.pipeline import make_perception
        from ado_gym.planning.closed_loop import ClosedLoop
        from ado_gym.planning.mppi import PRESETS
        from ado_gym.sim.world import World

        cfg = self.config
        world = World(course)
        loop = ClosedLoop(world, self.library, PRESETS[cfg.planner]())
        perception = make_perception(cfg.perception, course)
        return OrchestratedLoop(
            loop,
            perception,
            self.latency,
            ResidualConfig(window=cfg.window, lam=cfg.lam),
            cfg.eta,
            cfg.inactive_every,
            use_camera=cfg.perception == "camera",
        )

    def _course(self):
        from ado_gym.terrain.courses import make_course

        seed = int(self.np_random.integers(2**31)) if self.config.course == "procedural" else None
        return make_course(self.config.course, seed=seed)

    # -- gymnasium API --------------------------------------------------------------------

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        if self._closed:
            raise RuntimeError("this env is closed; make a new one")
        if options is not None and not isinstance(options, dict):
            raise ConfigError(f"reset options must be a dict, got {options!r}")
        options = dict(options or {})
        unknown = sorted(set(options) - {"competence_prior"}, key=str)
        if unknown:
            raise ConfigError(f"unknown reset option(s) {unknown}; valid: competence_prior")
        prior = self._prior
        if options.get("competence_prior"):
            from ado_gym.orchestration.competence import CompetenceMap

            prior = CompetenceMap.load(options["competence_prior"], self.model_names, self.k)
        course = self._course()
        if self._loop is None:
            self._loop = self._make_loop(course)
            self._loop.reset(int(self.np_random.integers(2**31)), prior=prior)
        else:
            self._loop.reset(int(self.np_random.integers(2**31)), course=course, prior=prior)
        self._active = 0
        self._throttle_max = 1.0
        self._loop.loop.planner.throttle_max = 1.0
        # -1 marks "not scored yet this episode" (NaN would break equality checks on info)
        self._latest_errors = np.full(self.n, UNSCORED)
        self._path_xy = [self._loop.loop.world.state()[:2].copy()]
        self._path_models: list[int] = []
        self._plan_xy = None
        self._episode = {
            "errors": [],
            "inference_ms": [],
            "cross_track": [],
            "steps": 0,
            "return": 0.0,
        }
        self._last_progress = self._loop.loop.progress()[0]
        self._best_progress, self._best_progress_t = self._last_progress, 0.0
        return self._observation(), self._info({}, done=False)

    def step(self, action):
        if self._loop is None:
            raise RuntimeError("call reset() before step()")
        action = self._check_action(action)
        cfg = self.config
        loop = self._loop
        world = loop.loop.world
        self._active = action
        t0 = world.time
        self._set_speed_limit(action)
        infos = []
        outcome = None
        for _ in range(cfg.decision_every):
            # replays wait for the flush below: nothing reads the competence map within
            # a decision, and one batch per model is several times cheaper
            info = loop.control_cycle(action, defer=True)
            infos.append(info)
            self._path_xy.append(world.state()[:2].copy())
            self._path_models.append(action)
            outcome = self._outcome()
            if outcome is not None:
                break
        loop.flush()
        for info in infos:
            for i, e in info.errors.items():
                self._latest_errors[i] = e
        self._plan_xy = infos[-1].cycle.plan.trajectory[:, :2].numpy()
        progress, cross = loop.loop.progress()
        self._episode["cross_track"].append(abs(cross))
        dt = world.time - t0
        error = self._latest_errors[action]
        error = 0.0 if error == UNSCORED else float(error)
        compute = float(np.mean([i.latency_s for i in infos])) / loop.loop.sim.control_period
        w = cfg.reward
        terms = {
            "progress": w.progress * (progress - self._last_progress),
            "time": -w.time * dt,
            "error": -w.error * error,
            "compute": -w.compute * compute,
            "failure": -w.failure if outcome in ("rollover", "off_map", "stuck") else 0.0,
            "goal": w.goal if outcome == "success" else 0.0,
        }
        reward = float(sum(terms.values()))
        self._last_progress = progress
        ep = self._episode
        ep["steps"] += 1
        ep["return"] += reward
        if self._latest_errors[action] != UNSCORED:
            ep["errors"].append(float(self._latest_errors[action]))
        ep["inference_ms"] += [1000 * (i.latency_s + i.overhead_s) for i in infos]
        terminated = outcome in ("success", "rollover", "off_map")
        truncated = outcome in ("stuck", "timeout")
        info = self._info(terms, done=terminated or truncated, outcome=outcome, infos=infos)
        return self._observation(), reward, terminated, truncated, info

    def _check_action(self, action) -> int:
        if isinstance(action, np.ndarray):
            if action.shape not in ((), (1,)):
                raise AdoGymError(f"action must be a single model index, got shape {action.shape}")
            action = action.reshape(-1)[0]
        if isinstance(action, (bool, np.bool_)) or not isinstance(action, (int, np.integer)):
            if isinstance(action, (float, np.floating)) and float(action).is_integer():
                action = int(action)
            else:
                raise AdoGymError(
                    f"action must be an int model index in [0, {self.n - 1}] "
                    f"({', '.join(self.model_names)}), got {action!r}"
                )
        if not 0 <= int(action) < self.n:
            raise AdoGymError(
                f"action {int(action)} out of range: valid model indices are "
                f"0..{self.n - 1} ({', '.join(self.model_names)})"
            )
        return int(action)

    def _set_speed_limit(self, model: int) -> None:
        period = self._loop.loop.sim.control_period
        ratio = self.latency.nominal(model) / period
        self._throttle_max = 1.0 / (1.0 + self.config.speed_limit_gain * ratio)
        self._loop.loop.planner.throttle_max = self._throttle_max

    def _outcome(self) -> str | None:
        loop = self._loop.loop
        world = loop.world
        state = world.state()
        if loop.reached_goal(state):
            return "success"
        if world.rolled_over(state=state):
            return "rollover"
        if world.out_of_map(margin=0.05, state=state):
            return "off_map"
        progress = loop.progress()[0]
        if progress > self._best_progress + 0.2:
            self._best_progress, self._best_progress_t = progress, world.time
        if world.time - self._best_progress_t > self.config.stuck_seconds:
            return "stuck"
        if world.time >= self.config.max_seconds:
            return "timeout"
        return None

    # -- observation / info ---------------------------------------------------------------

    def _observation(self) -> dict:
        loop = self._loop
        comp = loop.competence
        e_k, v_k = comp.estimates()
        world = loop.loop.world
        s = world.state()
        progress, cross, tangent = loop.loop.track()
        heading_err = float(np.arctan2(np.sin(s[5] - tangent), np.cos(s[5] - tangent)))
        vehicle = np.array(
            [
                s[6],
                s[3],
                s[4],
                s[11],
                cross,
                heading_err,
                float(progress) / loop.loop.path.length,
                self._throttle_max,
            ],
            np.float32,
        )
        active = np.zeros(self.n, np.float32)
        active[self._active] = 1.0
        obs = {
            "competence": np.clip(np.concatenate([comp.E, comp.V, comp.C]), 0, OBS_CLIP),
            "competence_map": np.clip(np.concatenate([e_k.ravel(), v_k.ravel()]), 0, OBS_CLIP),
            "terrain_now": np.clip(loop.perception.now(s[:2]), 0, 1),
            "terrain_ahead": np.clip(loop.p_future, 0, 1),
            "vehicle": np.clip(vehicle, _VEHICLE_LOW, _VEHICLE_HIGH),
            "active_model": active,
        }
        obs = {k: v.astype(np.float32) for k, v in obs.items()}
        if self.config.image_obs:
            obs["image"] = world.capture().rgb
        return obs

    def _info(
        self, terms: dict, done: bool, outcome: str | None = None, infos: list | None = None
    ) -> dict:
        loop = self._loop
        world = loop.loop.world
        info = {
            "errors": self._latest_errors.copy(),
            "active_model": self._active,
            "latency_ms": 1000 * (infos[-1].latency_s if infos else 0.0),
            "overhead_ms": 1000 * (float(np.mean([i.overhead_s for i in infos])) if infos else 0.0),
            "terrain_class": world.class_under_vehicle(),
            "success": outcome == "success",
            "outcome": outcome,
            "reward_terms": terms,
            "time_s": world.time,
            # per control cycle of this step, for logs: (d, 12) states at cycle start, (d, 2)
            # executed [throttle, steer]
            "cycle_states": (
                np.stack([i.cycle.state for i in infos]).astype(np.float32)
                if infos
                else np.zeros((0, 12), np.float32)
            ),
            "cycle_controls": (
                np.stack([i.cycle.control for i in infos]).astype(np.float32)
                if infos
                else np.zeros((0, 2), np.float32)
            ),
            "progress_m": float(self._last_progress),  # set by reset/step before this
        }
        if done:
            ep = self._episode
            if self.config.save_competence:
                loop.competence.save(self.config.save_competence)
            info["episode_metrics"] = {
                "traversal_s": world.time,
                "error_mean": float(np.mean(ep["errors"])) if ep["errors"] else UNSCORED,
                "error_var": float(np.var(ep["errors"])) if ep["errors"] else UNSCORED,
                "inference_ms": float(np.mean(ep["inference_ms"])) if ep["inference_ms"] else 0.0,
                "cross_track_m": (float(np.mean(ep["cross_track"])) if ep["cross_track"] else 0.0),
                "success": outcome == "success",
                "outcome": outcome,
                "return": ep["return"],
                "decisions": ep["steps"],
            }
        return info

    def competence_map(self):
        """The live ``CompetenceMap`` (save it with ``.save(path)``)."""
        return self._loop.competence

    # -- rendering / closing --------------------------------------------------------------

    def render(self):
        if self.render_mode != "rgb_array" or self._loop is None:
            return None
        from ado_gym.eval.pictures import MODEL_RGB
        from ado_gym.terrain.render import TopDownView

        course = self._loop.loop.course
        if getattr(self, "_view_for", None) is not course:
            self._view = TopDownView(course, px_per_m=40)
            self._view_for = course
        img = self._view.course_image()
        if self._path_models:
            colours = np.array([MODEL_RGB[m] for m in self._path_models])
            self._view.draw_segments(img, np.asarray(self._path_xy), colours, 3)
        if self._plan_xy is not None:
            self._view.draw_polyline(img, self._plan_xy, (255, 230, 0), 2)
        return img

    def close(self) -> None:
        if self._closed:
            return
        self._closed = True
        if self._loop is not None:
            self._loop.loop.world.close()
            self._loop = None
