"""Drivability and reference paths on a course grid (A* over a slope-aware cost)."""

from __future__ import annotations

import heapq

import numpy as np

from ado_gym.terrain.noise import gaussian_blur

#: Steepest terrain (rad) the reference path may cross, measured on the height
#: field averaged over the vehicle footprint. The crawler climbs about 30 deg
#: in the simulator; the margin leaves room for approach angles and boulders.
MAX_PATH_SLOPE = np.deg2rad(24.0)
#: Terrain within this distance (m) of the grid edge is not used by paths.
EDGE_MARGIN = 0.35
#: Footprint smoothing for drivability (m): about half the wheelbase.
FOOTPRINT_SIGMA = 0.12


def footprint_slope(heights: np.ndarray, resolution: float) -> np.ndarray:
    """(ny, nx) slope angle (rad) of the height field averaged over the vehicle footprint."""
    smooth = gaussian_blur(heights, FOOTPRINT_SIGMA / resolution)
    gy, gx = np.gradient(smooth, resolution)
    return np.arctan(np.hypot(gx, gy))


def drivable_mask(heights: np.ndarray, resolution: float) -> np.ndarray:
    """(ny, nx) bool: footprint slope below ``MAX_PATH_SLOPE`` and away from the edges."""
    mask = footprint_slope(heights, resolution) <= MAX_PATH_SLOPE
    edge = int(np.ceil(EDGE_MARGIN / resolution))
    mask[:edge, :] = mask[-edge:, :] = False
    mask[:, :edge] = mask[:, -edge:] = False
    return mask


def astar(
    cost: np.ndarray, start: tuple[int, int], goal: tuple[int, int]
) -> list[tuple[int, int]] | None:
    """Shortest 8-connected path on a grid of per-cell traversal costs.

    Args:
        cost: (ny, nx) cost per unit length, ``inf`` where blocked; >= 1 elsewhere
            (so the Euclidean heuristic is admissible).
        start, goal: (iy, ix) cells.

    Returns:
        The cells from start to goal, or None when the goal is unreachable.
    """
    ny, nx = cost.shape
    if not (np.isfinite(cost[start]) and np.isfinite(cost[goal])):
        return None
    moves = [
        (dy, dx, float(np.hypot(dy, dx))) for dy in (-1, 0, 1) for dx in (-1, 0, 1) if dy or dx
    ]
    gy, gx = goal
    best = np.full(cost.shape, np.inf)
    parent = np.full(cost.shape + (2,), -1, dtype=np.int64)
    best[start] = 0.0
    frontier = [(float(np.hypot(start[0] - gy, start[1] - gx)), 0.0, start)]
    while frontier:
        _, g, cell = heapq.heappop(frontier)
        if cell == goal:
            path = [cell]
            while path[-1] != start:
                path.append(tuple(int(v) for v in parent[path[-1]]))
            return path[::-1]
        if g > best[cell]:
            continue
        cy, cx = cell
        for dy, dx, step in moves:
            y, x = cy + dy, cx + dx
            if not (0 <= y < ny and 0 <= x < nx):
                continue
            c = cost[y, x]
            if not np.isfinite(c):
                continue
            ng = g + step * 0.5 * (c + cost[cy, cx])
            if ng < best[y, x]:
                best[y, x] = ng
                parent[y, x] = cy, cx
                heapq.heappush(frontier, (ng + float(np.hypot(y - gy, x - gx)), ng, (y, x)))
    return None


def resample_polyline(points: np.ndarray, spacing: float) -> np.ndarray:
    """Resample an (N, 2) polyline at equal arc-length ``spacing`` (m), keeping both ends."""
    points = np.asarray(points, dtype=np.float64)
    seg = np.linalg.norm(np.diff(points, axis=0), axis=1)
    s = np.concatenate([[0.0], np.cumsum(seg)])
    n = max(2, int(np.ceil(s[-1] / spacing)) + 1)
    t = np.linspace(0.0, s[-1], n)
    return np.stack([np.interp(t, s, points[:, 0]), np.interp(t, s, points[:, 1])], axis=1)


def smooth_polyline(points: np.ndarray, window: int = 5) -> np.ndarray:
    """Moving-average smoothing of an (N, 2) polyline with fixed end points."""
    if len(points) <= 2 or window < 2:
        return points.copy()
    pad = window // 2
    padded = np.concatenate([np.repeat(points[:1], pad, 0), points, np.repeat(points[-1:], pad, 0)])
    kernel = np.ones(window) / window
    out = np.stack([np.convolve(padded[:, i], kernel, mode="valid") for i in range(2)], axis=1)
    out[0], out[-1] = points[0], points[-1]
    return out


def grid_cells(
    points: np.ndarray, origin: tuple[float, float], resolution: float, shape: tuple[int, int]
) -> tuple[np.ndarray, np.ndarray]:
    """(iy, ix) index arrays of the grid cells nearest (N, 2) world ``points`` (m), clipped
    to a grid of ``shape`` whose first cell's centre is at ``origin``."""
    ix = np.clip(np.rint((points[:, 0] - origin[0]) / resolution).astype(int), 0, shape[1] - 1)
    iy = np.clip(np.rint((points[:, 1] - origin[1]) / resolution).astype(int), 0, shape[0] - 1)
    return iy, ix


