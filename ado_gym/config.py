"""Frozen configuration dataclasses shared by the package.

Every config is a frozen dataclass built from keyword arguments that stay
JSON-friendly (numbers, strings, tuples of numbers), so they can travel through
``gym.make`` kwargs and be written next to results. ``from_dict`` rejects
unknown keys with an error that names the key and lists the valid ones.
"""

from __future__ import annotations

import dataclasses
import math
import numbers
from collections.abc import Mapping
from typing import Any, TypeVar

from ado_gym.errors import AdoGymError, ConfigError

T = TypeVar("T")


def from_dict(cls: type[T], values: Mapping[str, Any] | None) -> T:
    """Build the dataclass ``cls`` from a mapping, rejecting unknown keys.

    Raises:
        ConfigError: ``values`` is not a mapping, or a key is not a field of ``cls``;
            the message lists the fields.
    """
    if values is not None and not isinstance(values, Mapping):
        raise ConfigError(
            f"{cls.__name__} settings must be an object of key: value, got {values!r}"
        )
    values = dict(values or {})
    names = [f.name for f in dataclasses.fields(cls)]
    unknown = sorted(set(values) - set(names), key=str)
    if unknown:
        raise ConfigError(
            f"unknown {cls.__name__} key(s) {unknown}; valid keys are: {', '.join(names)}"
        )
    return cls(**values)


def check_number(
    name: str,
    value: Any,
    low: float = -math.inf,
    high: float = math.inf,
    *,
    low_open: bool = False,
    high_open: bool = False,
    integer: bool = False,
    error: type[AdoGymError] = ConfigError,
    where: str = "",
    fix: str = "",
) -> float | int:
    """``value`` (a Python ``int`` with ``integer``, else a ``float``) if it is a finite
    number in the range, else an ``error`` naming it: the package's one range check, for
    options, spec parameters and numbers read from files alike.

    Booleans are not numbers here (``True`` would pass as 1), nor are strings ("10");
    numpy scalars are.

    Args:
        name: the key, as the user spells it (``"max_seconds"``, ``"reward.time"``,
            ``"--reps"``, ``"ucb1 parameter c"``, ``"header n_clusters"``).
        low, high: the range; each end included unless ``low_open`` / ``high_open``.
        integer: require an integral number (``1.5`` and ``2.0`` are refused).
        error: the ``AdoGymError`` subclass raised (``ArtifactError`` for a number read
            from a file).
        where: put before the message, e.g. ``"competence map m.npz: "``.
        fix: put after it, e.g. ``"rebuild it with ..."``.
    """
    if integer:
        ok = isinstance(value, numbers.Integral) and not isinstance(value, bool)
    else:
        ok = (
            isinstance(value, numbers.Real) and not isinstance(value, bool) and math.isfinite(value)
        )
    if ok:
        ok = (value > low if low_open else value >= low) and (
            value < high if high_open else value <= high
        )
    if not ok:
        kind = "an int" if integer else "a finite number"

        def fmt(v):
            return str(int(v)) if integer else f"{v:g}"

        rng = []
        if low > -math.inf:
            rng.append(f"{'>' if low_open else '>='} {fmt(low)}")
        if high < math.inf:
            rng.append(f"{'<' if high_open else '<='} {fmt(high)}")
        shown = repr(value) if len(repr(value)) <= 40 else repr(value)[:40] + "..."
        raise error(
            f"{where}{name} must be {kind}{' ' if rng else ''}{' and '.join(rng)}, got {shown}"
            + (f"; {fix}" if fix else "")
        )
    return int(value) if integer else float(value)


def number_option(
    low: float = -math.inf,
    high: float = math.inf,
    *,
    integer: bool = False,
    low_open: bool = False,
    high_open: bool = False,
):
    """An argparse ``type=``: the option's text as a number checked by ``check_number``
    (the CLI's counts and sizes; argparse names the option in its message)."""
    import argparse

    def parse(text: str):
        try:
            value = int(text) if integer else float(text)
        except ValueError:
            kind = "an integer" if integer else "a number"
            raise argparse.ArgumentTypeError(f"{text!r} is not {kind}") from None
        try:
            return check_number(
                "the value",
                value,
                low,
                high,
                low_open=low_open,
                high_open=high_open,
                integer=integer,
            )
        except ConfigError as exc:
            raise argparse.ArgumentTypeError(str(exc)) from None

    parse.__name__ = "int" if integer else "float"  # argparse names the type in its messages
    return parse


def check_choice(name: str, value: Any, choices) -> str:
    """``value`` if it is one of the strings ``choices``, else a ``ConfigError``."""
    if not isinstance(value, str) or value not in choices:
        raise ConfigError(f"{name}: must be one of {', '.join(choices)}, got {value!r}")
    return value


def check_bool(name: str, value: Any) -> bool:
    """``value`` if it is ``True`` or ``False`` (not 0, 1 or "no"), else a ``ConfigError``."""
    if not isinstance(value, bool):
        raise ConfigError(f"{name} must be true or false, got {value!r}")
    return value


#: The torch device types the planner runs on (``check_device``).
DEVICE_TYPES = ("cpu", "cuda")


