"""``ADOOffroadEnv``: model selection for MPPI as a Gymnasium environment (spec in the class)."""

from __future__ import annotations

import copy
import os

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from ado_gym.config import CameraConfig, ResidualConfig
from ado_gym.dynamics.library import load_library
from ado_gym.envs.actions import check_action
from ado_gym.envs.config import EnvConfig, max_episode_steps, reset_options, speed_limit
from ado_gym.envs.observation import (
    UNSCORED,
    observation_space,
)
from ado_gym.envs.reports import EnvReports
from ado_gym.envs.snapshot import Snapshots
from ado_gym.errors import AdoGymError, ConfigError
from ado_gym.orchestration.competence import CompetenceMap, prior_path
from ado_gym.orchestration.latency import LatencyModel
from ado_gym.orchestration.loop import OrchestratedLoop
from ado_gym.perception.pipeline import make_perception, perception_clusters
from ado_gym.planning.closed_loop import ClosedLoop
from ado_gym.planning.mppi import PRESETS
from ado_gym.sim.world import World
from ado_gym.terrain.courses import course_spec, make_course
from ado_gym.terrain.render import TopDownView

#: Outcomes that end an episode as ``terminated`` (the MDP's end) and as ``truncated``.
TERMINAL_OUTCOMES = ("success", "rollover", "off_map")
TRUNCATING_OUTCOMES = ("stuck", "timeout")
#: Outcomes charged the ``failure`` reward term.
FAILURES = ("rollover", "off_map", "stuck")


