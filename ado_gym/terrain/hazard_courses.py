"""The consequential courses of ``ADOOffroad-v0``: routes through hazards that strand or roll a
crawler whose planner mispredicts them.

Both courses are 12 x 12 m at 5 cm. The reference route is planned (or drawn) on the base
relief, the way a global planner sees the terrain at the scale of metres: it knows slopes,
not soil or rocks. The hazards (``terrain.hazards``) are then written along it, so the
route runs into them and it is the local planner, with the model it is given, that must
foresee what they do:

- ``proving_ground`` (fixed): a paper-like loop of about 37 m: concrete start, a level
  sand flat, a grass bend, a sand bunker on the route, a stone-dust climb, a rock garden
  with belly-high and wheel-high boulders, a grass descent, a second bunker, a second
  rock garden and a firm finish;
- ``hazards`` (procedural): a new course per seed: relief, an easy class mix, a route
  around three sides of the map (from one corner past the next two to the fourth,
  straight where the relief allows), an easy run-up of 4 m or more, then one hazard
  every 4-7 m of route, each at the end of a straight approach (the route turns by at
  most ``MAX_TURN_DEG`` in all over the ``APPROACH_M`` before the hazard's centre and
  the ``TURN_SPAN_M`` after it: a crawler meets a hazard driving, not while it turns),
  at least one bunker and one rock garden, sand flats only on level relief.
"""

from __future__ import annotations

import numpy as np

from ado_gym.config import TerrainConfig
from ado_gym.terrain.build import add_roughness, assemble, flatten_pads, grid, hand_route
from ado_gym.terrain.classes import CONCRETE, GRASS, STONE_DUST
from ado_gym.terrain.course import Course
from ado_gym.terrain.hazards import Hazard, bunker, rock_garden, sand_flat
from ado_gym.terrain.noise import fractal_noise, gaussian_bump, smooth_noise
from ado_gym.terrain.paths import (
    footprint_slope,
    grid_cells,
    plan_reference_path,
    resample_polyline,
    straighten_polyline,
    traversal_cost,
)

#: Grid of the v1 courses: 12 x 12 m at 5 cm.
HAZARD_TERRAIN = TerrainConfig(size_m=12.0, resolution_m=0.05)
#: Frozen splits of ``hazards`` course seeds. Models (``ado-gym collect``) and selectors are
#: trained on ``TRAIN_SEEDS`` courses, tuned (sweeps, model selection) on
#: ``VALIDATION_SEEDS`` and reported on ``TEST_SEEDS``; no command trains on the others.
TRAIN_SEEDS = range(0, 10_000)
VALIDATION_SEEDS = range(10_000, 11_000)
TEST_SEEDS = range(20_000, 21_000)
#: Split name -> course seeds.
SPLITS = {"train": TRAIN_SEEDS, "validation": VALIDATION_SEEDS, "test": TEST_SEEDS}
#: Hazard kinds the procedural generator draws from, with their probabilities.
HAZARD_KINDS = ("bunker", "rock_garden", "sand_flat")
_KIND_P = (0.4, 0.4, 0.2)
#: Largest turning of the route, degrees in all (left and right turns both count), from
#: ``APPROACH_M`` before a procedural hazard's centre to ``TURN_SPAN_M`` after it; a hazard
#: due on a bend, or just after one, moves on along the route until the bend is behind it.
MAX_TURN_DEG = 35.0
APPROACH_M = 2.5
TURN_SPAN_M = 1.5
#: Share by which a straightened stretch of a procedural route may cost more than the
#: grid search's path it replaces (``paths.straighten_polyline``).
STRAIGHTEN_TOLERANCE = 0.1
#: Arc length, m, before which no procedural hazard is centred (plus 0-1.5 m drawn).
RUN_UP_M = 5.0
#: Distance of a bunker's centre from the route, as a share of its radius (drawn
#: uniformly). On the proving ground the route crosses the bowl's floor; on procedural
#: courses it crosses the wall near the rim, so the firm line past the bowl is a sidestep
#: of 0.3-0.6 m: calibrated with fixed M3 on the validation split (docs/world.md).
BUNKER_OFFSET = (0.3, 0.55)
PROCEDURAL_BUNKER_OFFSET = (0.6, 0.85)
#: Steepest footprint slope, degrees, of the relief under a procedural sand flat
#: (within 1.5 m of its centre along the route), below the 10 deg on which dry sand
#: strands the crawler whatever model drives it.
SAND_FLAT_MAX_SLOPE_DEG = 8.0


