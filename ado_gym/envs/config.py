"""Configuration of ``ADOOffroadEnv``: JSON-friendly, validated, unknown keys rejected."""

from __future__ import annotations

import dataclasses
import math

from ado_gym.config import (
    MAX_WINDOW,
    SimConfig,
    check_bool,
    check_choice,
    check_non_negative,
    check_number,
    from_dict,
)
from ado_gym.envs.observation import UNSCORED
from ado_gym.errors import ConfigError
from ado_gym.io import check_writable

#: The ``perception`` modes: the camera pipeline or the true labels.
PERCEPTION_MODES = ("camera", "privileged")


@dataclasses.dataclass(frozen=True)
class RewardConfig:
    """Weights of the named reward terms (each term is also reported in ``info``).

    Per env step (one decision):

    - ``progress``: + weight per metre of arc-length progress along the path;
    - ``time``: - weight per simulated second;
    - ``error``: - weight x the active model's latest counterfactual error e;
    - ``compute``: - weight x the active model's latency as a fraction of the control period;
    - ``failure``: - weight once on rollover, leaving the map or getting stuck;
    - ``goal``: + weight once on reaching the goal.
    """

    progress: float = 1.0
    time: float = 0.1
    error: float = 0.5
    compute: float = 0.05
    failure: float = 10.0
    goal: float = 10.0

    def __post_init__(self) -> None:
        check_non_negative(self, "reward.")

    def terms(
        self,
        progress_m: float,
        dt_s: float,
        error: float,
        compute: float,
        failed: bool,
        reached: bool,
    ) -> dict[str, float]:
        """The named reward terms of one step, each signed (the online and the log-replay
        env both call this).

        Args:
            progress_m: arc-length progress along the path during the step, m.
            dt_s: simulated time of the step, s.
            error: the active model's latest counterfactual error e (``UNSCORED``: none
                yet, not charged).
            compute: the active model's mean latency over the step / control period.
            failed: the step ended the episode by a failure (rollover, off the map, stuck).
            reached: the step reached the goal.
        """
        return {
            "progress": self.progress * float(progress_m),
            "time": -self.time * float(dt_s),
            "error": -self.error * (0.0 if error == UNSCORED else float(error)),
            "compute": -self.compute * float(compute),
            "failure": -self.failure if failed else 0.0,
            "goal": self.goal if reached else 0.0,
        }


def reset_options(options, valid: tuple[str, ...]) -> dict:
    """``reset``'s ``options`` as a new dict (None: empty), refusing a non-dict and keys
    not in ``valid``.

    Raises:
        ConfigError: naming the valid keys.
    """
    if options is not None and not isinstance(options, dict):
        raise ConfigError(f"reset options must be a dict, got {options!r}")
    options = dict(options or {})
    unknown = sorted(set(options) - set(valid), key=str)
    if unknown:
        raise ConfigError(f"unknown reset option(s) {unknown}; valid: {', '.join(valid)}")
    return options


def check_course_seed(course: str, split: str, seed) -> None:
    """``seed`` names a course of ``split`` of the frozen-split course ``course`` (the
    ``course_seed`` kwarg and reset option).

    Raises:
        ConfigError: a seed that is not a non-negative int, a course without frozen
            splits, or a seed of another split.
    """
    from ado_gym.terrain.courses import course_spec
    from ado_gym.terrain.hazard_courses import SPLITS

    check_number("course_seed", seed, 0, integer=True)
    seeds = SPLITS[split]
    if course_spec(course).draw != "split":
        raise ConfigError(
            f"course_seed names a course of a frozen split; course {course!r} has "
            "no seeds to choose from (use course='hazards' or drop course_seed)"
        )
    if seed not in seeds:
        raise ConfigError(
            f"course_seed {seed} is not in the {split!r} split "
            f"({seeds.start}..{seeds.stop - 1}); set course_split to its split"
        )


def speed_limit(gain: float, latency_s: float, period_s: float) -> float:
    """The latency-scaled speed limit ``1 / (1 + gain * latency / period)`` (a fraction of
    full throttle) of a model whose planning takes ``latency_s``."""
    return 1.0 / (1.0 + gain * (latency_s / period_s))


#: Most control cycles per decision or between replays (an hour at 50 Hz).
MAX_CYCLES = 180_000