class ADOOffroadEnv(Snapshots, EnvReports, gym.Env):
    """Model selection for MPPI on a simulated off-road crawler.

    ## Description

    A 1/10-scale crawler in PyBullet drives a course of mixed terrain (concrete, grass,
    sand, stone dust, rock, slopes) from its start to its goal along a reference path.
    An MPPI planner steers it at 50 Hz with one model of a library of kinodynamic models:
    M1, a kinematic SE(3) bicycle; M2, the bicycle with a learned residual; M3, a
    map-conditioned network. The agent's action is *which model MPPI uses* for the next
    ``decision_every`` control cycles. Everything else runs inside the env, in
    ``orchestration.OrchestratedLoop``: camera perception, planning, the latency that each
    model's planning time puts on the robot, physics, counterfactual replay of the
    executed controls through every model and the competence map built from it. The
    observation exposes what ADO's score needs, so every selector sees the same
    information as ADO (``policies.ado.ADOSelector`` is a function of the observation).

    ## Action Space

    ``Discrete(n)``: the model index into the library, by default n = 3: 0 = M1, 1 = M2,
    2 = M3 (cheapest first; ``models`` sets another library of n >= 2). A numpy scalar
    or a one-element array is accepted; anything else raises ``AdoGymError`` (a
    ``ValueError``).

    With ``budgets`` (the joint action, e.g. ``ADOOffroadJoint-v0``): ``MultiDiscrete([n,
    B])``, (model index, budget index): MPPI plans with that model at that budget's K
    samples and H steps. A bare model index means that model at the reference budget
    (``reference_budget``: the preset's K and H if they are a budget, else the last
    budget), so model-only selectors run unchanged.

    ## Observation Space

    A ``Dict`` of float32 vectors, for n models and K terrain clusters (K = 5: the
    perception classifier's clusters, or the five classes with privileged perception);
    the layout and ``pack_competence`` / ``unpack_competence`` are in
    ``envs.observation``:

    - ``competence`` (3 n,) in [0, 10]: E (n), V (n), C (n): the competence (EMA of
      the counterfactual error e), its variance, and latency / control period;
    - ``competence_map`` (2 n K,) in [0, 10]: E_k (n x K, row-major), then V_k;
    - ``terrain_now`` (K,) in [0, 1]: P(k | xi) at the robot;
    - ``terrain_ahead`` (K,) in [0, 1]: P(k | xi) along the next N model steps of the plan;
    - ``vehicle`` (8,) in [``VEHICLE_LOW``, ``VEHICLE_HIGH``]: speed (m/s), roll, pitch
      (rad), yaw rate (rad/s), cross-track error (m), heading error (rad), progress
      (fraction of the path), throttle limit;
    - ``active_model`` (n,) in [0, 1]: one-hot of the last action;
    - ``image`` (72, 96, 3) uint8: the front camera, only with ``image_obs=True``;
    - with budgets only: ``budget_cost`` (n B,) in [0, 10], C_ib, model i's nominal
      latency at budget b over the control period (n x B, row-major), and
      ``active_budget`` (B,) in [0, 1], one-hot of the last budget.

    Values beyond the bounds are clipped.

    ## Rewards

    Per step, the sum of named terms, each reported in ``info["reward_terms"]`` and
    weighted by ``RewardConfig`` (defaults in brackets): ``progress`` [+1 per metre of
    arc length gained along the path], ``time`` [-0.1 per simulated second], ``error``
    [-0.5 x the active model's latest counterfactual error e], ``compute`` [-0.05 x its
    latency (at the chosen budget) as a fraction of the 20 ms control period],
    ``failure`` [-10 once on
    rollover, leaving the map or getting stuck] and ``goal`` [+10 once on reaching the
    goal].

    ## Starting State

    The robot rests at the course's start pose, shifted by up to ``start_jitter`` in x, y
    (m) and yaw (rad), drawn from ``np_random`` (5 cm on every registered id). The
    competence map starts from ``competence_prior`` (the shipped ``hazards-train`` on
    ``ADOOffroad-v0``, ``ADOOffroadProcedural-v0`` and ``ADOOffroadJoint-v0``; empty where it
    is None, e.g. the fast ids), learned on at ``eta``, with each model's cost C set from
    its nominal latency. On the ``hazards`` course a course of ``course_split`` is drawn
    from ``np_random`` at every reset (or ``course_seed``'s), on ``procedural`` any seed.
    The reset seed also seeds the planner's noise, so the same seed gives the same episode.

    ## Episode End

    Terminated on ``success`` (within the goal radius), ``rollover`` (roll or pitch
    beyond 1.2 rad) or ``off_map`` (within 5 cm of the map edge). Truncated on ``stuck``
    (less than 0.2 m of progress in ``stuck_seconds``) or ``timeout``: the simulated time
    reaches ``max_seconds``, which is ``max_episode_steps(config)`` env steps
    (``self.max_episode_steps``; the registered ids set no ``TimeLimit`` of their own).
    ``info["outcome"]`` names the reason and ``info["episode_metrics"]`` holds the
    episode's Table I metrics (traversal time, mean error and its variance, inference
    ms per cycle, cross-track error, success, return, decisions).

    ## Arguments

    ``gym.make(id, **kwargs)`` takes the fields of ``envs.config.EnvConfig`` (each documented
    there): ``course``, ``course_split``, ``course_seed``, ``planner`` (``paper``: K = 2000, H =
    30; ``fast``: K = 500, H = 30; ``lite``: K = 256, H = 20), ``models`` (the library:
    registered names or entry points of your own, docs/plugins.md), ``budgets`` (the joint
    action's [K, H] pairs, or ``"default"``), ``decision_every``, ``latency`` (``jetson``,
    ``measured``, ``zero``, ``profile:PATH``), ``speed_limit_gain``, ``perception`` (``camera``
    or ``privileged``), ``eta``, ``inactive_every``, ``window``, ``lam``, ``lookahead``,
    ``max_seconds``, ``stuck_seconds``, ``start_jitter``, ``competence_prior`` (a path, a
    shipped prior's name, or None for zero-shot ADO), ``save_competence``, ``counterfactuals``,
    ``image_obs``, ``device`` (where the planner runs: ``cpu``, the default, or ``cuda``) and
    ``reward`` (a dict of ``RewardConfig`` weights). A registered id fixes
    some of them (``ado_gym.ENV_SPECS``); kwargs override those. Unknown keys and bad values
    raise an error naming the key.
    ``render_mode="rgb_array"`` draws the course top-down with the driven path coloured by
    model and the current plan; ``env.unwrapped.course`` is the episode's course and
    ``env.unwrapped.driven_path`` its path so far (read-only ``(xy, models)``).

    ## Reset Arguments

    ``seed``; ``options={"competence_prior": PATH or NAME}`` starts this episode's competence
    map from a saved one (``CompetenceMap.save``, or ``save_competence=PATH``), as the
    paper's Table II does. ``options={"course_seed": SEED}`` drives that ``hazards`` course
    of ``course_split`` in this episode (overriding the kwarg for one reset).

    ## Snapshots, copies and misuse

    ``snap = env.snapshot()`` holds the whole state between steps (Bullet's, the soil's
    sinkage and ruts, the planner's warm start and noise, perception, the history, the
    competence map, ``np_random``) and the episode's recipe; ``env.restore(snap)``
    re-simulates the recipe and lands on it bit for bit, ``env.restore(snap,
    exact=False)`` restores in milliseconds, deterministically, but not as the saved
    world's continuation (``envs.snapshot``). ``copy.deepcopy(env)`` is a new env with its
    own simulation at the same state; pickling is refused. Misuse (a step before a reset
    or after ``close``, a reset option of the wrong type) raises ``AdoGymError``.

    ## Version History

    - v0 (0.1.0, the first release): consequential terrain. The world has soil
      terramechanics (Bekker sinkage, compaction and bulldozing resistance, slip-driven
      dig-in on sand), rock gardens with boulders of the ground clearance and the wheel's
      size, and sand bunkers; the kinematic penalty is a velocity limit under an ESC speed
      controller with the motor's full torque below it; MPPI costs stalling and lost speed
      from each model's prediction; M2 and M3 are trained on data that covers stranding.
      ``ADOOffroad-v0`` drives the fixed 37 m ``proving_ground``,
      ``ADOOffroadProcedural-v0`` a ``hazards`` course drawn from a frozen seed split
      (``course_split``: train, validation, test); both start ADO from the shipped
      competence prior ``hazards-train`` at ``eta`` = 0.002 (``competence_prior=None``:
      zero-shot). ``ADOOffroadFast-v0`` is the proving ground with the fast planner
      (K = 500, H = 30: the cheapest budget at which M3 still gets through and M1 is
      still stranded), privileged perception and a decision every 10 cycles, for
      training selectors (it has no competence prior: the shipped one is fitted on the
      camera's terrain clusters);
      ``ADOOffroadJoint-v0`` and ``ADOOffroadJointFast-v0`` make the action (model, MPPI
      budget). Every id starts within ``start_jitter`` = 5 cm of the course start.
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": 10}

    def __init__(self, render_mode: str | None = None, **kwargs) -> None:
        if render_mode not in (None, "rgb_array"):
            raise ConfigError(f"render_mode must be None or 'rgb_array', got {render_mode!r}")
        self.config = EnvConfig.from_kwargs(**kwargs)
        self.render_mode = render_mode
        cfg = self.config
        self.library = load_library(models=cfg.models)
        self.model_names = tuple(m.name for m in self.library)
        #: The joint action's (K, H) budgets (None: the action is the model).
        self.budgets = cfg.budgets
        self.latency = LatencyModel.for_library(cfg.latency, self.library, self.budgets)
        self.n = len(self.library)
        self.k = perception_clusters(cfg.perception)
        #: The step limit that ``max_seconds`` sets.
        self.max_episode_steps = max_episode_steps(cfg)
        self._loop: OrchestratedLoop | None = None  # built at the first reset (needs the course)
        self._path_xy: list[np.ndarray] = []  # the driven path (driven_path), from each reset
        self._path_models: list[int] = []
        n_budgets = 0 if self.budgets is None else len(self.budgets)
        #: The budget index a bare model index runs at (None without budgets).
        self.reference_budget = None
        if self.budgets is None:
            self.action_space = spaces.Discrete(self.n)
        else:
            preset = PRESETS[cfg.planner]()
            own = (preset.samples, preset.horizon)
            self.reference_budget = (
                self.budgets.index(own) if own in self.budgets else n_budgets - 1
            )
            self.action_space = spaces.MultiDiscrete([self.n, n_budgets])
        self._budget = self.reference_budget
        cam = CameraConfig()
        self.observation_space = observation_space(
            self.n, self.k, (cam.height, cam.width) if cfg.image_obs else None, n_budgets
        )
        self._prior = None
        if cfg.competence_prior:
            self._prior = CompetenceMap.load(cfg.competence_prior, self.model_names, self.k)
        self._view: TopDownView | None = None
        self._closed = False
        self._kwargs = copy.deepcopy(kwargs)  # what a deep copy is built from
        self._episodes = 0  # resets so far
        # the recipe of this episode (np_random at the reset, options, actions) and whether
        # it reproduces the episode (not after a fast restore): envs/snapshot.py
        self._reset_rng: dict = {}
        self._reset_options: dict = {}
        self._reset_prior: CompetenceMap | None = None
        self._actions: list[tuple[int, int | None]] = []
        self._exact_line = True

    # -- construction ---------------------------------------------------------------------

    def _make_loop(self, course) -> OrchestratedLoop:
        cfg = self.config
        world = World(course)
        planner = PRESETS[cfg.planner](device=cfg.device)
        loop = ClosedLoop(world, self.library, planner, budgets=self.budgets)
        perception = make_perception(cfg.perception, course)
        if perception.k != self.k:
            raise ValueError(f"perception has {perception.k} clusters, the env expects {self.k}")
        return OrchestratedLoop(
            loop,
            perception,
            self.latency,
            ResidualConfig(window=cfg.window, lam=cfg.lam),
            cfg.eta,
            cfg.inactive_every,
            use_camera=cfg.perception == "camera",
            counterfactuals=cfg.counterfactuals,
            lookahead=cfg.lookahead,
        )

    def _course(self, named: int | None = None):
        """The episode's course: ``named`` (a checked reset option), else the config's
        ``course_seed``, else drawn from ``np_random``."""
        name = self.config.course
        # the registry says how the course is drawn (nothing is drawn for a fixed one)
        seed = course_spec(name).draw_seed(self.np_random, self.config.course_split)
        if named is None:
            named = self.config.course_seed
        if named is not None:  # named: the draw above still happens,
            seed = int(named)  # so the rest of the episode's draws agree
        if (
            self._loop is not None
            and self._loop.course.name == name
            and self._loop.course.seed == seed
        ):
            # the same course again (a fixed course, or a redrawn seed): keeping the object
            # keeps the planner's path field, terrain map and the texture, which are
            # functions of the course alone (the simulation itself is rebuilt every reset)
            return self._loop.course
        return make_course(name, seed=seed)

    def _start_pose(self, course) -> tuple[float, float, float] | None:
        """The course's start, jittered by up to ``start_jitter`` (m, m, rad)."""
        j = self.config.start_jitter
        if j <= 0:
            return None
        dx, dy, dyaw = self.np_random.uniform(-j, j, size=3)
        x, y, yaw = course.start
        return (x + float(dx), y + float(dy), yaw + float(dyaw))

    @property
    def course(self):
        """The course of the current episode (None before the first reset)."""
        return None if self._loop is None else self._loop.course

    # -- gymnasium API --------------------------------------------------------------------

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        self._check_open()
        options = reset_options(options, ("competence_prior", "course_seed"))
        if options.get("course_seed") is not None:
            self.config.check_reset_course(options["course_seed"])
        prior = self._prior
        spec = options.get("competence_prior")
        if spec is not None:
            if not isinstance(spec, (str, os.PathLike)) or not os.fspath(spec):
                raise ConfigError(
                    "reset option competence_prior must be a path or a shipped prior's name "
                    f"(a non-empty str), got {spec!r}"
                )
            prior = CompetenceMap.load(prior_path(spec), self.model_names, self.k)
        self._reset_rng = copy.deepcopy(self.np_random.bit_generator.state)
        return self._reset_episode(options, prior)

    def _reset_episode(self, options: dict, prior: CompetenceMap | None):
        """The episode's start from checked ``options`` and the competence map it starts
        from (``prior``, None: empty), drawing from ``np_random`` (an exact restore replays
        it from the state ``np_random`` had at the reset, with the same ``prior``)."""
        self._reset_options = dict(options)
        self._reset_prior = prior
        self._actions = []
        self._exact_line = True
        self._episodes += 1
        course = self._course(options.get("course_seed"))
        if self._loop is None:
            self._loop = self._make_loop(course)
            course = None  # the loop was built on it
        planner_seed = int(self.np_random.integers(2**31))
        pose = self._start_pose(course or self._loop.course)
        self._loop.reset(planner_seed, course=course, prior=prior, pose=pose)
        self._active = 0
        self._budget = self.reference_budget
        self._throttle_max = 1.0
        # -1 marks "not scored yet this episode" (NaN would break equality checks on info)
        self._latest_errors = np.full(self.n, UNSCORED)
        self._path_xy = [self._loop.world.state()[:2].copy()]
        self._path_models: list[int] = []
        self._plan_xy = None
        self._episode = {
            "errors": [],
            "inference_ms": [],
            "cross_track": [],
            "steps": 0,
            "return": 0.0,
        }
        self._last_progress = self._loop.update_track().progress
        self._best_progress, self._best_progress_t = self._last_progress, 0.0
        return self._observation(), self._info({}, [], outcome=None)

    def step(self, action):
        """Simulate one decision, then the reward terms, termination, truncation and info."""
        self._check_open()
        if self._loop is None:
            raise AdoGymError("call reset() before step()")
        return self._step_checked(*self._check_action(action))

    def _step_checked(self, action: int, budget: int | None):
        """``step`` of a checked action: the model index and the budget index (or None)."""
        self._budget = budget
        self._actions.append((action, budget))
        t0 = self._loop.world.time
        infos, outcome = self._simulate(action)
        progress, cross, _ = self._loop.update_track()
        terms = self._reward_terms(action, infos, outcome, progress, self._loop.world.time - t0)
        reward = float(sum(terms.values()))
        self._last_progress = progress
        self._record(action, infos, reward, cross)
        terminated = self._is_terminated(outcome)
        truncated = self._is_truncated(outcome)
        info = self._info(terms, infos, outcome)
        if terminated or truncated:
            info["episode_metrics"] = self.episode_metrics(outcome)
            self._end_episode()
        return self._observation(), reward, terminated, truncated, info

    # -- step hooks -----------------------------------------------------------------------

    def _simulate(self, action: int) -> tuple[list, str | None]:
        """Run ``decision_every`` control cycles with model ``action`` (fewer if the episode
        ends); returns their ``CycleInfo`` and the outcome (None while it goes on)."""
        loop = self._loop
        self._active = action
        self._set_speed_limit(action)
        infos = []
        outcome = None
        for _ in range(self.config.decision_every):
            # replays wait for the flush below: nothing reads the competence map within
            # a decision, and one batch per model is several times cheaper
            infos.append(
                loop.control_cycle(
                    action, defer=True, budget=self._budget, throttle_max=self._throttle_max
                )
            )
            self._path_xy.append(loop.world.state()[:2].copy())
            self._path_models.append(action)
            outcome = self._outcome()
            if outcome is not None:
                break
        loop.flush()
        for info in infos:
            for i, e in info.errors.items():
                self._latest_errors[i] = e
        self._plan_xy = infos[-1].cycle.plan.trajectory[:, :2].numpy()
        if outcome is None and self._episode["steps"] + 1 >= self.max_episode_steps:
            outcome = "timeout"
        return infos, outcome

    def _reward_terms(
        self, action: int, infos: list, outcome: str | None, progress: float, dt: float
    ) -> dict[str, float]:
        """The named reward terms of one step (``RewardConfig``), each signed."""
        compute = float(np.mean([i.latency_s for i in infos])) / self._loop.sim.control_period
        return self.config.reward.terms(
            progress - self._last_progress,
            dt,
            self._latest_errors[action],
            compute,
            failed=outcome in FAILURES,
            reached=outcome == "success",
        )

    def _is_terminated(self, outcome: str | None) -> bool:
        return outcome in TERMINAL_OUTCOMES

    def _is_truncated(self, outcome: str | None) -> bool:
        return outcome in TRUNCATING_OUTCOMES

    def _record(self, action: int, infos: list, reward: float, cross: float) -> None:
        """Add one step to the episode's metrics."""
        ep = self._episode
        ep["cross_track"].append(abs(cross))
        ep["steps"] += 1
        ep["return"] += reward
        if self._latest_errors[action] != UNSCORED:
            ep["errors"].append(float(self._latest_errors[action]))
        ep["inference_ms"] += [1000 * (i.latency_s + i.overhead_s) for i in infos]

    def _end_episode(self) -> None:
        """What happens once an episode ends: the competence map is saved if asked."""
        if self.config.save_competence:
            self._loop.competence.save(self.config.save_competence)

    def _check_action(self, action) -> tuple[int, int | None]:
        """(model index, budget index or None) of a valid action, else ``AdoGymError``."""
        return check_action(action, self.model_names, self.budgets, self.reference_budget)

    def _set_speed_limit(self, model: int) -> None:
        """The throttle cap of this decision's cycles, from ``model``'s nominal latency."""
        period = self._loop.sim.control_period
        self._throttle_max = speed_limit(
            self.config.speed_limit_gain, self.latency.nominal(model, self._budget), period
        )

    def _outcome(self) -> str | None:
        loop = self._loop
        world = loop.world
        state = world.state()
        if loop.reached_goal(state):
            return "success"
        if world.rolled_over(state=state):
            return "rollover"
        if world.out_of_map(margin=0.05, state=state):
            return "off_map"
        progress = loop.update_track().progress
        if progress > self._best_progress + 0.2:
            self._best_progress, self._best_progress_t = progress, world.time
        if world.time - self._best_progress_t > self.config.stuck_seconds:
            return "stuck"
        if world.time >= self.config.max_seconds:
            return "timeout"
        return None

    def competence_map(self) -> CompetenceMap:
        """The live ``CompetenceMap`` (save it with ``.save(path)``)."""
        return self._loop.competence

    def _check_open(self) -> None:
        if self._closed:
            raise AdoGymError("this env is closed; make a new one with gym.make")

    # -- rendering / closing --------------------------------------------------------------

    def render(self):
        if self.render_mode != "rgb_array" or self._loop is None:
            return None
        course = self._loop.course
        if self._view is None or self._view.course is not course:
            self._view = TopDownView(course, px_per_m=40)
        img = self._view.course_image()
        self._view.draw_models(img, np.asarray(self._path_xy), self._path_models, 3)
        if self._plan_xy is not None:
            self._view.draw_polyline(img, self._plan_xy, (255, 230, 0), 2)
        return img

    def close(self) -> None:
        if self._closed:
            return
        self._closed = True
        if self._loop is not None:
            self._loop.world.close()
            self._loop = None
