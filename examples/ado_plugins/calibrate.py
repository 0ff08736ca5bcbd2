"""``python -m ado_plugins.calibrate [--out slip.json]``: measure ``SlipBicycle``'s coefficients.

Drives the crawler in the simulator on every terrain class (``ado_gym.sim.calibration``,
the drives behind ``ado-gym terrain-physics``) and writes the steady speed at full
throttle per class over the concrete one, and the grade coefficient from the 20-degree
concrete climb: ``speed(20 deg) / speed(flat) = 1 - grade * sin(20 deg)``.
"""

from __future__ import annotations

import argparse
import json
import math

from ado_gym.io import atomic_write_text
from ado_gym.sim.calibration import measure_class
from ado_gym.terrain.classes import CLASS_NAMES

#: The climb the grade coefficient is measured on, degrees.
CLIMB_DEG = 20.0


def calibrate(seconds: float = 3.0) -> dict:
    """``{"speed_factor": {class: factor}, "grade": g}`` measured in the simulator."""
    speed = {c: measure_class(c, seconds=seconds)["speed_mps"] for c in CLASS_NAMES}
    climb = measure_class("concrete", math.radians(CLIMB_DEG), seconds)["speed_mps"]
    flat = speed["concrete"]
    return {
        "speed_factor": {c: round(v / flat, 3) for c, v in speed.items()},
        "grade": round((1.0 - climb / flat) / math.sin(math.radians(CLIMB_DEG)), 3),
    }


def main(argv=None) -> int:
    p = argparse.ArgumentParser(prog="python -m ado_plugins.calibrate", description=__doc__)
    p.add_argument("--out", default=None, help="write the JSON here (default: print it)")
    p.add_argument("--seconds", type=float, default=3.0, help="length of each test drive, s")
    args = p.parse_args(argv)
    if not args.seconds > 0:
        p.error(f"--seconds must be > 0, got {args.seconds}")
    text = json.dumps(calibrate(args.seconds), indent=2) + "\n"
    if args.out:
        atomic_write_text(args.out, text)
        print(f"wrote {args.out}")
    print(text, end="")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
