"""How each terrain class drives: the measurements behind the README's terrain table.

For every class, on a uniform course (``terrain.courses.uniform``), the crawler
holds a command for a few seconds and we record the steady forward speed,
the wheel slip, the yaw rate under full steer and a jolt measure (mean
|roll rate| + |pitch rate|). ``ado-gym terrain-physics`` prints the table.

``step_response`` measures, on flat concrete, the constants of M1's bicycle
(``DynamicsConfig.speed_lag``, ``steer_lag``) and its centre sideslip.
"""

from __future__ import annotations

import numpy as np

from ado_gym.sim.vehicle import WHEEL_RADIUS, WHEELBASE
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
    """``measure_class`` for every class on the flat, plus the ``UPHILL`` cases.

    Args:
        seconds: length of each test drive, s, in [0.5, 600] (the speed is averaged over
            its last 0.5 s).
    """
    from ado_gym.config import check_number

    check_number("--seconds", seconds, 0.5, 600.0)
    rows = [measure_class(c.name, 0.0, seconds) for c in TERRAIN_CLASSES]
    rows += [measure_class(name, np.radians(deg), seconds) for name, deg in UPHILL]
    return rows


def format_table(rows: list[dict]) -> str:
    """Markdown table of ``terrain_table`` rows."""
    lines = [
        "| class | slope (deg) | speed at full throttle (m/s) | wheel slip | "
        "yaw rate, full steer at half throttle (rad/s) | jolt: mean abs(roll, pitch rate) "
        "(rad/s) |",
        "|---|---:|---:|---:|---:|---:|",
    ]
    for r in rows:
        lines.append(
            f"| {r['class']} | {r['slope_deg']:g} | {r['speed_mps']:.2f} | "
            f"{r['slip']:.0%} | {r['yaw_rate_full_steer']:.2f} | {r['jolt_radps']:.2f} |"
        )
    return "\n".join(lines)


def fit_time_constant(t: np.ndarray, y: np.ndarray, final: float) -> float:
    """Least-squares tau (s) of ``y = final * (1 - exp(-t / tau))`` over a 1 ms grid."""
    taus = np.arange(0.005, 0.6, 0.001)
    resid = y[None, :] - final * (1.0 - np.exp(-t[None, :] / taus[:, None]))
    return float(taus[np.argmin((resid**2).sum(1))])


def step_response(seconds: float = 2.0, fit_s: float = 1.0) -> dict:
    """Step responses of the crawler on flat concrete, from rest and from straight driving.

    - speed: full throttle from rest; tau of the forward speed vx (s).
    - steer: full steer after ``seconds`` straight at half throttle; tau of the
      path curvature wz / vx (s), and the steady sideslip atan2(vy, vx) (rad)
      against the kinematic bicycle's ``atan(kappa * wheelbase / 2)`` at the centre.
    """
    with World(uniform("concrete", 0.0)) as world:
        period = world.sim_config.control_period
        speed = _hold(world, 1.0, 0.0, seconds)[:, 6]
        world.reset()
        _hold(world, 0.5, 0.0, seconds)
        turn = _hold(world, 0.5, 1.0, seconds)
        max_steer = world.vehicle.config.max_steer
    t = np.arange(1, len(speed) + 1) * period
    fit = t <= fit_s + 1e-9
    kappa = turn[:, 11] / turn[:, 6]
    steady = slice(-25, None)
    return {
        "speed_lag_s": fit_time_constant(t[fit], speed[fit], float(speed[steady].mean())),
        "steer_lag_s": fit_time_constant(t[fit], kappa[fit], float(kappa[steady].mean())),
        "sideslip_rad": float(np.arctan2(turn[steady, 7].mean(), turn[steady, 6].mean())),
        "bicycle_sideslip_rad": float(np.arctan(0.5 * WHEELBASE * float(kappa[steady].mean()))),
        "curvature_per_m": float(kappa[steady].mean()),
        "bicycle_curvature_per_m": float(np.tan(max_steer) / WHEELBASE),
    }


def format_step_response(r: dict) -> str:
    """The step-response measurements as a short markdown table."""
    return "\n".join(
        [
            "| M1 bicycle constant (flat concrete) | measured | bicycle |",
            "|---|---:|---:|",
            f"| speed lag, full throttle from rest (s) | {r['speed_lag_s']:.3f} | |",
            f"| curvature lag, full steer at half throttle (s) | {r['steer_lag_s']:.3f} | |",
            f"| steady curvature at full steer (1/m) | {r['curvature_per_m']:.2f} | "
            f"{r['bicycle_curvature_per_m']:.2f} |",
            f"| steady sideslip of the chassis centre (rad) | {r['sideslip_rad']:.3f} | "
            f"{r['bicycle_sideslip_rad']:.3f} |",
        ]
    )