@dataclasses.dataclass(frozen=True)
class EnvConfig:
    """What an ``ADOOffroadEnv`` simulates.

    Attributes:
        course: course name (``ado-gym courses``); ``hazards`` and ``procedural`` are a new
            layout per reset (``terrain.courses.COURSES`` says how each course is drawn).
        planner: MPPI preset, ``paper`` (K=2000, H=30), ``fast`` (K=500, H=30, the fast ids')
            or ``lite`` (K=256, H=20, plumbing only: every model strands on the proving ground).
        models: the library, in action order: model specs, a registered name (``M1``,
            ``M2``, ``M3``) or an entry point of your own (``my_pkg.models:MyModel``,
            docs/plugins.md); at least 2.
        budgets: ``null`` (the action is the model) or the joint action's MPPI budgets, a
            list of [K, H] pairs (``"default"``: K in 250, 500, 1000, 2000 x H in 15, 30);
            the planner's other parameters stay the preset's.
        decision_every: control cycles (50 Hz) per env step.
        latency: ``jetson`` (the paper's per-model figures), ``measured``, ``zero`` or
            ``profile:PATH`` (from ``ado-gym profile``).
        speed_limit_gain: c in ``v_max_fraction = 1 / (1 + c * latency / period)``: the
            paper's kinematic penalty, a velocity limit that shrinks as the model's latency
            grows (the planner's throttle, a speed command to the crawler's ESC, is capped
            at it; below it the motors keep their full torque); 0 disables it.
        perception: ``camera`` (RGB pipeline) or ``privileged`` (true labels).
        eta: competence learning rate. inactive_every: cycles between replays of an
            inactive model. window, lam: residual error window (model steps) and discount.
        max_seconds: simulated time limit of an episode, s; also the env's step limit,
            ``ceil(max_seconds / (decision_every x control period))`` steps.
        stuck_seconds: truncate when progress stays below 0.2 m for this long, s.
        competence_prior: a saved competence map to start every episode from: a path, or
            the name of one the package ships (``hazards-train``: fitted by ``ado-gym
            fit-prior`` to 24 fixed-model episodes on training-split hazard courses; see
            docs/ado.md).
        save_competence: path to write the competence map to at the end of each episode.
        image_obs: add the front camera image (H, W, 3) uint8 as observation ``image``.
        course_split: for ``hazards`` courses, the frozen seed split the course seed of each
            reset is drawn from (``train``, ``validation`` or ``test``; see
            ``terrain.hazard_courses``). Other courses ignore it.
        course_seed: for ``hazards`` courses, drive this course of ``course_split`` at every
            reset instead of drawing one (it must lie in that split: a test course cannot
            be named under the training split); None draws. Other courses refuse it.
        lookahead: model steps of the plan whose terrain forms P(k | xi_future), the
            terrain ahead that proactive scores read (None: the residual window N; at most
            the planner's horizon).
        start_jitter: the start pose is shifted by up to this much in x and y (m) and in
            yaw (rad), drawn from the env's generator (0: the course's start exactly).
        counterfactuals: replay every model on every window, not only the scheduled ones,
            and report them per control cycle in ``info["cycle_errors"]`` (what a dataset
            for the log-replay env needs; the episode is the same, the replays cost more
            wall time).
        device: the torch device the planner runs on, ``cpu`` or ``cuda`` (``cuda:N``), refused
            here if this process cannot use it. MPPI's sampling, rollouts and cost run there;
            the physics, the camera, perception and the counterfactual replays stay on the
            CPU. CUDA's random stream differs from the CPU's: a seed gives the same episode
            on one device type (docs/planner.md).
        reward: reward weights (``RewardConfig`` fields as a dict).
    """

    course: str = "testbed"
    planner: str = "paper"
    models: tuple = ("M1", "M2", "M3")
    budgets: tuple | None = None
    decision_every: int = 5
    latency: str = "jetson"
    speed_limit_gain: float = 0.8
    perception: str = "camera"
    eta: float = 0.05
    inactive_every: int = 5
    window: int = 10
    lam: float = 0.9
    max_seconds: float = 120.0
    stuck_seconds: float = 10.0
    competence_prior: str | None = None
    save_competence: str | None = None
    image_obs: bool = False
    course_split: str = "train"
    course_seed: int | None = None
    start_jitter: float = 0.0
    counterfactuals: bool = False
    lookahead: int | None = None
    device: str = "cpu"
    reward: RewardConfig = dataclasses.field(default_factory=RewardConfig)

    def __post_init__(self) -> None:
        """Checks every key before anything is built (errors are ``ConfigError``s naming it)."""
        from ado_gym.config import check_device
        from ado_gym.dynamics.library import check_model_specs
        from ado_gym.orchestration.competence import prior_path
        from ado_gym.orchestration.latency import check_latency_spec
        from ado_gym.planning.config import PRESETS, check_budgets
        from ado_gym.terrain.courses import course_spec

        try:
            course_spec(self.course)
        except ConfigError as exc:
            raise ConfigError(f"course: {exc}") from None
        if not isinstance(self.planner, str) or self.planner not in PRESETS:
            raise ConfigError(
                f"planner: unknown preset {self.planner!r}; valid: {', '.join(PRESETS)}"
            )
        object.__setattr__(self, "models", check_model_specs(self.models))
        if self.budgets is not None:
            object.__setattr__(self, "budgets", check_budgets(self.budgets))
        check_choice("perception", self.perception, PERCEPTION_MODES)
        object.__setattr__(self, "device", check_device("device", self.device))
        check_latency_spec(self.latency)
        check_number("decision_every", self.decision_every, 1, MAX_CYCLES, integer=True)
        check_number("inactive_every", self.inactive_every, 1, MAX_CYCLES, integer=True)
        check_number("window", self.window, 1, MAX_WINDOW, integer=True)
        check_number("lam", self.lam, 0.0, 1.0, low_open=True)
        check_number("eta", self.eta, 0.0, 1.0, low_open=True)
        check_number("speed_limit_gain", self.speed_limit_gain, 0.0)
        check_number("max_seconds", self.max_seconds, 0.0, low_open=True)
        check_number("stuck_seconds", self.stuck_seconds, 0.0, low_open=True)
        check_bool("image_obs", self.image_obs)
        check_choice("course_split", self.course_split, ("train", "validation", "test"))
        if self.course_seed is not None:
            check_course_seed(self.course, self.course_split, self.course_seed)
        check_number("start_jitter", self.start_jitter, 0.0, 0.5)
        check_bool("counterfactuals", self.counterfactuals)
        if self.lookahead is not None:
            check_number(
                "lookahead", self.lookahead, 1, PRESETS[self.planner]().horizon, integer=True
            )
        for key in ("competence_prior", "save_competence"):
            value = getattr(self, key)
            if value is not None and not (isinstance(value, str) and value):
                raise ConfigError(f"{key} must be a file path or null, got {value!r}")
        if self.competence_prior is not None:
            object.__setattr__(self, "competence_prior", prior_path(self.competence_prior))
        if self.save_competence is not None:
            check_writable(self.save_competence, "save_competence")
        if isinstance(self.reward, dict):  # RewardConfig names a bad value as reward.KEY
            try:
                object.__setattr__(self, "reward", from_dict(RewardConfig, self.reward))
            except ConfigError as exc:
                if str(exc).startswith("reward."):
                    raise
                raise ConfigError(f"reward: {exc}") from exc
        elif not isinstance(self.reward, RewardConfig):
            raise ConfigError(
                f"reward must be an object of weights (keys: "
                f"{', '.join(f.name for f in dataclasses.fields(RewardConfig))}), "
                f"got {self.reward!r}"
            )

    def check_reset_course(self, seed) -> None:
        """A ``course_seed`` reset option names a course of this config's ``course_split``
        (``check_course_seed``)."""
        check_course_seed(self.course, self.course_split, seed)

    @classmethod
    def from_kwargs(cls, **kwargs) -> EnvConfig:
        """From ``gym.make`` keyword arguments; unknown keys name themselves."""
        return from_dict(cls, kwargs)


def max_episode_steps(config: EnvConfig, sim: SimConfig | None = None) -> int:
    """Env steps in ``config.max_seconds``: ceil(max_seconds / (decision_every x period))."""
    period = (sim or SimConfig()).control_period
    return max(1, math.ceil(round(config.max_seconds / (config.decision_every * period), 9)))
