"""How each terrain class drives: the measurements behind the README's terrain table.

For every class, on a uniform course (``terrain.courses.uniform``), the crawler
holds a command for a few seconds and we record the steady forward speed,
the wheel slip, the yaw rate under full steer and a jolt measure (mean
|roll rate| + |pitch rate|). ``ado-gym terrain-physics`` prints the table.
"""

from __future__ import annotations

import numpy as np

from ado_gym.sim.vehicle import WHEEL_RADIUS
from ado_gym.sim.world import World
from ado_gym.terrain.classes import TERRAIN_CLASSES
from ado_gym.terrain.courses import uniform


def _hold(world: World, throttle: float, steer: float, seconds: float) -> np.ndarray:
    period = world.sim_config.control_period
    states = []
    for _ in range(int(round(seconds / period))):
        world.apply(throttle, steer)
        world.simulate(period)
        states.append(world.state())
    return np.array(states)


def measure_class(name: str, slope_rad: float = 0.0, seconds: float = 3.0) -> dict:
    """Drive-test one class; returns speeds in m/s, yaw rate in rad/s, slip as a fraction."""
    with World(uniform(name, slope_rad)) as world:
        straight = _hold(world, 1.0, 0.0, seconds)
        wheel_speed = float(world.vehicle.wheel_speeds().mean()) * WHEEL_RADIUS
        speed = float(straight[-25:, 6].mean())
        jolt = float(np.abs(straight[:, 9:11]).mean())
        world.reset()
        turning = _hold(world, 0.5, 1.0, seconds)
    return {
        "class": name,
        "slope_deg": round(float(np.degrees(slope_rad)), 1),
        "speed_mps": speed,
        "slip": 1.0 - speed / max(wheel_speed, 1e-6),
        "yaw_rate_full_steer": float(turning[-25:, 11].mean()),
        "jolt_radps": jolt,
    }


#: Uphill tests added to the flat ones: (class, slope in degrees).
UPHILL = (("concrete", 20.0), ("grass", 20.0), ("sand", 10.0))


def terrain_table(seconds: float = 3.0) -> list[dict]:
    """``measure_class`` for every class on the flat, plus the ``UPHILL`` cases."""
    rows = [measure_class(c.name, 0.0, seconds) for c in TERRAIN_CLASSES]
    rows += [measure_class(name, np.radians(deg), seconds) for name, deg in UPHILL]
    return rows


def format_table(rows: list[dict]) -> str:
    """Markdown table of ``terrain_table`` rows."""
    lines = ["| class | slope (deg) | speed at full throttle (m/s) | wheel slip | "
             "yaw rate, full steer at half throttle (rad/s) | jolt: mean abs(roll, pitch rate) "
             "(rad/s) |", "|---|---:|---:|---:|---:|---:|"]
    for r in rows:
        lines.append(f"| {r['class']} | {r['slope_deg']:g} | {r['speed_mps']:.2f} | "
                     f"{r['slip']:.0%} | {r['yaw_rate_full_steer']:.2f} | {r['jolt_radps']:.2f} |")
    return "\n".join(lines)