def _arc(route: np.ndarray) -> np.ndarray:
    return np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(route, axis=0), axis=1))])


def _point_at(route: np.ndarray, s: np.ndarray, at: float) -> tuple[np.ndarray, np.ndarray]:
    """Position (2,) and unit left normal (2,) of the dense ``route`` at arc length ``at``."""
    i = int(np.clip(np.searchsorted(s, at), 1, len(route) - 1))
    tangent = route[i] - route[i - 1]
    tangent = tangent / max(np.linalg.norm(tangent), 1e-9)
    t = (at - s[i - 1]) / max(s[i] - s[i - 1], 1e-9)
    return route[i - 1] + t * (route[i] - route[i - 1]), np.array([-tangent[1], tangent[0]])


def _turning_deg(route: np.ndarray, s: np.ndarray, a: float, b: float, step: float = 0.2) -> float:
    """Total turning, degrees, of the dense ``route`` between arc lengths ``a`` and ``b``
    (m): the sum of absolute heading changes sampled every ``step`` m, so a jog (a turn
    one way, then back) counts both of its turns."""
    at = np.arange(max(a, 0.0), max(b, a) + 1e-9, step)
    normals = np.array([_point_at(route, s, x)[1] for x in at])
    heading = np.unwrap(np.arctan2(normals[:, 1], normals[:, 0]))
    return float(np.degrees(np.abs(np.diff(heading)).sum()))


def _approach_turning_deg(route: np.ndarray, s: np.ndarray, at: float) -> float:
    """``_turning_deg`` over a hazard centred at ``at`` m: its approach and its first part."""
    return _turning_deg(route, s, at - APPROACH_M, at + TURN_SPAN_M)


def _stretch(route: np.ndarray, s: np.ndarray, a: float, b: float) -> np.ndarray:
    keep = (s >= a) & (s <= b)
    return route[keep] if keep.sum() >= 2 else route[max(0, np.searchsorted(s, a) - 1) :][:2]


def place_hazard(
    rng: np.random.Generator,
    kind: str,
    heights: np.ndarray,
    labels: np.ndarray,
    xx: np.ndarray,
    yy: np.ndarray,
    route: np.ndarray,
    s: np.ndarray,
    at: float,
    outward: bool = False,
    bunker_offset: tuple[float, float] = BUNKER_OFFSET,
) -> tuple[np.ndarray, np.ndarray, Hazard]:
    """Write one hazard of ``kind`` centred at arc length ``at`` (m) of the dense ``route``.

    Args:
        outward: a bunker lies off the route on the side away from the map's centre, so
            the firm line past it runs on the inner side; otherwise on a side drawn at
            random (a route along the map's edge could then leave no room past it).
        bunker_offset: (low, high) distance of a bunker's centre from the route, as a
            share of its radius.

    Returns:
        New (heights, labels) and the hazard's record.
    """
    centre, normal = _point_at(route, s, at)
    if kind == "bunker":
        # off the route's centre: the route crosses one side of the bowl, and the firm
        # line past it lies to the other side
        radius = float(rng.uniform(0.7, 1.0))
        offset = float(rng.uniform(*bunker_offset)) * radius
        side = float(rng.choice([-1.0, 1.0]))  # drawn either way: the same stream after it
        if outward:
            side = 1.0 if float(normal @ centre) >= 0.0 else -1.0
        offset *= side
        cx, cy = centre + offset * normal
        heights, labels = bunker(
            heights,
            labels,
            xx,
            yy,
            cx,
            cy,
            radius,
            depth=float(rng.uniform(0.16, 0.24)),
            wall=float(rng.uniform(0.45, 0.6)),
        )
        span = radius + 0.25
        return heights, labels, Hazard(kind, at - span, at + span, (float(cx), float(cy)))
    if kind == "rock_garden":
        half = float(rng.uniform(1.0, 1.5))
        part = _stretch(route, s, at - half, at + half)
        heights, labels = rock_garden(
            rng,
            heights,
            labels,
            xx,
            yy,
            part,
            half_width=float(rng.uniform(0.7, 1.0)),
            belly=int(rng.integers(1, 4)),
            tall=int(rng.integers(0, 3)),
        )
        return (
            heights,
            labels,
            Hazard(kind, at - half, at + half, (float(centre[0]), float(centre[1]))),
        )
    if kind == "sand_flat":
        half = float(rng.uniform(0.8, 1.5))
        labels = sand_flat(
            labels,
            xx,
            yy,
            _stretch(route, s, at - half, at + half),
            half_width=float(rng.uniform(0.8, 1.2)),
        )
        return (
            heights,
            labels,
            Hazard(kind, at - half, at + half, (float(centre[0]), float(centre[1]))),
        )
    raise ValueError(f"unknown hazard kind {kind!r}; valid: {', '.join(HAZARD_KINDS)}")


