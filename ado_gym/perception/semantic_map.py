"""``SemanticMap``: a world-fixed grid of terrain-cluster probabilities.

Grid convention (like ``terrain.Course``, but with cells instead of samples):
cell ``[iy, ix]`` covers world ``x in [xmin + ix * res, xmin + (ix + 1) * res)``
and ``y in [ymin + iy * res, ymin + (iy + 1) * res)``; the first axis runs
along +y. The grid covers the whole ``extent`` including its max edges.

Every cell starts uniform, ``1 / K`` for every cluster, with a confidence
count of 0: an unseen cell means "no knowledge", not "an even mix of
terrains". ``observed`` tells the two apart.

Each update is a running weighted average per cell: the points of one frame
that land in a cell are first averaged into a single observation ``q`` with
weight ``w`` (the mean of their weights, so one frame counts at most once per
cell however many pixels hit it), then ``p <- (c p + w q) / (c + w)`` and
``c <- min(c + w, max_count)``. Capping the count keeps the map responsive:
the last ``max_count`` observations dominate, and those are the near, sharp
views the vehicle gets as it approaches a cell.
"""

from __future__ import annotations

import math

import numpy as np


class SemanticMap:
    """Cluster probabilities P(k) per ground cell.

    Args:
        extent: (xmin, xmax, ymin, ymax) world area to cover, m (``Course.extent``).
        resolution: cell side, m.
        k: number of clusters K.
        max_count: cap of the per-cell confidence count (observations' worth).

    Attributes:
        probs: (ny, nx, K) float64 cluster probabilities, rows sum to 1.
        count: (ny, nx) float64 confidence (sum of observation weights, capped).
    """

    def __init__(
        self,
        extent: tuple[float, float, float, float],
        resolution: float = 0.1,
        k: int = 5,
        max_count: float = 20.0,
    ) -> None:
        xmin, xmax, ymin, ymax = (float(v) for v in extent)
        if not (math.isfinite(xmin + xmax + ymin + ymax) and xmax > xmin and ymax > ymin):
            raise ValueError(
                f"extent must be finite (xmin, xmax, ymin, ymax) with max > min, got {extent}"
            )
        if not resolution > 0:
            raise ValueError(f"resolution must be > 0 m, got {resolution}")
        if int(k) < 1:
            raise ValueError(f"k must be >= 1, got {k}")
        if not max_count > 0:
            raise ValueError(f"max_count must be > 0, got {max_count}")
        self.extent = (xmin, xmax, ymin, ymax)
        self.resolution = float(resolution)
        self.k = int(k)
        self.max_count = float(max_count)
        # floor + 1 so points exactly on the max edge still fall into a cell.
        self.nx = int(math.floor((xmax - xmin) / self.resolution + 1e-9)) + 1
        self.ny = int(math.floor((ymax - ymin) / self.resolution + 1e-9)) + 1
        self.probs = np.empty((self.ny, self.nx, self.k))
        self.count = np.empty((self.ny, self.nx))
        self.clear()

    @property
    def origin(self) -> tuple[float, float]:
        """World (x, y) of the lower-left corner of cell [0, 0], m."""
        return self.extent[0], self.extent[2]

    @property
    def shape(self) -> tuple[int, int]:
        """(ny, nx) cells."""
        return self.ny, self.nx

    def clear(self) -> None:
        """Forget everything: all cells uniform with zero confidence."""
        self.probs.fill(1.0 / self.k)
        self.count.fill(0.0)

    def get_state(self) -> dict:
        """Copies of ``probs`` (ny, nx, K) and ``count`` (ny, nx)."""
        return {"probs": self.probs.copy(), "count": self.count.copy()}

    def set_state(self, state: dict) -> None:
        """Back to a ``get_state`` reading of a map of the same grid and K."""
        self.probs[...] = state["probs"]
        self.count[...] = state["count"]

    def cell_index(self, xy: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Cell of world points (..., 2) -> ``(iy, ix, inside)``, indices clipped to the grid."""
        xy = np.asarray(xy, dtype=np.float64)
        fx = np.floor((xy[..., 0] - self.extent[0]) / self.resolution)
        fy = np.floor((xy[..., 1] - self.extent[2]) / self.resolution)
        inside = (fx >= 0) & (fx < self.nx) & (fy >= 0) & (fy < self.ny)
        ix = np.clip(np.nan_to_num(fx, nan=-1), 0, self.nx - 1).astype(np.int64)
        iy = np.clip(np.nan_to_num(fy, nan=-1), 0, self.ny - 1).astype(np.int64)
        return iy, ix, inside

    def update(self, xy: np.ndarray, probs: np.ndarray, weights: np.ndarray | None = None) -> int:
        """Blend observations into the cells they fall in.

        Args:
            xy: (N, 2) world ground points, m. Points outside the grid are ignored.
            probs: (N, K) cluster probabilities of each point (rows sum to 1).
            weights: (N,) observation weights >= 0 (default 1): how much one frame's
                view of a cell counts relative to others.

        Returns:
            The number of cells updated.
        """
        xy = np.asarray(xy, dtype=np.float64).reshape(-1, 2)
        probs = np.asarray(probs, dtype=np.float64)
        if probs.shape != (len(xy), self.k):
            raise ValueError(f"probs must be ({len(xy)}, {self.k}), got {probs.shape}")
        w = np.ones(len(xy)) if weights is None else np.asarray(weights, np.float64).ravel()
        if w.shape != (len(xy),) or (w < 0).any() or not np.isfinite(w).all():
            raise ValueError(f"weights must be ({len(xy)},) finite and >= 0")
        iy, ix, inside = self.cell_index(xy)
        keep = inside & (w > 0)
        if not keep.any():
            return 0
        cell = iy[keep] * self.nx + ix[keep]
        w, probs = w[keep], probs[keep]
        size = self.ny * self.nx
        w_sum = np.bincount(cell, weights=w, minlength=size)
        hits = np.bincount(cell, minlength=size)
        touched = np.flatnonzero(w_sum > 0)
        q = (
            np.stack(
                [
                    np.bincount(cell, weights=w * probs[:, j], minlength=size)[touched]
                    for j in range(self.k)
                ],
                axis=1,
            )
            / w_sum[touched, None]
        )
        w_obs = w_sum[touched] / hits[touched]
        flat_p = self.probs.reshape(size, self.k)
        flat_c = self.count.reshape(size)
        c_old = flat_c[touched]
        c_new = c_old + w_obs
        flat_p[touched] = (c_old[:, None] * flat_p[touched] + w_obs[:, None] * q) / c_new[:, None]
        flat_c[touched] = np.minimum(c_new, self.max_count)
        return int(len(touched))

    def sample(self, xy: np.ndarray, mode: str = "bilinear") -> np.ndarray:
        """Cluster probabilities at world points.

        Args:
            xy: (..., 2) world points, m.
            mode: ``"bilinear"`` (between cell centres, clamped at the border) or
                ``"nearest"`` (the cell holding the point).

        Returns:
            (..., K) probabilities; points outside the grid get the uniform
            "no knowledge" distribution.
        """
        xy = np.asarray(xy, dtype=np.float64)
        if xy.shape[-1:] != (2,):
            raise ValueError(f"xy must be (..., 2), got {xy.shape}")
        iy, ix, inside = self.cell_index(xy)
        if mode == "nearest":
            out = self.probs[iy, ix]
        elif mode == "bilinear":
            fx = np.clip((xy[..., 0] - self.extent[0]) / self.resolution - 0.5, 0, self.nx - 1)
            fy = np.clip((xy[..., 1] - self.extent[2]) / self.resolution - 0.5, 0, self.ny - 1)
            fx, fy = np.nan_to_num(fx), np.nan_to_num(fy)
            x0 = np.minimum(np.floor(fx).astype(np.int64), max(self.nx - 2, 0))
            y0 = np.minimum(np.floor(fy).astype(np.int64), max(self.ny - 2, 0))
            x1, y1 = np.minimum(x0 + 1, self.nx - 1), np.minimum(y0 + 1, self.ny - 1)
            tx, ty = (fx - x0)[..., None], (fy - y0)[..., None]
            p = self.probs
            out = (
                (1 - tx) * (1 - ty) * p[y0, x0]
                + tx * (1 - ty) * p[y0, x1]
                + (1 - tx) * ty * p[y1, x0]
                + tx * ty * p[y1, x1]
            )
        else:
            raise ValueError(f"mode must be 'bilinear' or 'nearest', got {mode!r}")
        return np.where(inside[..., None], out, 1.0 / self.k)

    def observed(self, xy: np.ndarray) -> np.ndarray:
        """(...) bool: whether the cell holding each world point (..., 2) was ever observed."""
        iy, ix, inside = self.cell_index(xy)
        return inside & (self.count[iy, ix] > 0)

    def observed_fraction(self) -> float:
        """Share of cells observed at least once."""
        return float((self.count > 0).mean())

    def channels(self) -> np.ndarray:
        """(K, ny, nx) float32 copy of the probabilities, channel-first like ``TerrainMap``.

        Value ``[:, iy, ix]`` belongs to the cell centre
        ``(xmin + (ix + 0.5) * res, ymin + (iy + 0.5) * res)``.
        """
        return np.ascontiguousarray(self.probs.transpose(2, 0, 1), dtype=np.float32)
