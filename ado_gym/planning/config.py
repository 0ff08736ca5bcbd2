"""MPPI's parameters and the named presets (torch-free, so the CLI can list them)."""

from __future__ import annotations

import dataclasses


@dataclasses.dataclass(frozen=True)
class MPPIConfig:
    """MPPI parameters.

    Attributes:
        samples: K. horizon: H model steps.
        model_dt: model step, s (must match the models' ``DynamicsConfig.dt``).
        control_hz: planning/actuation rate, Hz (sets the warm-start shift).
        sigma: std of the (throttle, steer) noise.
        temperature: lambda, in units of cost.
        smoothing: AR(1) coefficient of the noise along the horizon, in [0, 1).
        u_min, u_max: control bounds (throttle, steer).
        seed: of the planner's torch generator.
    """

    samples: int = 2000
    horizon: int = 30
    model_dt: float = 0.15
    control_hz: float = 50.0
    sigma: tuple[float, float] = (0.3, 0.5)
    temperature: float = 0.3
    smoothing: float = 0.6
    u_min: tuple[float, float] = (-1.0, -1.0)
    u_max: tuple[float, float] = (1.0, 1.0)
    seed: int = 0

    def __post_init__(self) -> None:
        if not (isinstance(self.samples, int) and self.samples >= 1):
            raise ValueError(f"MPPIConfig.samples (K) must be an int >= 1, got {self.samples!r}")
        if not (isinstance(self.horizon, int) and self.horizon >= 1):
            raise ValueError(f"MPPIConfig.horizon (H) must be an int >= 1, got {self.horizon!r}")
        object.__setattr__(self, "sigma", tuple(float(s) for s in self.sigma))
        object.__setattr__(self, "u_min", tuple(float(s) for s in self.u_min))
        object.__setattr__(self, "u_max", tuple(float(s) for s in self.u_max))
        if len(self.sigma) != 2 or any(not s >= 0 for s in self.sigma):
            raise ValueError(f"MPPIConfig.sigma must be two numbers >= 0, got {self.sigma!r}")
        if not self.temperature > 0:
            raise ValueError(f"MPPIConfig.temperature must be > 0, got {self.temperature!r}")
        if not 0.0 <= self.smoothing < 1.0:
            raise ValueError(f"MPPIConfig.smoothing must be in [0, 1), got {self.smoothing!r}")
        if not (self.model_dt > 0 and self.control_hz > 0):
            raise ValueError("MPPIConfig.model_dt and control_hz must be > 0")
        if (
            len(self.u_min) != 2
            or len(self.u_max) != 2
            or any(lo >= hi for lo, hi in zip(self.u_min, self.u_max, strict=True))
        ):
            raise ValueError(
                f"MPPIConfig bounds need u_min < u_max, got {self.u_min}, {self.u_max}"
            )

    @classmethod
    def paper(cls, **overrides) -> MPPIConfig:
        """The paper's planner: K = 2000, H = 30 (4.5 s), 50 Hz."""
        return cls(**overrides)

    @classmethod
    def fast(cls, **overrides) -> MPPIConfig:
        """Small enough to train selectors on 2 CPU cores: K = 256, H = 20 (3 s), 50 Hz."""
        return cls(**{"samples": 256, "horizon": 20, **overrides})


PRESETS = {"paper": MPPIConfig.paper, "fast": MPPIConfig.fast}
