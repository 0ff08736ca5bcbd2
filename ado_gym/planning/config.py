"""MPPI's parameters and the named presets (torch-free, so the CLI can list them)."""

from __future__ import annotations

import dataclasses
import math

from ado_gym.config import check_device, check_number
from ado_gym.errors import ConfigError

#: Largest sample count K and horizon H: each plan holds K x (H + 1) x 12 floats, so
#: larger values are typos that would exhaust memory (the paper: K = 2000, H = 30).
MAX_SAMPLES = 100_000
MAX_HORIZON = 1000


@dataclasses.dataclass(frozen=True)
class MPPIConfig:
    """MPPI parameters.

    Attributes:
        samples: K. horizon: H model steps.
        model_dt: model step, s (must match the models' ``DynamicsConfig.dt``).
        control_hz: planning/actuation rate, Hz (sets the warm-start shift).
        sigma: std of the (throttle, steer) noise.
        temperature: lambda, in units of cost: the lowest temperature of the softmax.
        ess_target: the effective sample size ``1 / sum(w^2)`` the softmax weights must
            reach, as a share of K; the temperature doubles from ``temperature`` until
            they do (at most 12 times). Without it, one sample far better than the rest
            takes all the weight and the nominal jumps from one sample to another
            between cycles. 0: the fixed ``temperature``.
        smoothing: AR(1) coefficient of the noise along the horizon, in [0, 1).
        u_min, u_max: control bounds (throttle, steer).
        seed: of the planner's torch generator.
        device: the torch device the planner samples, rolls out and costs on (``"cpu"``,
            ``"cuda"``, ``"cuda:N"``; ``config.check_device``). Its generator lives there
            too, and CUDA's random stream is not the CPU's: a seed gives the same plans on
            one device type, not across them.
    """

    samples: int = 2000
    horizon: int = 30
    model_dt: float = 0.15
    control_hz: float = 50.0
    sigma: tuple[float, float] = (0.3, 0.5)
    temperature: float = 0.3
    ess_target: float = 0.01
    smoothing: float = 0.6
    u_min: tuple[float, float] = (-1.0, -1.0)
    u_max: tuple[float, float] = (1.0, 1.0)
    seed: int = 0
    device: str = "cpu"

    def __post_init__(self) -> None:
        check_number("MPPIConfig.samples (K)", self.samples, 1, MAX_SAMPLES, integer=True)
        check_number("MPPIConfig.horizon (H)", self.horizon, 1, MAX_HORIZON, integer=True)
        check_number("MPPIConfig.seed", self.seed, 0, integer=True)
        object.__setattr__(self, "device", check_device("MPPIConfig.device", self.device))
        for name in ("sigma", "u_min", "u_max"):
            value = getattr(self, name)
            if not (isinstance(value, (tuple, list)) and len(value) == 2):
                raise ConfigError(
                    f"MPPIConfig.{name} must be two numbers (throttle, steer), got {value!r}"
                )
            for v in value:
                check_number(f"MPPIConfig.{name}", v, 0.0 if name == "sigma" else -math.inf)
            object.__setattr__(self, name, tuple(float(v) for v in value))
        check_number("MPPIConfig.temperature", self.temperature, 0.0, low_open=True)
        check_number("MPPIConfig.ess_target", self.ess_target, 0.0, 1.0)
        check_number("MPPIConfig.smoothing", self.smoothing, 0.0, 1.0, high_open=True)
        check_number("MPPIConfig.model_dt", self.model_dt, 0.0, low_open=True)
        check_number("MPPIConfig.control_hz", self.control_hz, 0.0, low_open=True)
        if any(lo >= hi for lo, hi in zip(self.u_min, self.u_max, strict=True)):
            raise ConfigError(
                f"MPPIConfig bounds need u_min < u_max, got {self.u_min}, {self.u_max}"
            )

    @classmethod
    def paper(cls, **overrides) -> MPPIConfig:
        """The paper's planner: K = 2000, H = 30 (4.5 s), 50 Hz."""
        return cls(**overrides)

    @classmethod
    def fast(cls, **overrides) -> MPPIConfig:
        """The fast ids' planner: K = 500, H = 30 (4.5 s), 50 Hz. The cheapest budget of
        ``benchmarks/fast_budget.py`` at which M3 still gets through the proving ground
        (5 of 5 tuning seeds; at K = 500, H = 20 and at K = 256, H = 30 it is stranded), so a
        selector trained there meets the same consequences as on the paper's planner."""
        return cls(**{"samples": 500, "horizon": 30, **overrides})

    @classmethod
    def lite(cls, **overrides) -> MPPIConfig:
        """Plumbing only: K = 256, H = 20 (3 s). Too short a horizon for M3 to foresee the
        stall in a bunker, so every model is stranded on the proving ground; for tests and
        smoke runs that exercise the code, not the benchmark."""
        return cls(**{"samples": 256, "horizon": 20, **overrides})


PRESETS = {"paper": MPPIConfig.paper, "fast": MPPIConfig.fast, "lite": MPPIConfig.lite}


#: The joint action's default budgets, (K, H), cheapest K first within each horizon; the
#: last is the paper's planner (K = 2000, H = 30).
DEFAULT_BUDGETS = tuple((k, h) for h in (15, 30) for k in (250, 500, 1000, 2000))
#: Most budgets in one env (each keeps a planner).
MAX_BUDGETS = 64


def check_budgets(budgets) -> tuple[tuple[int, int], ...]:
    """``budgets`` as a tuple of distinct (K, H) int pairs, 1 <= K <= ``MAX_SAMPLES``,
    1 <= H <= ``MAX_HORIZON``; ``"default"`` is ``DEFAULT_BUDGETS``.

    Raises:
        ConfigError: naming the bad entry.
    """
    if budgets == "default":
        return DEFAULT_BUDGETS
    example = 'e.g. [[250, 15], [2000, 30]] or "default"'
    if isinstance(budgets, str) or not isinstance(budgets, (list, tuple)):
        raise ConfigError(f"budgets must be a list of [K, H] pairs, {example}; got {budgets!r}")
    if not 1 <= len(budgets) <= MAX_BUDGETS:
        raise ConfigError(f"budgets: give 1 to {MAX_BUDGETS} [K, H] pairs, got {len(budgets)}")
    out = []
    for b in budgets:
        if isinstance(b, str) or not isinstance(b, (list, tuple)) or len(b) != 2:
            raise ConfigError(f"budgets: each entry is a [K, H] pair, {example}; got {b!r}")
        k = check_number("budgets K (samples)", b[0], 1, MAX_SAMPLES, integer=True)
        h = check_number("budgets H (horizon)", b[1], 1, MAX_HORIZON, integer=True)
        out.append((int(k), int(h)))
    if len(set(out)) != len(out):
        raise ConfigError(f"budgets: each [K, H] pair once, got {out}")
    return tuple(out)
