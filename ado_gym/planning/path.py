"""The reference path: a polyline with arc-length progress and cross-track error.

Exact projections (``project``) serve rewards and metrics; for MPPI, which
needs them at K x H points every cycle, ``PathField`` precomputes the same
quantities on a grid once per course so a cost evaluation is one bilinear read.
"""

from __future__ import annotations

import copy

import numpy as np
import torch

from ado_gym.dynamics.terrain_map import bilinear, bilinear_channels
from ado_gym.numerics import is_on
from ado_gym.terrain.paths import resample_polyline


class ReferencePath:
    """Polyline from start to goal.

    Args:
        waypoints: (N, 2) world points, m (N >= 2).
    """

    def __init__(self, waypoints: np.ndarray) -> None:
        pts = np.asarray(waypoints, dtype=np.float64)
        if pts.ndim != 2 or pts.shape[1] != 2 or len(pts) < 2:
            raise ValueError(f"waypoints must be (N >= 2, 2), got {pts.shape}")
        seg = np.diff(pts, axis=0)
        keep = np.concatenate([[True], np.linalg.norm(seg, axis=1) > 1e-9])
        self.points = pts[keep]
        self.seg = np.diff(self.points, axis=0)
        self.seg_len = np.linalg.norm(self.seg, axis=1)
        self.s = np.concatenate([[0.0], np.cumsum(self.seg_len)])  # arc length at vertices

    @property
    def length(self) -> float:
        """Total arc length, m."""
        return float(self.s[-1])

    @property
    def goal(self) -> np.ndarray:
        return self.points[-1]

    def project(
        self, xy: np.ndarray, s_min: float | None = None, s_max: float | None = None
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Nearest point on the path for world points (..., 2).

        Args:
            s_min, s_max: restrict the search to the part of the path between these arc
                lengths (m). Tracking progress needs this: on a path that folds back on
                itself (the testbed's U) the globally nearest point can be far ahead.

        Returns:
            progress: arc length of the nearest point (m), (...).
            cross_track: signed distance (m, positive = left of the path), (...).
            tangent: path heading at the nearest point (rad), (...).
        """
        xy = np.asarray(xy, dtype=np.float64)
        flat = xy.reshape(-1, 2)
        rel = flat[:, None, :] - self.points[None, :-1, :]  # (M, S, 2)
        t = np.clip((rel * self.seg).sum(-1) / self.seg_len**2, 0.0, 1.0)  # (M, S)
        foot = self.points[None, :-1] + t[..., None] * self.seg
        d = np.linalg.norm(flat[:, None] - foot, axis=-1)
        if s_min is not None or s_max is not None:
            lo = -np.inf if s_min is None else s_min
            hi = np.inf if s_max is None else s_max
            outside = (self.s[1:] < lo) | (self.s[:-1] > hi)  # segment off range
            if outside.all():
                outside[np.argmin(np.abs(self.s[:-1] - np.clip(lo, 0, self.length)))] = False
            d = np.where(outside[None, :], np.inf, d)
        j = np.argmin(d, axis=1)
        rows = np.arange(len(flat))
        seg = self.seg[j]
        cross = seg[:, 0] * rel[rows, j, 1] - seg[:, 1] * rel[rows, j, 0]
        sign = np.where(cross >= 0, 1.0, -1.0)
        progress = self.s[j] + t[rows, j] * self.seg_len[j]
        tangent = np.arctan2(seg[:, 1], seg[:, 0])
        shape = xy.shape[:-1]
        return (progress.reshape(shape), (sign * d[rows, j]).reshape(shape), tangent.reshape(shape))

    def point_at(self, progress: float) -> np.ndarray:
        """World point (2,) at arc length ``progress`` (clamped to the path)."""
        s = float(np.clip(progress, 0.0, self.length))
        return np.array(
            [np.interp(s, self.s, self.points[:, 0]), np.interp(s, self.s, self.points[:, 1])]
        )


class PathField:
    """``ReferencePath.project`` sampled on a grid, for batched costs in torch.

    Channels: distance to the path (m, unsigned), progress (m), cos and sin of
    the path tangent. Grid cell size ``resolution`` (m) over ``extent``. Built on the CPU;
    ``to`` gives the field on another device.
    """

    def __init__(
        self,
        path: ReferencePath,
        extent: tuple[float, float, float, float],
        resolution: float = 0.1,
    ) -> None:
        xmin, xmax, ymin, ymax = extent
        xs = np.arange(xmin, xmax + 1e-9, resolution)
        ys = np.arange(ymin, ymax + 1e-9, resolution)
        xx, yy = np.meshgrid(xs, ys)
        pts = np.stack([xx, yy], -1)
        # smooth the tangent by projecting onto a densely resampled copy
        dense = ReferencePath(resample_polyline(path.points, 0.05))
        progress, cross, tangent = dense.project(pts)
        self.path = path
        self.origin = (float(xs[0]), float(ys[0]))
        self.resolution = float(resolution)
        self.field = torch.from_numpy(
            np.stack([np.abs(cross), progress, np.cos(tangent), np.sin(tangent)]).astype(np.float32)
        )

    @property
    def device(self) -> torch.device:
        """Where the field's tensor is (and the samples it returns)."""
        return self.field.device

    def to(self, device) -> PathField:
        """The field on ``device`` (a torch device or its name): itself if it is there, else
        a copy sharing the path (the grid is projected once, on the CPU)."""
        if is_on(self.field, device):
            return self
        moved = copy.copy(self)
        moved.field = self.field.to(device)
        return moved

    def sample(self, xy: torch.Tensor) -> torch.Tensor:
        """(..., 2) world points -> (..., 4): distance, progress, cos and sin of the tangent."""

        return bilinear(self.field, self.origin, self.resolution, xy)

    def sample_channels(self, xy: torch.Tensor) -> torch.Tensor:
        """``sample`` with the channels first: (4, ...), each contiguous."""

        return bilinear_channels(self.field, self.origin, self.resolution, xy)
