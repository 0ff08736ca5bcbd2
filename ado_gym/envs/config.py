"""Configuration of ``ADOOffroadEnv``: JSON-friendly, validated, unknown keys rejected."""

from __future__ import annotations

import dataclasses

from ado_gym.config import check_non_negative, from_dict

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


@dataclasses.dataclass(frozen=True)
class EnvConfig:
    """What an ``ADOOffroadEnv`` simulates.

    Attributes:
        course: course name (``ado-gym courses``); ``procedural`` draws a new one per reset.
        planner: MPPI preset, ``paper`` (K=2000, H=30) or ``fast``.
        decision_every: control cycles (50 Hz) per env step.
        latency: ``jetson`` (the paper's per-model figures), ``measured``, ``zero`` or
            ``profile:PATH`` (from ``ado-gym profile``).
        speed_limit_gain: c in ``throttle_max = 1 / (1 + c * latency / period)``: the
            paper's latency-scaled speed limit; 0 disables it.
        perception: ``camera`` (RGB pipeline) or ``privileged`` (true labels).
        eta: competence learning rate. inactive_every: cycles between replays of an
            inactive model. window, lam: residual error window (model steps) and discount.
        max_seconds: simulated time limit of an episode, s; also the env's step limit,
            ``ceil(max_seconds / (decision_every x control period))`` steps.
        stuck_seconds: truncate when progress stays below 0.2 m for this long, s.
        competence_prior: path of a saved competence map to start every episode from.
        save_competence: path to write the competence map to at the end of each episode.
        image_obs: add the front camera image (H, W, 3) uint8 as observation ``image``.
        reward: reward weights (``RewardConfig`` fields as a dict).
    """

    course: str = "testbed"
    planner: str = "paper"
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
    reward: RewardConfig = dataclasses.field(default_factory=RewardConfig)

    def __post_init__(self) -> None:
        from ado_gym.planning.config import PRESETS
        from ado_gym.terrain.courses import COURSE_NAMES

        if self.course not in COURSE_NAMES:
            raise ValueError(
                f"course: unknown course {self.course!r}; valid courses: {', '.join(COURSE_NAMES)}"
            )
        if self.planner not in PRESETS:
            raise ValueError(
                f"planner: unknown preset {self.planner!r}; valid: {', '.join(PRESETS)}"
            )
        if self.perception not in PERCEPTION_MODES:
            raise ValueError(
                f"perception: must be 'camera' or 'privileged', got {self.perception!r}"
            )
        if not (isinstance(self.decision_every, int) and self.decision_every >= 1):
            raise ValueError(f"decision_every: must be an int >= 1, got {self.decision_every!r}")
        if not (self.max_seconds > 0 and self.stuck_seconds > 0):
            raise ValueError("max_seconds and stuck_seconds must be > 0")
        if self.speed_limit_gain < 0:
            raise ValueError(f"speed_limit_gain: must be >= 0, got {self.speed_limit_gain!r}")
        if isinstance(self.reward, dict):
            try:
                object.__setattr__(self, "reward", from_dict(RewardConfig, self.reward))
            except ValueError as exc:
                raise ValueError(f"reward: {exc}") from exc

    @classmethod
    def from_kwargs(cls, **kwargs) -> EnvConfig:
        """From ``gym.make`` keyword arguments; unknown keys name themselves."""
        return from_dict(cls, kwargs)