def _easy_labels(rng: np.random.Generator, shape: tuple[int, int], cell: float) -> np.ndarray:
    """Concrete, grass and a little stone dust in smooth patches."""
    scores = np.stack(
        [smooth_noise(rng, shape, rng.uniform(0.6, 1.2) / cell) + bias for bias in (0.0, 0.1, -0.6)]
    )
    easy = np.array([CONCRETE.id, GRASS.id, STONE_DUST.id], dtype=np.uint8)
    return easy[np.argmax(scores, axis=0)]


def proving_ground(cfg: TerrainConfig = HAZARD_TERRAIN, seed: int | None = None) -> Course:
    """The v1 proving ground (fixed): a 37 m loop through bunkers and rock gardens."""
    rng = np.random.default_rng(20261218)
    xx, yy, origin = grid(cfg)
    cell = cfg.resolution_m
    heights = (
        gaussian_bump(xx, yy, 3.2, 2.4, radius=1.6, height=0.45)  # NE hill
        + gaussian_bump(xx, yy, -3.5, 3.5, radius=1.4, height=0.25)  # NW rise
        + 0.04 * fractal_noise(rng, xx.shape, (1.0 / cell, 0.4 / cell), (1.0, 0.3))
    )
    labels = _easy_labels(rng, xx.shape, cell)
    labels[(xx < -1.5) & (yy < -3.5)] = CONCRETE.id  # start apron
    route = hand_route(
        [
            (-5.0, -5.0),
            (-3.0, -5.0),
            (-1.0, -5.0),
            (1.0, -5.0),
            (3.0, -4.6),
            (4.6, -3.4),
            (5.0, -1.6),
            (4.8, 0.2),
            (4.2, 1.8),
            (3.2, 3.4),
            (1.8, 4.4),
            (0.0, 4.8),
            (-1.8, 4.6),
            (-3.4, 3.8),
            (-4.6, 2.4),
            (-4.9, 0.6),
            (-4.4, -0.9),
            (-3.2, -1.8),
            (-1.6, -2.0),
            (0.0, -1.7),
            (1.2, -0.7),
            (1.6, 0.9),
        ]
    )
    dense = resample_polyline(route, 0.02)
    s = _arc(dense)
    plan = (
        ("sand_flat", 6.0),
        ("bunker", 12.8),
        ("rock_garden", 19.5),
        ("bunker", 27.5),
        ("rock_garden", 32.5),
    )
    grids = (xx, yy, origin)
    return _finish("proving_ground", cfg, None, rng, heights, labels, grids, route, dense, s, plan)


