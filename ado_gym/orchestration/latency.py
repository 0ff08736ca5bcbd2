"""Compute cost that acts on the robot: a latency per planning call.

Profiles give each model a fixed planning latency, so runs stay deterministic:

- ``jetson``: the paper's measured inference times on a Jetson Orin NX,
  M1 2.70 ms, M2 12.5 ms, M3 17.4 ms (Table I);
- ``profile:PATH``: a JSON written by ``ado-gym profile`` (median planning time
  per model measured on this machine);
- ``measured``: the wall-clock time the planning call actually took (not
  deterministic; for real-time studies).

ADO's overheads (a camera frame through perception, the replay of one model
on one window) are charged the same way: from the profile's measured medians
(the shipped ``profile.json``, written by ``ado-gym profile`` on a 2-core
CPU, for ``jetson`` too, since the paper gives no per-component figures), or
the wall clock with ``measured``. They count in the reported inference time
per cycle, as in the paper's Table I, but do not delay actuation: on the robot
they run beside the planner.
"""

from __future__ import annotations

import os

from ado_gym.artifacts import check_number, read_json
from ado_gym.errors import ArtifactError, ConfigError

JETSON_MS = {"M1": 2.70, "M2": 12.5, "M3": 17.4}
#: Measured on this project's reference machine by ``ado-gym profile``.
DEFAULT_PROFILE = os.path.join(os.path.dirname(__file__), "profile.json")


#: Told to the user whenever a profile cannot be used.
HOW_TO_REBUILD = "rewrite it with `ado-gym profile --out PATH`"
#: A latency above this (ms) is not a planning time but a corrupt profile.
MAX_MS = 60_000.0


def _ms_table(value, name: str, path: str, model_names) -> dict[str, float]:
    """``{model: ms}`` for every model of the library: finite numbers in [0, ``MAX_MS``]."""
    if not isinstance(value, dict):
        raise ArtifactError(
            f"latency profile {path}: {name} must be an object of "
            f"milliseconds per model; {HOW_TO_REBUILD}"
        )
    missing = [m for m in model_names if m not in value]
    if missing:
        raise ArtifactError(
            f"latency profile {path}: {name} has no entry for {missing}; {HOW_TO_REBUILD}"
        )
    return {
        m: check_number(
            value[m], f"{name}.{m}", path, "latency profile", HOW_TO_REBUILD, 0.0, MAX_MS
        )
        for m in model_names
    }


def _read_profile(path: str, model_names) -> dict:
    """The profile's ``median_ms`` and ``overhead_ms`` for ``model_names``, validated.

    Raises:
        ArtifactError: missing or unreadable file, not an object, a section or model
            missing, or a latency that is not a finite number in [0, ``MAX_MS``] ms.
    """
    data = read_json(path, "latency profile", HOW_TO_REBUILD)
    if not isinstance(data, dict) or not isinstance(data.get("overhead_ms"), dict):
        raise ArtifactError(
            f"latency profile {path} must be a JSON object with median_ms and "
            f"overhead_ms; {HOW_TO_REBUILD}"
        )
    over = data["overhead_ms"]
    return {
        "median_ms": _ms_table(data.get("median_ms"), "median_ms", path, model_names),
        "overhead_ms": {
            "perception_frame": check_number(
                over.get("perception_frame"),
                "overhead_ms.perception_frame",
                path,
                "latency profile",
                HOW_TO_REBUILD,
                0.0,
                MAX_MS,
            ),
            "replay": _ms_table(over.get("replay"), "overhead_ms.replay", path, model_names),
        },
    }


def check_latency_spec(spec) -> str:
    """``spec`` if it names a latency model (the file of ``profile:PATH`` is read later).

    Raises:
        ConfigError: not a string, or not one of jetson, measured, zero, profile:PATH.
    """
    if not isinstance(spec, str) or not (
        spec in ("jetson", "measured", "zero")
        or (spec.startswith("profile:") and len(spec) > len("profile:"))
    ):
        raise ConfigError(
            f"latency: unknown latency model {spec!r}; valid: jetson, measured, zero, profile:PATH"
        )
    return spec


class LatencyModel:
    """Planning latency per model.

    Args:
        spec: ``"jetson"``, ``"measured"``, ``"zero"`` or ``"profile:PATH"``.
        model_names: the library's model names, in action order.
    """

    def __init__(self, spec: str, model_names) -> None:
        check_latency_spec(spec)
        self.spec = spec
        self.model_names = tuple(model_names)
        profile_path = DEFAULT_PROFILE
        if spec == "jetson":
            table = JETSON_MS
        elif spec in ("measured", "zero"):
            table = None
        else:
            profile_path = spec.split(":", 1)[1]
            table = _read_profile(profile_path, self.model_names)["median_ms"]
        if table is not None:
            missing = [m for m in self.model_names if m not in table]
            if missing:
                raise ConfigError(f"latency: {spec!r} has no entry for {missing}")
            self.nominal_s = tuple(table[m] / 1000.0 for m in self.model_names)
        else:
            self.nominal_s = None
        over = _read_profile(profile_path, self.model_names)["overhead_ms"]
        self.perception_frame_s = over["perception_frame"] / 1000.0
        self.replay_s = tuple(over["replay"][m] / 1000.0 for m in self.model_names)

    def of(self, model_index: int, measured_s: float) -> float:
        """Latency (s) of a planning call with model ``model_index`` that took ``measured_s``."""
        if self.spec == "zero":
            return 0.0
        if self.nominal_s is None:
            return float(measured_s)
        return self.nominal_s[model_index]

    def overhead(self, frames: int, replayed: list[int], measured_s: float) -> float:
        """ADO's overhead (s) for ``frames`` camera frames and one replay per ``replayed``."""
        if self.spec == "measured":
            return float(measured_s)
        if self.spec == "zero":
            return 0.0
        return frames * self.perception_frame_s + sum(self.replay_s[i] for i in replayed)

    def nominal(self, model_index: int) -> float:
        """Expected latency (s) of model ``model_index`` (the profile's; 0 when measured)."""
        return 0.0 if self.nominal_s is None else self.nominal_s[model_index]
