"""``TerrainMap``: the robot's semantic elevation map as torch tensors.

Same grid convention as ``terrain.Course``: ``heights[iy, ix]`` is the height (m)
at world ``(origin_x + ix * resolution, origin_y + iy * resolution)``.
``semantics`` holds per-cell class probabilities (C, ny, nx): one-hot of the
true labels for the privileged map, or what perception projected.
"""

from __future__ import annotations

import math

import torch
import torch.nn.functional as F

from ado_gym.numerics import (
    is_on,
    keep_freed_memory,
    recorded_by_autograd,
    warm_up_vector_math,
)
from ado_gym.terrain.classes import N_CLASSES
from ado_gym.terrain.course import Course

# before any threaded math in this process, and before the planner's first
# allocations (see ado_gym/numerics.py; the malloc tuning is opt-in, ADO_GYM_MALLOC=keep)
warm_up_vector_math()
keep_freed_memory()

#: Reads of at least this many points are split across the intra-op threads (see
#: ``grid_sample_points``); below it the fork/join costs more than it saves.
SPLIT_POINTS = 32768
#: Reads of at least this many points of a field with a multiple of the thread count of
#: channels are split by channel instead. ``grid_sample``'s grain is
#: ``divup(at::internal::GRAIN_SIZE, 4 N)`` = divup(32768, 4 N) batch entries of N points,
#: so with 2 threads its 2 entries run in parallel only from N = 8192 on; below that
#: they would run one after the other.
SPLIT_CHANNEL_POINTS = 8192
#: How every read samples: bilinear, clamped at the border, on the cell centres.
_BILINEAR = {"mode": "bilinear", "padding_mode": "border", "align_corners": True}


