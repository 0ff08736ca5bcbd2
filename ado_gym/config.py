"""Frozen configuration dataclasses shared by the package.

Every config is a frozen dataclass built from keyword arguments that stay
JSON-friendly (numbers, strings, tuples of numbers), so they can travel through
``gym.make`` kwargs and be written next to results. ``from_dict`` rejects
unknown keys with an error that names the key and lists the valid ones.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from typing import Any, TypeVar

T = TypeVar("T")


def from_dict(cls: type[T], values: Mapping[str, Any] | None) -> T:
    """Build the dataclass ``cls`` from a mapping, rejecting unknown keys.

    Raises:
        ValueError: a key is not a field of ``cls``; the message lists the fields.
    """
    values = dict(values or {})
    names = [f.name for f in dataclasses.fields(cls)]
    unknown = sorted(set(values) - set(names))
    if unknown:
        raise ValueError(
            f"unknown {cls.__name__} key(s) {unknown}; valid keys are: {', '.join(names)}"
        )
    return cls(**values)


def check_non_negative(owner: object, prefix: str = "", names: tuple[str, ...] = ()) -> None:
    """Fields of the dataclass ``owner`` must be numbers >= 0 (weights, costs, lags).

    Args:
        names: the fields to check; empty: all of them.

    Raises:
        ValueError: naming the field as ``prefix + name``.
    """
    for name in names or [f.name for f in dataclasses.fields(owner)]:
        v = getattr(owner, name)
        if not (isinstance(v, (int, float)) and v >= 0):
            raise ValueError(f"{prefix}{name} must be a number >= 0, got {v!r}")


def _check_positive(owner: object, *names: str) -> None:
    for name in names:
        value = getattr(owner, name)
        if not value > 0:
            raise ValueError(f"{type(owner).__name__}.{name} must be > 0, got {value!r}")


@dataclasses.dataclass(frozen=True)
class TerrainConfig:
    """Size of a course grid.

    Attributes:
        size_m: side length of the square course, metres.
        resolution_m: grid spacing, metres per cell. ``size_m / resolution_m``
            must be a whole number; the grid has that many cells plus one samples
            per side (heights live on the samples).
    """

    size_m: float = 8.0
    resolution_m: float = 0.05

    def __post_init__(self) -> None:
        _check_positive(self, "size_m", "resolution_m")
        cells = self.size_m / self.resolution_m
        if abs(cells - round(cells)) > 1e-6 or round(cells) < 16:
            raise ValueError(
                f"TerrainConfig: size_m / resolution_m must be a whole number >= 16 "
                f"(got {self.size_m} / {self.resolution_m} = {cells:g}); valid examples: "
                "size_m=8.0 with resolution_m in (0.025, 0.05, 0.1, 0.2)"
            )

    @property
    def n_samples(self) -> int:
        """Samples per side of the height grid."""
        return int(round(self.size_m / self.resolution_m)) + 1


@dataclasses.dataclass(frozen=True)
class SimConfig:
    """Physics and control timing.

    Attributes:
        physics_hz: Bullet step rate, Hz.
        control_hz: rate at which ``World.apply`` commands arrive, Hz. Need not
            divide ``physics_hz``: the world keeps a time accumulator.
        gravity: m/s^2, along -z.
        solver_iterations: Bullet constraint solver iterations per step.
    """

    physics_hz: float = 240.0
    control_hz: float = 50.0
    gravity: float = 9.81
    solver_iterations: int = 50

    def __post_init__(self) -> None:
        _check_positive(self, "physics_hz", "control_hz", "gravity", "solver_iterations")
        if self.control_hz > self.physics_hz:
            raise ValueError(
                f"SimConfig: control_hz ({self.control_hz}) must not exceed "
                f"physics_hz ({self.physics_hz})"
            )

    @property
    def physics_dt(self) -> float:
        return 1.0 / self.physics_hz

    @property
    def control_period(self) -> float:
        return 1.0 / self.control_hz


@dataclasses.dataclass(frozen=True)
class VehicleConfig:
    """Drive-train and suspension of the 1/10-scale crawler.

    The wheel motors are modelled as DC motors behind a gearbox: the torque at
    the wheel is ``stall_torque * (throttle - omega / free_speed)``, clipped to
    +-``stall_torque``. Load (slopes, sand drag) therefore shows up as speed
    loss, as on the real robot, instead of being absorbed by an ideal velocity
    controller.

    Attributes:
        stall_torque: per wheel, N m.
        free_speed: no-load wheel speed at full throttle, rad/s.
        max_steer: front-wheel steering angle at steer = 1, rad.
        steer_force: steering servo force limit, N m.
        spring_k: suspension spring rate per corner, N/m.
        spring_c: suspension damping per corner, N s/m.
        spring_preload: suspension force at zero compression, N.
    """

    stall_torque: float = 0.6
    free_speed: float = 30.0
    max_steer: float = 0.5
    steer_force: float = 5.0
    spring_k: float = 400.0
    spring_c: float = 12.0
    spring_preload: float = 3.0

    def __post_init__(self) -> None:
        _check_positive(self, "stall_torque", "free_speed", "max_steer", "steer_force")
        _check_positive(self, "spring_k", "spring_c")


@dataclasses.dataclass(frozen=True)
class CameraConfig:
    """Front RGB-D camera.

    Attributes:
        width, height: image size, pixels.
        fov_deg: vertical field of view, degrees.
        near, far: clipping planes, metres (depth is metric within them).
        mount_xyz: camera position in the chassis frame (x forward, z up), m.
        pitch_down_deg: tilt below the chassis x axis, degrees.
        hz: capture rate used by the env's perception, Hz.
    """

    width: int = 96
    height: int = 72
    fov_deg: float = 60.0
    near: float = 0.05
    far: float = 6.0
    mount_xyz: tuple[float, float, float] = (0.18, 0.0, 0.12)
    pitch_down_deg: float = 25.0
    hz: float = 10.0

    def __post_init__(self) -> None:
        _check_positive(self, "width", "height", "fov_deg", "near", "far", "hz")
        if self.far <= self.near:
            raise ValueError(f"CameraConfig: far ({self.far}) must exceed near ({self.near})")
        object.__setattr__(self, "mount_xyz", tuple(float(v) for v in self.mount_xyz))


@dataclasses.dataclass(frozen=True)
class DynamicsConfig:
    """Shared constants of the kinodynamic model library.

    Attributes:
        dt: model step, s (the paper: 30 steps = 4.5 s, so 0.15 s).
        v_max: forward speed at throttle 1 on firm flat ground, m/s (the
            crawler's measured top speed on concrete, ``ado-gym terrain-physics``).
        wheelbase: m. track: m. max_steer: bicycle steering angle at steer 1, rad.
        ride_height: chassis origin above the contact plane, m.
        speed_lag: time constant of the speed's first-order response to throttle, s
            (0: the speed follows the command at once).
        steer_lag: time constant of the path curvature's first-order response to
            steer, s (0: at once). Both lags are the crawler's step responses on
            concrete, measured by ``ado-gym terrain-physics`` (0.157 s and 0.038 s).
    """

    dt: float = 0.15
    v_max: float = 1.74
    wheelbase: float = 0.32
    track: float = 0.25
    max_steer: float = 0.5
    ride_height: float = 0.092
    speed_lag: float = 0.16
    steer_lag: float = 0.04

    def __post_init__(self) -> None:
        _check_positive(self, "dt", "v_max", "wheelbase", "track", "max_steer", "ride_height")
        check_non_negative(self, "DynamicsConfig.", ("speed_lag", "steer_lag"))


@dataclasses.dataclass(frozen=True)
class ResidualConfig:
    """Counterfactual residual error of the paper (``orchestration.residual``).

    Attributes:
        window: N, model steps per evaluation window.
        lam: discount lambda in (0, 1].
    """

    window: int = 10
    lam: float = 0.9

    def __post_init__(self) -> None:
        if not (isinstance(self.window, int) and self.window >= 1):
            raise ValueError(f"ResidualConfig.window must be an int >= 1, got {self.window!r}")
        if not 0.0 < self.lam <= 1.0:
            raise ValueError(f"ResidualConfig.lam must be in (0, 1], got {self.lam!r}")