def check_device(name: str, value: Any) -> str:
    """``value`` as a canonical torch device name (``"cpu"``, ``"cuda"``, ``"cuda:1"``) if
    this process can run the planner there, else a ``ConfigError`` naming ``name`` and what
    to do.

    ``"cpu"`` is accepted without importing torch. A CUDA device needs a CUDA build of
    torch that sees a GPU of that index; other device types (``mps``, ``xpu``, ...) are
    refused: the planner is checked on the CPU and on CUDA only.
    """
    if not isinstance(value, str) or not value.strip():
        raise ConfigError(f"{name} must be a torch device name like 'cpu' or 'cuda', got {value!r}")
    if value == "cpu":
        return value
    import torch  # only for a device other than the CPU

    try:
        device = torch.device(value)
    except RuntimeError:
        raise ConfigError(
            f"{name}: {value!r} is not a torch device name; use 'cpu', 'cuda' or 'cuda:N'"
        ) from None
    if device.type not in DEVICE_TYPES:
        raise ConfigError(
            f"{name}: {value!r} is not supported; the planner runs on 'cpu' or 'cuda' ('cuda:N')"
        )
    if device.type == "cpu":
        return "cpu"
    if not torch.cuda.is_available():
        raise ConfigError(
            f"{name}: {value!r} needs a CUDA GPU, and this torch ({torch.__version__}) sees "
            "none; install a CUDA build of torch on a machine with an NVIDIA GPU "
            "(docs/planner.md, a GPU run) or use device='cpu'"
        )
    count = torch.cuda.device_count()
    if device.index is not None and device.index >= count:
        raise ConfigError(
            f"{name}: {value!r} names a GPU this machine lacks (it has {count}: "
            f"cuda:0 to cuda:{count - 1})"
        )
    return str(device)


def check_non_negative(owner: object, prefix: str = "", names: tuple[str, ...] = ()) -> None:
    """Fields of the dataclass ``owner`` must be finite numbers >= 0 (weights, costs, lags).

    Args:
        names: the fields to check; empty: all of them.

    Raises:
        ConfigError: naming the field as ``prefix + name``.
    """
    for name in names or [f.name for f in dataclasses.fields(owner)]:
        check_number(f"{prefix}{name}", getattr(owner, name), 0.0)


def _check_positive(owner: object, *names: str) -> None:
    for name in names:
        check_number(f"{type(owner).__name__}.{name}", getattr(owner, name), 0.0, low_open=True)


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
        if abs(cells - round(cells)) > 1e-6 or not 16 <= round(cells) <= 4096:
            raise ConfigError(
                f"TerrainConfig: size_m / resolution_m must be a whole number in 16..4096 "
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
        _check_positive(self, "physics_hz", "control_hz", "gravity")
        check_number("SimConfig.solver_iterations", self.solver_iterations, 1, integer=True)
        if self.control_hz > self.physics_hz:
            raise ConfigError(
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
    the wheel is ``stall_torque * (V - omega / free_speed)``, clipped to
    +-``stall_torque``, where the ESC sets the voltage fraction
    ``V = clip(throttle + esc_gain * (throttle - omega / free_speed), -1, 1)``: the
    throttle commands a speed, and below it the motor gets its full voltage. Load
    (slopes, sand) shows up as speed loss once the voltage saturates, as on the real
    robot, and a speed limit (a capped throttle) does not cap the torque at low speed.

    Attributes:
        stall_torque: per wheel, N m.
        free_speed: no-load wheel speed at full throttle, rad/s.
        max_steer: front-wheel steering angle at steer = 1, rad.
        steer_force: steering servo force limit, N m.
        spring_k: suspension spring rate per corner, N/m.
        spring_c: suspension damping per corner, N s/m.
        spring_preload: suspension force at zero compression, N.
        esc_gain: proportional gain of the ESC's speed loop (0: the throttle is the
            voltage, a plain DC motor).
    """

    stall_torque: float = 0.6
    free_speed: float = 30.0
    max_steer: float = 0.5
    steer_force: float = 5.0
    spring_k: float = 400.0
    spring_c: float = 12.0
    spring_preload: float = 3.0
    esc_gain: float = 4.0

    def __post_init__(self) -> None:
        _check_positive(self, "stall_torque", "free_speed", "max_steer", "steer_force")
        _check_positive(self, "spring_k", "spring_c")
        check_non_negative(self, "VehicleConfig.", ("esc_gain",))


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
        for name in ("width", "height"):
            check_number(f"CameraConfig.{name}", getattr(self, name), 1, 4096, integer=True)
        _check_positive(self, "fov_deg", "near", "far", "hz")
        check_number("CameraConfig.pitch_down_deg", self.pitch_down_deg)
        if self.far <= self.near:
            raise ConfigError(f"CameraConfig: far ({self.far}) must exceed near ({self.near})")
        if not (isinstance(self.mount_xyz, (tuple, list)) and len(self.mount_xyz) == 3):
            raise ConfigError(f"CameraConfig.mount_xyz must be 3 numbers, got {self.mount_xyz!r}")
        for v in self.mount_xyz:
            check_number("CameraConfig.mount_xyz", v)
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


#: Longest residual window, model steps (150 s at 0.15 s; the paper uses 10): the replay
#: history is sized from it.
MAX_WINDOW = 1000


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
        check_number("ResidualConfig.window", self.window, 1, MAX_WINDOW, integer=True)
        check_number("ResidualConfig.lam", self.lam, 0.0, 1.0, low_open=True)