def grid_sample_points(field: torch.Tensor, grid: torch.Tensor) -> torch.Tensor:
    """Bilinear, border-clamped ``grid_sample`` of ``field`` (C, ny, nx) at points -> (C, N).

    Args:
        grid: (N, 2) or any (..., 2) ``align_corners=True`` normalised coordinates.

    ``grid_sample`` parallelises over its batch only, so one batch of N points runs
    on one core. Large reads are therefore cut into one part per thread, passed as
    a batch: by channel where the channels divide evenly (the field viewed as
    (threads, C / threads, ny, nx), the points expanded, not copied, and the output
    already in channel order), else by point (the same field expanded, the points
    cut into equal chunks; their outputs are interleaved back with one copy). Each
    value is computed exactly as in one batch, so the values are the same bit for
    bit. Under autograd it does not split: the field's gradient would then be summed
    in a different order (and the planner, which needs the speed, runs without it).
    """
    c = field.shape[0]
    points = grid.reshape(-1, 2)
    n = points.shape[0]
    parts = torch.get_num_threads()
    split = parts >= 2 and n >= SPLIT_CHANNEL_POINTS and not recorded_by_autograd(field, grid)
    if split and c % parts == 0:  # splitting dim 0 is always a view
        out = F.grid_sample(
            field.view(parts, c // parts, *field.shape[1:]),
            points.view(1, n, 1, 2).expand(parts, n, 1, 2),
            **_BILINEAR,
        )
        return out.view(c, n)  # (threads, C / threads, N, 1): channel order
    if not split or n < SPLIT_POINTS:
        out = F.grid_sample(field[None], points.view(1, n, 1, 2), **_BILINEAR)  # (1, C, N, 1)
        return out.view(c, n)
    chunk = -(-n // parts)
    if chunk * parts != n:  # pad to equal chunks; the padding is dropped below
        points = torch.cat([points, points.new_zeros(chunk * parts - n, 2)])
    out = F.grid_sample(
        field[None].expand(parts, -1, -1, -1), points.view(parts, chunk, 1, 2), **_BILINEAR
    )
    return out.view(parts, c, chunk).transpose(0, 1).reshape(c, parts * chunk)[:, :n]


def bilinear(
    field: torch.Tensor, origin: tuple[float, float], resolution: float, xy: torch.Tensor
) -> torch.Tensor:
    """Bilinear lookup of a gridded field at world points, clamped at the border.

    Uses ``grid_sample`` (one fused kernel, see ``grid_sample_points``): on 2 cores it
    reads 240k points in about 0.4 ms, three to five times faster than gathering the
    four corners.

    Args:
        field: (C, ny, nx) values on the grid.
        origin: world (x, y) of cell [0, 0], m.
        resolution: cell size, m.
        xy: (..., 2) world points, m.

    Returns:
        (..., C) interpolated values.
    """
    c = field.shape[0]
    channels = bilinear_channels(field, origin, resolution, xy)
    return channels.reshape(c, -1).T.reshape(*xy.shape[:-1], c)


def bilinear_channels(
    field: torch.Tensor, origin: tuple[float, float], resolution: float, xy: torch.Tensor
) -> torch.Tensor:
    """``bilinear`` with the channels first: (C, ...), each channel contiguous.

    This is ``grid_sample``'s own output layout, so it needs no transposing copy,
    and a caller that uses the channels one by one reads each contiguously.
    """
    c, ny, nx = field.shape
    if xy.shape[-1] != 2:
        raise ValueError(f"xy must be (..., 2) world points, got {tuple(xy.shape)}")
    # x and y apart, then interleaved: ops that broadcast a (2,) tensor over the last axis
    # run element by element, these run vectorised (same float32 ops, same values)
    gx = (xy[..., 0] - origin[0]) * (2.0 / (resolution * (nx - 1))) - 1.0
    gy = (xy[..., 1] - origin[1]) * (2.0 / (resolution * (ny - 1))) - 1.0
    grid = torch.stack([gx.reshape(-1), gy.reshape(-1)], dim=1)
    return grid_sample_points(field, grid).view(c, *xy.shape[:-1])


class TerrainMap:
    """Elevation (+ semantic) grid with batched lookups.

    Args:
        heights: (ny, nx) heights, m.
        origin: world (x, y) of cell [0, 0], m.
        resolution: cell size, m.
        semantics: optional (C, ny, nx) class probabilities per cell.
    """

    def __init__(
        self,
        heights: torch.Tensor,
        origin: tuple[float, float],
        resolution: float,
        semantics: torch.Tensor | None = None,
    ) -> None:
        heights = _float32(heights)
        if heights.ndim != 2 or min(heights.shape) < 2:
            raise ValueError(f"heights must be (ny >= 2, nx >= 2), got {tuple(heights.shape)}")
        if semantics is not None:
            semantics = _float32(semantics)
            if semantics.ndim != 3 or semantics.shape[1:] != heights.shape:
                raise ValueError(
                    f"semantics must be (C, {heights.shape[0]}, "
                    f"{heights.shape[1]}), got {tuple(semantics.shape)}"
                )
        self.heights = heights.contiguous()
        self.semantics = None if semantics is None else semantics.contiguous()
        self.origin = (float(origin[0]), float(origin[1]))
        self.resolution = float(resolution)
        # Bumped whenever the map changes, so models can cache work done per map.
        self.version = 0

    @classmethod
    def from_grids(
        cls,
        heights,
        labels,
        origin: tuple[float, float],
        resolution: float,
        noise_std: float = 0.0,
        generator: torch.Generator | None = None,
    ) -> TerrainMap:
        """From numpy grids: heights (ny, nx) m and labels (ny, nx) class ids (or None).

        The labels become the one-hot semantic layer; ``noise_std`` (m) adds Gaussian
        height noise like a depth sensor's, drawn from ``generator``.
        """
        # numpy grids become CPU tensors (``to`` moves the map)
        h = torch.tensor(heights, dtype=torch.float32, device="cpu")
        if noise_std > 0:
            h = h + noise_std * torch.randn(h.shape, generator=generator, device="cpu")
        semantics = None
        if labels is not None:
            lab = torch.tensor(labels, dtype=torch.int64, device="cpu")
            semantics = F.one_hot(lab, N_CLASSES).permute(2, 0, 1).float()
        return cls(h, origin, resolution, semantics)

    @classmethod
    def from_course(
        cls,
        course: Course,
        noise_std: float = 0.0,
        generator: torch.Generator | None = None,
        semantic: bool = True,
    ) -> TerrainMap:
        """The map of a course (see ``from_grids``); ``semantic`` adds the true labels."""
        return cls.from_grids(
            course.heights,
            course.labels if semantic else None,
            course.origin,
            course.resolution,
            noise_std,
            generator,
        )

    @property
    def device(self) -> torch.device:
        """Where the map's tensors are (and the tensors the models read from it)."""
        return self.heights.device

    def to(self, device) -> TerrainMap:
        """The map on ``device`` (a torch device or its name): itself if it is there, else
        a copy whose version starts at 0 (a map the planner reads is moved once per course;
        models key their caches per map object)."""
        if is_on(self.heights, device):
            return self
        semantics = None if self.semantics is None else self.semantics.to(device)
        return TerrainMap(self.heights.to(device), self.origin, self.resolution, semantics)

    @property
    def shape(self) -> tuple[int, int]:
        return tuple(self.heights.shape)  # type: ignore[return-value]

    def height(self, xy: torch.Tensor) -> torch.Tensor:
        """Heights (m) at world points (..., 2) -> (...)."""
        return bilinear(self.heights[None], self.origin, self.resolution, xy)[..., 0]

    def semantic(self, xy: torch.Tensor) -> torch.Tensor:
        """Class probabilities at world points (..., 2) -> (..., C)."""
        if self.semantics is None:
            raise ValueError("this TerrainMap has no semantic layer")
        return bilinear(self.semantics, self.origin, self.resolution, xy)

    def patches(
        self, xy: torch.Tensor, yaw: torch.Tensor, size: int, resolution: float | None = None
    ) -> torch.Tensor:
        """Local patches rotated into the vehicle's heading.

        Args:
            xy: (B, 2) patch centres, m. yaw: (B,) headings, rad.
            size: patch side in cells. resolution: patch cell size, m (default: the map's).

        Returns:
            (B, 1 + C, size, size): height relative to the patch centre (m), then the
            semantic channels. Patch row i runs along the vehicle's +x (forward),
            column j along its +y (left); the centre is at ((size - 1) / 2, ...).
        """
        res = self.resolution if resolution is None else float(resolution)
        b = xy.shape[0]
        offs = (torch.arange(size, dtype=torch.float32, device=xy.device) - (size - 1) / 2) * res
        fwd, left = torch.meshgrid(offs, offs, indexing="ij")  # (S, S)
        c, s = torch.cos(yaw)[:, None, None], torch.sin(yaw)[:, None, None]
        wx = xy[:, 0, None, None] + c * fwd - s * left
        wy = xy[:, 1, None, None] + s * fwd + c * left
        ny, nx = self.shape
        # grid_sample wants (x, y) in [-1, 1] over the pixel centres (align_corners=True).
        gx = (wx - self.origin[0]) / (self.resolution * (nx - 1)) * 2 - 1
        gy = (wy - self.origin[1]) / (self.resolution * (ny - 1)) * 2 - 1
        grid = torch.stack([gx, gy], dim=-1)
        layers = self.heights[None]
        if self.semantics is not None:
            layers = torch.cat([layers, self.semantics], dim=0)
        out = F.grid_sample(layers[None].expand(b, -1, -1, -1), grid, **_BILINEAR)
        centre = self.height(xy)
        out[:, 0] -= centre[:, None, None]
        return out

    def contains(self, xy: torch.Tensor, margin: float = 0.0) -> torch.Tensor:
        """Whether world points (..., 2) are inside the map shrunk by ``margin`` m."""
        ny, nx = self.shape
        x0, y0 = self.origin
        x1, y1 = x0 + (nx - 1) * self.resolution, y0 + (ny - 1) * self.resolution
        return (
            (xy[..., 0] >= x0 + margin)
            & (xy[..., 0] <= x1 - margin)
            & (xy[..., 1] >= y0 + margin)
            & (xy[..., 1] <= y1 - margin)
        )


def _float32(values) -> torch.Tensor:
    """A float32 tensor of ``values``: a tensor stays on its device, anything else (numpy
    grids, lists) becomes a CPU tensor whatever torch's default device."""
    if isinstance(values, torch.Tensor):
        return values.float()
    return torch.as_tensor(values, dtype=torch.float32, device="cpu")


def wrap_angle(a: torch.Tensor, out: torch.Tensor | None = None) -> torch.Tensor:
    """Angles wrapped to [-pi, pi); ``out``: a tensor of a's shape to write them into (may be
    ``a`` itself; not under autograd)."""
    return torch.sub(torch.remainder(a + math.pi, 2 * math.pi), math.pi, out=out)
