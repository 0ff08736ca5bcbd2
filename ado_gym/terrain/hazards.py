"""Hazards that decide whether the crawler gets through, written into a course's grids.

Each hazard is geometry and labels only; what it does to the crawler comes from the
simulator (``sim.wheel_terrain``, ``terrain.soil`` and Bullet's contacts), never from a
rule about a model:

- **sand bunker**: a bowl of loose sand with walls steeper than loose sand can be climbed
  (about 7 deg for the crawler, ``terrain.soil``). Rolling in is easy; the wheels spin on
  the far wall, dig in and leave the chassis on its belly;
- **rock garden**: rock with boulders. Most are small; some are belly-high and narrow
  (higher than the 6.7 cm ground clearance: straddled, they lift the chassis off its
  wheels); some are taller than the wheel (under one wheel they tip the crawler over).
  Passing a belly-high boulder under one wheel instead of between the wheels gets across;
- **sand flat**: level loose sand, slow and slippery but passable.

Boulders are ellipsoid caps, ``h sqrt(1 - (d / r)^2)``: steep-sided like rocks, unlike
the Gaussian bumps of the roughness. All randomness comes from the generator passed in.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from ado_gym.terrain.classes import ROCK, SAND
from ado_gym.terrain.paths import distance_to_polyline

#: Ground clearance of the crawler's chassis, m (URDF: ride height 0.092 - half-height 0.025).
GROUND_CLEARANCE = 0.067


@dataclasses.dataclass(frozen=True)
class Hazard:
    """Where a hazard lies along the route, for tables and switch-point analysis.

    Attributes:
        kind: ``bunker``, ``rock_garden`` or ``sand_flat``.
        s_start, s_end: arc-length span of the route it covers, m.
        centre: (x, y) world position, m.
    """

    kind: str
    s_start: float
    s_end: float
    centre: tuple[float, float]

    def as_dict(self) -> dict:
        return {
            "kind": self.kind,
            "s_start": round(self.s_start, 2),
            "s_end": round(self.s_end, 2),
            "centre": [round(self.centre[0], 2), round(self.centre[1], 2)],
        }


def boulder(
    xx: np.ndarray, yy: np.ndarray, cx: float, cy: float, radius: float, height: float
) -> np.ndarray:
    """An ellipsoid-cap boulder ``height sqrt(1 - (d / radius)^2)`` (m) on the grid."""
    d2 = ((xx - cx) ** 2 + (yy - cy) ** 2) / radius**2
    return height * np.sqrt(np.clip(1.0 - d2, 0.0, 1.0))


def _smoothstep(t: np.ndarray) -> np.ndarray:
    t = np.clip(t, 0.0, 1.0)
    return t * t * (3.0 - 2.0 * t)


def bunker(
    heights: np.ndarray,
    labels: np.ndarray,
    xx: np.ndarray,
    yy: np.ndarray,
    cx: float,
    cy: float,
    radius: float,
    depth: float,
    wall: float,
) -> tuple[np.ndarray, np.ndarray]:
    """A sand bowl: flat floor of radius ``radius - wall``, smooth walls of horizontal run
    ``wall`` m down to ``depth`` m, sand out to 0.25 m beyond the rim.

    Returns:
        New (heights, labels).
    """
    d = np.hypot(xx - cx, yy - cy)
    inside = 1.0 - _smoothstep((d - (radius - wall)) / wall)  # 1 on the floor, 0 outside
    heights = heights - depth * inside
    labels = labels.copy()
    labels[d <= radius + 0.25] = SAND.id
    return heights, labels


def rock_garden(
    rng: np.random.Generator,
    heights: np.ndarray,
    labels: np.ndarray,
    xx: np.ndarray,
    yy: np.ndarray,
    route: np.ndarray,
    half_width: float,
    density: float = 5.0,
    belly: int = 2,
    tall: int = 1,
) -> tuple[np.ndarray, np.ndarray]:
    """Rock with boulders along ``route``, an (M, 2) polyline sampled densely (m).

    Args:
        half_width: the rock extends this far either side of the route, m.
        density: small boulders (2-5 cm tall, under the wheel radius; where two overlap
            the taller one counts) per square metre of the patch.
        belly: boulders higher than the ground clearance (12-16 cm tall, 11-15 cm
            radius) centred within 3 cm of the route: a crawler that straddles one
            high-centres on it.
        tall: boulders taller than the wheel (20-26 cm) centred 10-20 cm beside the
            route, where a wheel track runs: driven over, they tip the crawler.

    Returns:
        New (heights, labels).
    """
    near = distance_to_polyline(xx, yy, route) <= half_width
    labels = labels.copy()
    labels[near] = ROCK.id
    heights = heights.copy()
    seg = np.diff(route, axis=0)
    s = np.concatenate([[0.0], np.cumsum(np.linalg.norm(seg, axis=1))])
    area = 2.0 * half_width * s[-1]

    def along(offset_range: tuple[float, float], margin: float) -> tuple[float, float]:
        """A point at a random arc length (``margin`` m from the ends) and a random signed
        lateral offset in ``offset_range`` m."""
        at = float(rng.uniform(min(margin, s[-1] / 2), max(s[-1] - margin, s[-1] / 2)))
        i = min(int(np.searchsorted(s, at, side="right")) - 1, len(seg) - 1)
        t = (at - s[i]) / max(s[i + 1] - s[i], 1e-9)
        normal = np.array([-seg[i, 1], seg[i, 0]]) / max(np.linalg.norm(seg[i]), 1e-9)
        off = float(rng.uniform(*offset_range)) * float(rng.choice([-1.0, 1.0]))
        p = route[i] + t * seg[i] + off * normal
        return float(p[0]), float(p[1])

    # The scatter is the highest small boulder at each point, not their sum: two stacked
    # ones made steps of 8-10 cm, taller than the wheel radius (6 cm): no wheel climbs those.
    scatter = np.zeros_like(heights)
    for _ in range(int(rng.poisson(density * area))):
        cx, cy = along((0.0, half_width), 0.0)
        small = boulder(xx, yy, cx, cy, rng.uniform(0.05, 0.12), rng.uniform(0.02, 0.05))
        np.maximum(scatter, small, out=scatter)
    heights += scatter
    for _ in range(belly):
        cx, cy = along((0.0, 0.03), 0.3)
        heights += boulder(xx, yy, cx, cy, rng.uniform(0.11, 0.15), rng.uniform(0.12, 0.16))
    for _ in range(tall):
        cx, cy = along((0.10, 0.20), 0.3)
        heights += boulder(xx, yy, cx, cy, rng.uniform(0.15, 0.22), rng.uniform(0.20, 0.26))
    return heights, labels


def sand_flat(
    labels: np.ndarray, xx: np.ndarray, yy: np.ndarray, route: np.ndarray, half_width: float
) -> np.ndarray:
    """Level loose sand along ``route`` (M, 2), ``half_width`` m either side: new labels."""
    labels = labels.copy()
    labels[distance_to_polyline(xx, yy, route) <= half_width] = SAND.id
    return labels
