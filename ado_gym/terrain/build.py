"""Building blocks every course generator shares: the grid, class regions, roughness,
boulders, start and goal pads, hand-drawn routes, and the final ``Course``."""

from __future__ import annotations

import numpy as np

from ado_gym.config import TerrainConfig
from ado_gym.terrain.classes import N_CLASSES, ROCK, TERRAIN_CLASSES
from ado_gym.terrain.course import Course
from ado_gym.terrain.noise import gaussian_bump, smooth_noise
from ado_gym.terrain.paths import resample_polyline, smooth_polyline


def sigmoid(v: np.ndarray) -> np.ndarray:
    """The logistic function, elementwise."""
    return 1.0 / (1.0 + np.exp(-v))


def grid(cfg: TerrainConfig) -> tuple[np.ndarray, np.ndarray, tuple[float, float]]:
    """World coordinates ``xx, yy`` (n, n) of a course grid centred on the origin, and the
    grid's origin (its (x, y) minimum), m."""
    n = cfg.n_samples
    half = cfg.size_m / 2.0
    xs = np.linspace(-half, half, n)
    xx, yy = np.meshgrid(xs, xs)
    return xx, yy, (-half, -half)


def labels_from_scores(
    rng: np.random.Generator, scores: np.ndarray, cfg: TerrainConfig, wobble: float = 0.12
) -> np.ndarray:
    """Argmax over (N_CLASSES, ny, nx) scores, each perturbed by smooth noise."""
    sigma = 0.2 / cfg.resolution_m
    noisy = scores + wobble * np.stack(
        [smooth_noise(rng, scores.shape[1:], sigma) for _ in range(N_CLASSES)]
    )
    return np.argmax(noisy, axis=0).astype(np.uint8)


def add_roughness(
    rng: np.random.Generator, heights: np.ndarray, labels: np.ndarray, cfg: TerrainConfig
) -> np.ndarray:
    """Per-class small-scale bumps: std ``roughness_m`` with ~10 cm correlation length."""
    rough = np.array([c.roughness_m for c in TERRAIN_CLASSES])[labels]
    return heights + rough * smooth_noise(rng, heights.shape, 0.05 / cfg.resolution_m)


def add_boulders(
    rng: np.random.Generator,
    heights: np.ndarray,
    labels: np.ndarray,
    xx: np.ndarray,
    yy: np.ndarray,
    count: int,
    keep_clear: np.ndarray,
    clear_radius: float = 0.6,
    radius: tuple[float, float] = (0.06, 0.16),
    height: tuple[float, float] = (0.03, 0.10),
) -> np.ndarray:
    """Gaussian boulders on rock cells, none centred within ``clear_radius`` m of the
    (M, 2) ``keep_clear`` points."""
    rock_cells = np.argwhere(labels == ROCK.id)
    if len(rock_cells) == 0 or count <= 0:
        return heights
    heights = heights.copy()
    picks = rock_cells[rng.integers(0, len(rock_cells), size=count)]
    radii = rng.uniform(*radius, size=count)
    tops = rng.uniform(*height, size=count)
    keep_clear = np.asarray(keep_clear, dtype=np.float64).reshape(-1, 2)
    for (iy, ix), r, h in zip(picks, radii, tops, strict=True):
        cx, cy = xx[iy, ix], yy[iy, ix]
        if np.hypot(keep_clear[:, 0] - cx, keep_clear[:, 1] - cy).min() < clear_radius:
            continue
        heights += gaussian_bump(xx, yy, cx, cy, r, h)
    return heights


def flatten_pads(
    heights: np.ndarray,
    xx: np.ndarray,
    yy: np.ndarray,
    points: list[tuple[float, float]],
    radius: float = 0.45,
) -> np.ndarray:
    """Blend the terrain toward its local mean around start and goal (no spawning on bumps)."""
    heights = heights.copy()
    for px, py in points:
        d = np.hypot(xx - px, yy - py)
        w = np.clip(1.5 - d / radius, 0.0, 1.0)
        level = heights[d < radius].mean()
        heights = (1 - w) * heights + w * level
    return heights


def hand_route(points: list[tuple[float, float]]) -> np.ndarray:
    """Hand-drawn route: resample to 10 cm, smooth the corners, resample to 0.4 m."""
    return resample_polyline(smooth_polyline(resample_polyline(np.array(points), 0.1), 9), 0.4)


def assemble(
    name: str,
    cfg: TerrainConfig,
    seed: int | None,
    heights: np.ndarray,
    labels: np.ndarray,
    waypoints: np.ndarray,
    origin: tuple[float, float],
    hazards: tuple = (),
) -> Course:
    """The ``Course``: start at the first waypoint, heading along the route, goal at the last."""
    heading = waypoints[min(2, len(waypoints) - 1)] - waypoints[0]
    start = (waypoints[0, 0], waypoints[0, 1], float(np.arctan2(heading[1], heading[0])))
    return Course(
        name=name,
        heights=heights,
        labels=labels,
        resolution=cfg.resolution_m,
        origin=origin,
        start=start,
        goal=tuple(waypoints[-1]),
        waypoints=waypoints,
        seed=seed,
        hazards=hazards,
    )