def traversal_cost(heights: np.ndarray, resolution: float) -> np.ndarray:
    """(ny, nx) cost per metre of the reference path: ``1 + 2 slope / MAX_PATH_SLOPE`` on
    drivable cells (``drivable_mask``), ``inf`` elsewhere."""
    slope = footprint_slope(heights, resolution)
    return np.where(drivable_mask(heights, resolution), 1.0 + 2.0 * slope / MAX_PATH_SLOPE, np.inf)


def straighten_polyline(
    points: np.ndarray,
    cost: np.ndarray,
    resolution: float,
    origin: tuple[float, float],
    tolerance: float = 0.1,
) -> np.ndarray:
    """Line-of-sight shortcuts of an (N, 2) path (m) over ``cost``, a (ny, nx)
    ``traversal_cost`` field (computed once by the caller for all legs of a route).

    A grid search zigzags: A* on an 8-connected grid, even smoothed, leaves jogs of a
    metre across open ground, which a crawler's planner must follow or cut. From each
    kept point this jumps to the farthest later point whose straight segment crosses
    only drivable cells, costs at most ``1 + tolerance`` times the path it replaces (the
    post-smoothing of any-angle planners) and meets no steeper cell than that path does,
    so the route runs straight where the relief allows, bends where the slopes make it
    and never trades a detour for a climb.

    Returns:
        (M, 2) kept points, M <= N, the same first and last point.
    """

    def segment(a: np.ndarray, b: np.ndarray) -> tuple[float, float]:
        """(cost, steepest cell's cost per metre) of the straight segment a -> b."""
        length = float(np.linalg.norm(b - a))
        t = np.linspace(0.0, 1.0, max(2, int(np.ceil(length / resolution)) + 1))[:, None]
        c = cost[grid_cells(a + t * (b - a), origin, resolution, cost.shape)]
        return float(c.mean()) * length, float(c.max())

    points = np.asarray(points, dtype=np.float64)
    steps = np.array([segment(points[i], points[i + 1]) for i in range(len(points) - 1)])
    along = np.concatenate([[0.0], np.cumsum(steps[:, 0])])
    kept, i = [points[0]], 0
    while i < len(points) - 1:
        j = i + 1
        for k in range(i + 2, len(points)):
            c, steepest = segment(points[i], points[k])
            if (
                np.isfinite(c)
                and c <= (1.0 + tolerance) * (along[k] - along[i])
                and steepest <= steps[i:k, 1].max()
            ):
                j = k
        kept.append(points[j])
        i = j
    return np.array(kept)


def plan_reference_path(
    heights: np.ndarray,
    resolution: float,
    origin: tuple[float, float],
    start_xy: tuple[float, float],
    goal_xy: tuple[float, float],
    extra_cost: np.ndarray | None = None,
    stride: int = 2,
    spacing: float = 0.4,
) -> np.ndarray | None:
    """A drivable, smoothed reference path from start to goal, or None.

    A* runs on the grid subsampled by ``stride`` (speed); cost per metre is
    ``1 + 2 slope / MAX_PATH_SLOPE + extra_cost`` on drivable cells.

    Returns:
        (N, 2) waypoints in world coordinates, about ``spacing`` m apart.
    """
    cost = traversal_cost(heights, resolution)
    if extra_cost is not None:
        cost = cost + extra_cost
    cost = cost[::stride, ::stride]
    res = resolution * stride

    def to_cell(xy: tuple[float, float]) -> tuple[int, int]:
        iy = int(round((xy[1] - origin[1]) / res))
        ix = int(round((xy[0] - origin[0]) / res))
        return min(max(iy, 0), cost.shape[0] - 1), min(max(ix, 0), cost.shape[1] - 1)

    cells = astar(cost, to_cell(start_xy), to_cell(goal_xy))
    if cells is None:
        return None
    pts = np.array([(origin[0] + ix * res, origin[1] + iy * res) for iy, ix in cells])
    pts[0], pts[-1] = start_xy, goal_xy
    pts = resample_polyline(pts, 0.1)
    pts = smooth_polyline(pts, window=7)
    return resample_polyline(pts, spacing)


def path_max_slope(
    heights: np.ndarray,
    resolution: float,
    origin: tuple[float, float],
    waypoints: np.ndarray,
) -> float:
    """Steepest footprint slope (rad) met along a polyline, sampled every 5 cm."""
    slope = footprint_slope(heights, resolution)
    pts = resample_polyline(waypoints, 0.05)
    return float(slope[grid_cells(pts, origin, resolution, heights.shape)].max())


def distance_to_polyline(xx: np.ndarray, yy: np.ndarray, line: np.ndarray) -> np.ndarray:
    """(ny, nx) distance (m) from every grid sample to the densely sampled (M, 2) ``line``."""
    pts = np.stack([xx.ravel(), yy.ravel()], axis=-1)
    best = np.full(len(pts), np.inf)
    for i in range(0, len(line), 64):
        chunk = line[i : i + 64]
        d = np.hypot(pts[:, None, 0] - chunk[None, :, 0], pts[:, None, 1] - chunk[None, :, 1])
        best = np.minimum(best, d.min(axis=1))
    return best.reshape(xx.shape)
