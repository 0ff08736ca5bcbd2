"""The ``Course``: heightfield, semantic labels, start, goal and reference path.

Frames and grid convention (used everywhere in the package):

- World frame: x east, y north, z up, metres. The course is centred on the
  origin, so an 8 m course spans x, y in [-4, 4].
- ``heights[iy, ix]`` is the terrain height (m) at world
  ``(origin[0] + ix * resolution, origin[1] + iy * resolution)``: the first
  array axis runs along +y, the second along +x. Labels use the same indexing.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from ado_gym.terrain.classes import CLASS_NAMES, N_CLASSES


@dataclasses.dataclass(frozen=True, eq=False)
class Course:
    """An off-road course.

    Attributes:
        name: course name (``testbed``, ``flat``, ``rocky``, ``procedural``).
        heights: (n, n) float32, metres, ``heights[iy, ix]``.
        labels: (n, n) uint8 terrain class ids, same indexing.
        resolution: grid spacing, m.
        origin: world (x, y) of sample ``[0, 0]``, m.
        start: (x, y, yaw) of the vehicle at reset; m, m, rad.
        goal: (x, y) of the goal, m.
        waypoints: (N, 2) float64 reference path from start to goal, m.
        goal_radius: the goal counts as reached within this distance, m.
        seed: generator seed for seeded courses, else None.
        hazards: the ``terrain.hazards.Hazard`` records of the hazards written into the
            grids, in route order (empty for courses without placed hazards).
    """

    name: str
    heights: np.ndarray
    labels: np.ndarray
    resolution: float
    origin: tuple[float, float]
    start: tuple[float, float, float]
    goal: tuple[float, float]
    waypoints: np.ndarray
    goal_radius: float = 0.4
    seed: int | None = None
    hazards: tuple = ()

    def __post_init__(self) -> None:
        heights = np.ascontiguousarray(self.heights, dtype=np.float32)
        labels = np.ascontiguousarray(self.labels, dtype=np.uint8)
        waypoints = np.ascontiguousarray(self.waypoints, dtype=np.float64)
        if heights.ndim != 2 or heights.shape != labels.shape:
            raise ValueError(
                f"Course {self.name!r}: heights {heights.shape} and labels {labels.shape} "
                "must be 2-D arrays of the same shape"
            )
        if labels.max(initial=0) >= N_CLASSES:
            raise ValueError(f"Course {self.name!r}: label ids must be < {N_CLASSES}")
        if waypoints.ndim != 2 or waypoints.shape[1] != 2 or len(waypoints) < 2:
            raise ValueError(f"Course {self.name!r}: waypoints must be (N >= 2, 2)")
        for arr in (heights, labels, waypoints):
            arr.setflags(write=False)
        object.__setattr__(self, "heights", heights)
        object.__setattr__(self, "labels", labels)
        object.__setattr__(self, "waypoints", waypoints)
        object.__setattr__(self, "origin", (float(self.origin[0]), float(self.origin[1])))
        object.__setattr__(self, "start", tuple(float(v) for v in self.start))
        object.__setattr__(self, "goal", (float(self.goal[0]), float(self.goal[1])))
        object.__setattr__(self, "hazards", tuple(self.hazards))

    # -- geometry -------------------------------------------------------------------------

    @property
    def shape(self) -> tuple[int, int]:
        """(ny, nx) samples."""
        return self.heights.shape  # type: ignore[return-value]

    @property
    def extent(self) -> tuple[float, float, float, float]:
        """(xmin, xmax, ymin, ymax) of the grid, m."""
        ny, nx = self.shape
        x0, y0 = self.origin
        return (x0, x0 + (nx - 1) * self.resolution, y0, y0 + (ny - 1) * self.resolution)

    def grid_xy(self) -> tuple[np.ndarray, np.ndarray]:
        """World coordinates of every sample: two (ny, nx) arrays ``xx, yy``."""
        ny, nx = self.shape
        xs = self.origin[0] + np.arange(nx) * self.resolution
        ys = self.origin[1] + np.arange(ny) * self.resolution
        return np.meshgrid(xs, ys)

    def contains(self, xy: np.ndarray, margin: float = 0.0) -> np.ndarray:
        """Whether points (..., 2) lie inside the grid shrunk by ``margin`` m."""
        xy = np.asarray(xy, dtype=np.float64)
        xmin, xmax, ymin, ymax = self.extent
        return (
            (xy[..., 0] >= xmin + margin)
            & (xy[..., 0] <= xmax - margin)
            & (xy[..., 1] >= ymin + margin)
            & (xy[..., 1] <= ymax - margin)
        )

    def _fractional_index(self, xy: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        xy = np.asarray(xy, dtype=np.float64)
        ny, nx = self.shape
        fx = np.clip((xy[..., 0] - self.origin[0]) / self.resolution, 0.0, nx - 1.0)
        fy = np.clip((xy[..., 1] - self.origin[1]) / self.resolution, 0.0, ny - 1.0)
        return fx, fy

    def height_at(self, xy: np.ndarray) -> np.ndarray:
        """Bilinear terrain height (m) at world points (..., 2); clamped at the border."""
        fx, fy = self._fractional_index(xy)
        ny, nx = self.shape
        ix = np.minimum(np.floor(fx).astype(np.int64), nx - 2)
        iy = np.minimum(np.floor(fy).astype(np.int64), ny - 2)
        tx, ty = fx - ix, fy - iy
        h = self.heights
        return (
            h[iy, ix] * (1 - tx) * (1 - ty)
            + h[iy, ix + 1] * tx * (1 - ty)
            + h[iy + 1, ix] * (1 - tx) * ty
            + h[iy + 1, ix + 1] * tx * ty
        )

    def label_at(self, xy: np.ndarray) -> np.ndarray:
        """Terrain class id (nearest sample) at world points (..., 2)."""
        fx, fy = self._fractional_index(xy)
        return self.labels[np.rint(fy).astype(np.int64), np.rint(fx).astype(np.int64)]

    def slope(self) -> np.ndarray:
        """(ny, nx) terrain slope angle, rad, from central differences."""
        gy, gx = np.gradient(self.heights.astype(np.float64), self.resolution)
        return np.arctan(np.hypot(gx, gy))

    def path_length(self) -> float:
        """Length of the reference path, m."""
        return float(np.linalg.norm(np.diff(self.waypoints, axis=0), axis=1).sum())

    def class_fractions(self) -> np.ndarray:
        """(N_CLASSES,) share of the grid covered by each class."""
        return np.bincount(self.labels.ravel(), minlength=N_CLASSES) / self.labels.size

    def summary(self) -> dict:
        """JSON-friendly description (used by ``ado-gym courses``)."""

        xmin, xmax, ymin, ymax = self.extent
        return {
            "name": self.name,
            "seed": self.seed,
            "size_m": [xmax - xmin, ymax - ymin],
            "resolution_m": self.resolution,
            "elevation_range_m": float(self.heights.max() - self.heights.min()),
            "path_length_m": round(self.path_length(), 2),
            "classes": dict(
                zip(CLASS_NAMES, self.class_fractions().round(3).tolist(), strict=True)
            ),
            "hazards": [h.as_dict() for h in self.hazards],
        }
