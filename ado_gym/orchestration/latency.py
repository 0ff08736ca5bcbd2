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

import json
import os

JETSON_MS = {"M1": 2.70, "M2": 12.5, "M3": 17.4}
#: Measured on this project's reference machine by ``ado-gym profile``.
DEFAULT_PROFILE = os.path.join(os.path.dirname(__file__), "profile.json")


def _read_profile(path: str) -> dict:
    if not os.path.exists(path):
        raise ValueError(
            f"latency profile {path} does not exist; write one with `ado-gym profile --out PATH`"
        )
    try:
        with open(path) as fh:
            data = json.load(fh)
        data["median_ms"], data["overhead_ms"]  # noqa: B018 - both sections are required
    except (OSError, ValueError, KeyError) as exc:
        raise ValueError(
            f"latency profile {path} is unreadable or incomplete ({exc}); "
            "rewrite it with `ado-gym profile --out PATH`"
        ) from exc
    return data


class LatencyModel:
    """Planning latency per model.

    Args:
        spec: ``"jetson"``, ``"measured"``, ``"zero"`` or ``"profile:PATH"``.
        model_names: the library's model names, in action order.
    """

    def __init__(self, spec: str, model_names) -> None:
        self.spec = spec
        self.model_names = tuple(model_names)
        profile_path = DEFAULT_PROFILE
        if spec == "jetson":
            table = JETSON_MS
        elif spec in ("measured", "zero"):
            table = None
        elif spec.startswith("profile:"):
            profile_path = spec.split(":", 1)[1]
            table = _read_profile(profile_path)["median_ms"]
        else:
            raise ValueError(
                f"unknown latency model {spec!r}; valid: jetson, measured, zero, profile:PATH"
            )
        if table is not None:
            missing = [m for m in self.model_names if m not in table]
            if missing:
                raise ValueError(f"latency profile {spec!r} has no entry for {missing}")
            self.nominal_s = tuple(table[m] / 1000.0 for m in self.model_names)
        else:
            self.nominal_s = None
        over = _read_profile(profile_path)["overhead_ms"]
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