def hazard_course(cfg: TerrainConfig = HAZARD_TERRAIN, seed: int | None = None) -> Course:
    """A new hazard course per seed: relief, a route around three sides of the map, a hazard
    every 4-7 m of it."""
    seed = 0 if seed is None else int(seed)
    rng = np.random.default_rng(seed)
    xx, yy, origin = grid(cfg)
    cell = cfg.resolution_m
    half = cfg.size_m / 2.0
    inset = half - 1.0
    # around three sides of the map: from a corner past the next two corners (either way
    # round) to the fourth, about 22-28 m, turning at each via point by about a right
    # angle and never back on itself
    corners = [(-1, -1), (1, -1), (1, 1), (-1, 1)]
    first, way = int(rng.integers(4)), int(rng.choice([-1, 1]))
    (sx, sy), (gx, gy) = corners[first], corners[(first + 3 * way) % 4]
    start = (sx * inset + rng.uniform(-0.3, 0.3), sy * inset + rng.uniform(-0.3, 0.3))
    goal = (gx * inset + rng.uniform(-0.3, 0.3), gy * inset + rng.uniform(-0.3, 0.3))
    vias = [
        (cx * rng.uniform(2.8, 4.0), cy * rng.uniform(2.8, 4.0))
        for cx, cy in (corners[(first + way) % 4], corners[(first + 2 * way) % 4])
    ]
    for attempt in range(8):
        scale = 0.8**attempt
        heights = (
            scale
            * rng.uniform(0.06, 0.15)
            * fractal_noise(rng, xx.shape, (1.2 / cell, 0.4 / cell), (1.0, 0.3))
        )
        for _ in range(int(rng.integers(1, 4))):
            heights = heights + gaussian_bump(
                xx,
                yy,
                rng.uniform(-half + 1.5, half - 1.5),
                rng.uniform(-half + 1.5, half - 1.5),
                rng.uniform(0.8, 1.6),
                scale * rng.uniform(0.15, 0.45),
            )
        legs = [
            plan_reference_path(heights, cell, origin, a, b)
            for a, b in zip([start, *vias], [*vias, goal], strict=True)
        ]
        if all(leg is not None for leg in legs):
            cost = traversal_cost(heights, cell)
            legs = [
                straighten_polyline(leg, cost, cell, origin, STRAIGHTEN_TOLERANCE) for leg in legs
            ]
            break
    else:
        raise RuntimeError(f"hazard course seed {seed}: no drivable route after 8 attempts")
    route = hand_route(np.concatenate([legs[0]] + [leg[1:] for leg in legs[1:]]))
    dense = resample_polyline(route, 0.02)
    s = _arc(dense)
    labels = _easy_labels(rng, xx.shape, cell)
    # an easy run-up first, as on the proving ground
    at, positions = RUN_UP_M + float(rng.uniform(0.0, 1.5)), []
    while at < s[-1] - 4.0:  # the last hazard ends before the goal
        if _approach_turning_deg(dense, s, at) <= MAX_TURN_DEG:
            positions.append(at)
            at += float(rng.uniform(4.0, 7.0))
        else:
            at += 0.25  # on a bend: on along the route
    picks = list(rng.choice(HAZARD_KINDS, size=len(positions), p=_KIND_P))
    # every course tests both traps: a bunker and a rock garden, wherever the draw put them
    for need in ("bunker", "rock_garden"):
        if need not in picks and picks:
            spare = [i for i, k in enumerate(picks) if picks.count(k) > 1 or k == "sand_flat"]
            picks[spare[int(rng.integers(len(spare)))] if spare else 0] = need
    # dry sand on a slope strands every crawler (ado-gym terrain-physics: 0 m/s on 10 deg),
    # so it would test no model: a sand flat due on sloping ground is a rock garden instead
    sands = [i for i, kind in enumerate(picks) if kind == "sand_flat"]
    slope = np.degrees(footprint_slope(heights, cell)) if sands else None
    for i in sands:
        span = dense[(s >= positions[i] - 1.5) & (s <= positions[i] + 1.5)]
        if slope[grid_cells(span, origin, cell, slope.shape)].max() > SAND_FLAT_MAX_SLOPE_DEG:
            picks[i] = "rock_garden"
    plan = [(str(kind), where) for kind, where in zip(picks, positions, strict=True)]
    grids = (xx, yy, origin)
    placement = {"outward": True, "bunker_offset": PROCEDURAL_BUNKER_OFFSET}
    return _finish(
        "hazards", cfg, seed, rng, heights, labels, grids, route, dense, s, plan, **placement
    )


def _finish(name, cfg, seed, rng, heights, labels, grids, route, dense, s, plan, **placement):
    """Place the ``plan``'s hazards ((kind, arc length m) pairs) along the ``dense`` route
    (arc lengths ``s``; ``placement``: ``outward`` and ``bunker_offset`` of
    ``place_hazard``), roughen the classes, flatten the start and goal pads and assemble
    the course; ``grids`` is ``grid(cfg)``."""
    xx, yy, origin = grids
    hazards = []
    for kind, at in plan:
        heights, labels, record = place_hazard(
            rng, kind, heights, labels, xx, yy, dense, s, at, **placement
        )
        hazards.append(record)
    heights = add_roughness(rng, heights, labels, cfg)
    heights = flatten_pads(heights, xx, yy, [tuple(route[0]), tuple(route[-1])])
    return assemble(
        name, cfg, seed, heights - heights.min(), labels, route, origin, hazards=tuple(hazards)
    )
