"""Fused rollouts of M2 and M3: the per-step glue of the sequential rollout as compiled loops.

At the planner's size (K = 2000, H = 30) the eager sequential rollout
(``sequential.sequential_rollout``) spends most of its time outside its matrix products:
dozens of small tensor ops per step, batched matmuls that compute the terrain read
points, and ``grid_sample`` calls (issue 36). Here each step is the head's GEMMs in torch
(MKL) plus one call of a numba kernel that does all the rest for every sample in one
pass: integrate the step, read the heights under the four wheels, fit the plane, read the
terrain features at the body points, and write the next step's MLP input. Above
``SPLIT_SAMPLES`` samples, with two or more torch threads, each kernel call runs in two
halves on two threads. M1 stays eager: its horizon-parallel torch formulation runs its
transcendentals vectorised, and a scalar loop measured slower (``docs/models.md``).

The kernels compute in float64 (the terrain features' interpolation in float32, as
``grid_sample`` does) and store float32, so their values differ from the eager rollouts in
the last bits (the same equations, rounded differently; below 2e-6 over 2000 x 30). They
are used only where ``available`` allows it: the switch ``numerics.FAST_ROLLOUTS``, numba
importable, CPU float32 tensors, no autograd recording. Compiled code is cached on disk by
numba (``cache=True``, in this module's ``__pycache__``, or numba's user cache directory
where that is read-only), so only the first process after an install or a change of this
file compiles (a few seconds); later processes load the cached kernels.

Bilinear reads follow ``grid_sample(..., align_corners=True, padding_mode="border")``:
the point in cell units is clamped to the grid, then interpolated between its four
neighbours.
"""

from __future__ import annotations

import math
import os
from concurrent.futures import ThreadPoolExecutor

import numpy as np
import torch

from ado_gym import numerics
from ado_gym.config import DynamicsConfig
from ado_gym.dynamics.terrain_map import TerrainMap
from ado_gym.numerics import recorded_by_autograd

try:  # optional: without numba the eager rollouts run (numerics.fast_rollouts)
    import numba

    njit = numba.njit(cache=True, nogil=True, error_model="numpy")
    # The helpers are inlined into the kernels in numba's own IR: called, each took its
    # arrays as structs and ``_features`` made an array view per read, and the step
    # kernel took 1.4x (M3) and 1.6x (M2) as long (docs/models.md). The same bits.
    inline = numba.njit(cache=True, nogil=True, error_model="numpy", inline="always")
    HAVE_NUMBA = True
except ImportError:  # pragma: no cover - exercised only where numba is missing
    HAVE_NUMBA = False

    def njit(fn):
        return fn

    inline = njit


@inline
def _bilinear(field, iy_max, ix_max, px, py, c):
    """Channel ``c`` of ``field`` (ny, nx, C) at cell coordinates (px, py), border-clamped."""
    px = min(max(px, 0.0), ix_max)
    py = min(max(py, 0.0), iy_max)
    x0 = int(math.floor(px))
    y0 = int(math.floor(py))
    x1 = min(x0 + 1, int(ix_max))
    y1 = min(y0 + 1, int(iy_max))
    fx = px - x0
    fy = py - y0
    top = field[y0, x0, c] * (1.0 - fx) + field[y0, x1, c] * fx
    bottom = field[y1, x0, c] * (1.0 - fx) + field[y1, x1, c] * fx
    return top * (1.0 - fy) + bottom * fy


@inline
def _wheel_height(heights, grid, x, y, cy, sy, f, left):
    """Height (m) under the body point (forward f, left; m) of pose (x, y, cos yaw, sin yaw)."""
    px = (x + cy * f - sy * left - grid[0]) * grid[2]
    py = (y + sy * f + cy * left - grid[1]) * grid[2]
    return _bilinear(heights, grid[3], grid[4], px, py, 0)


@inline
def _plane(heights, grid, wheels, ride, x, y, cy, sy):
    """z (m), roll, pitch (rad) of the chassis at pose (x, y, cos yaw, sin yaw) (``PlaneFit``).

    grid: (origin x, origin y, 1 / resolution, ny - 1, nx - 1). wheels: (4, 2) body points
    fl, fr, rl, rr (forward, left), m; their half wheelbase and half track give the fit.
    """
    f, left = wheels[0, 0], wheels[0, 1]  # the wheels are symmetric: (+-f, +-left)
    h0 = _wheel_height(heights, grid, x, y, cy, sy, f, left)
    h1 = _wheel_height(heights, grid, x, y, cy, sy, f, -left)
    h2 = _wheel_height(heights, grid, x, y, cy, sy, -f, left)
    h3 = _wheel_height(heights, grid, x, y, cy, sy, -f, -left)
    a = 0.25 * (h0 + h1 + h2 + h3)
    b = (h0 + h1 - h2 - h3) / (4.0 * f)  # slope along forward
    c = (h0 - h1 + h2 - h3) / (4.0 * left)  # slope along left
    z = a + ride / math.sqrt(1.0 + b * b + c * c)
    roll = math.atan(c / math.sqrt(1.0 + b * b))
    return z, roll, -math.atan(b)


@inline
def _features(states, step, k, control, feat, field, fgrid, points, cy, sy):
    """Write sample k's head input for step ``step`` into row k of ``feat`` (K, F + 1); cy,
    sy: the cosine and sine of the step's start yaw (already at hand where this is called).

    Columns: vx, vy, wz, roll, pitch, the step's three control rows, the field's channels
    at ``points`` (column 8 + p * C + c, point-major), then the bias column of ones (set
    once by the caller). The velocities are written unscaled: ``fused_head`` scales the
    first layer's weights instead.
    """
    feat[k, 0] = states[step, 6, k]
    feat[k, 1] = states[step, 7, k]
    feat[k, 2] = states[step, 11, k]
    feat[k, 3] = states[step, 3, k]
    feat[k, 4] = states[step, 4, k]
    for r in range(3):
        feat[k, 5 + r] = control[step, r, k]
    n_points = points.shape[0]
    if n_points > 0:
        x, y = states[step, 0, k], states[step, 1, k]
        n_channels = field.shape[2]
        for p in range(n_points):
            f, left = points[p, 0], points[p, 1]
            px = (x + cy * f - sy * left - fgrid[0]) * fgrid[2]
            py = (y + sy * f + cy * left - fgrid[1]) * fgrid[2]
            px = min(max(px, 0.0), fgrid[4])
            py = min(max(py, 0.0), fgrid[3])
            x0, y0 = int(math.floor(px)), int(math.floor(py))
            x1, y1 = min(x0 + 1, int(fgrid[4])), min(y0 + 1, int(fgrid[3]))
            fx, fy = px - x0, py - y0
            w00, w01 = (1.0 - fx) * (1.0 - fy), fx * (1.0 - fy)
            w10, w11 = (1.0 - fx) * fy, fx * fy
            # point-major columns (the weights' columns are permuted to match): the
            # channels of a point are contiguous in both the field and the row, so this
            # loop compiles to vector loads, multiply-adds and stores
            base = 8 + p * n_channels
            f00, f01, f10, f11 = field[y0, x0], field[y0, x1], field[y1, x0], field[y1, x1]
            w00, w01 = np.float32(w00), np.float32(w01)
            w10, w11 = np.float32(w10), np.float32(w11)
            row = feat[k]
            for c in range(n_channels):
                row[base + c] = f00[c] * w00 + f01[c] * w01 + f10[c] * w10 + f11[c] * w11


@njit
def _start(states, control, feat, field, fgrid, points, k0, k1):
    """Step 0's head input for samples k0..k1 - 1 (``_features`` at the start states)."""
    for k in range(k0, k1):
        yaw = states[0, 5, k]
        _features(states, 0, k, control, feat, field, fgrid, points, math.cos(yaw), math.sin(yaw))


@njit
def _advance(
    out, step, bicycle, control, states, feat, heights, hgrid, wheels, field, fgrid, points,
    params, att_scale, k0, k1,
):  # fmt: skip
    """Integrate step ``step`` for samples k0..k1 - 1 from the head's output ``out`` (3 or 6, K).

    Writes states[step + 1] (12, K), yaw unwrapped, and, unless it is the last step, the
    next step's head input ``feat``. params: (dt, ride height, v_max).
    """
    dt, ride, v_max = params[0], params[1], params[2]
    horizon = bicycle.shape[0]
    corrects_attitude = out.shape[0] == 6
    for k in range(k0, k1):
        vx = bicycle[step, 0, k] + out[0, k] * v_max
        vy = bicycle[step, 1, k] + out[1, k] * v_max
        wz = bicycle[step, 2, k] + out[2, k] * 2.0
        yaw = states[step, 5, k]
        mid = yaw + 0.5 * dt * wz  # midpoint-rule heading
        cm, sm = math.cos(mid), math.sin(mid)
        x = states[step, 0, k] + dt * (cm * vx - sm * vy)
        y = states[step, 1, k] + dt * (sm * vx + cm * vy)
        yaw = yaw + dt * wz
        cy, sy = math.cos(yaw), math.sin(yaw)
        z, roll, pitch = _plane(heights, hgrid, wheels, ride, x, y, cy, sy)
        if corrects_attitude:
            z += out[3, k] * att_scale[0]
            roll += out[4, k] * att_scale[1]
            pitch += out[5, k] * att_scale[2]
        nxt = step + 1
        states[nxt, 0, k], states[nxt, 1, k], states[nxt, 2, k] = x, y, z
        states[nxt, 3, k], states[nxt, 4, k], states[nxt, 5, k] = roll, pitch, yaw
        states[nxt, 6, k], states[nxt, 7, k], states[nxt, 11, k] = vx, vy, wz
        states[nxt, 8, k] = 0.0
        states[nxt, 9, k] = 0.0
        states[nxt, 10, k] = 0.0
        if nxt < horizon:
            _features(states, nxt, k, control, feat, field, fgrid, points, cy, sy)


@inline
def _wrapped(a):
    """a wrapped to [-pi, pi) (``terrain_map.wrap_angle``), by floor rather than ``%``:
    Python's float modulo compiles to ``fmod`` plus sign fix-ups, which cost more."""
    return a - 2.0 * math.pi * math.floor((a + math.pi) / (2.0 * math.pi))


@njit
def _wrap_yaw(states, k0, k1):
    """Wrap states[1:, 5, k0:k1] to [-pi, pi) in place (``terrain_map.wrap_angle``)."""
    for s in range(1, states.shape[0]):
        for k in range(k0, k1):
            states[s, 5, k] = _wrapped(states[s, 5, k])


#: Rollouts of at least this many samples run their kernels in two halves, one on a helper
#: thread, when torch has two or more intra-op threads (the kernels release the GIL); below
#: it the hand-off (tens of us per kernel call) costs more than the half saves.
SPLIT_SAMPLES = 512
_pool: ThreadPoolExecutor | None = None


def _forget_pool() -> None:
    """After a fork the child has no helper thread: drop the pool, the child makes its own."""
    global _pool
    _pool = None


os.register_at_fork(after_in_child=_forget_pool)


def _run_split(kernel, n_samples: int, *args) -> None:
    """``kernel(*args, k0, k1)`` over samples 0..n_samples - 1, in two halves on two threads
    where ``SPLIT_SAMPLES`` and torch's thread count allow it, else in one call. Each sample
    is computed alone, so the result is the same bit for bit either way."""
    global _pool
    if n_samples < SPLIT_SAMPLES or torch.get_num_threads() < 2:
        kernel(*args, 0, n_samples)
        return
    if _pool is None:
        _pool = ThreadPoolExecutor(max_workers=1, thread_name_prefix="ado-gym-fused")
    half = n_samples // 2
    other = _pool.submit(kernel, *args, half, n_samples)
    kernel(*args, 0, half)
    other.result()


def available(*tensors: torch.Tensor) -> bool:
    """Whether the fused rollouts apply to ``tensors`` (the inputs and the head's weights).

    The one place that reads the switch ``numerics.FAST_ROLLOUTS``; also needs numba, CPU
    float32 tensors, and no autograd recording (training differentiates the eager path).
    """
    return (
        numerics.FAST_ROLLOUTS
        and HAVE_NUMBA
        and all(t.device.type == "cpu" and t.dtype == torch.float32 for t in tensors)
        and not recorded_by_autograd(*tensors)
    )


def _grid(origin: tuple[float, float], resolution: float, shape: tuple[int, int]) -> np.ndarray:
    """(origin x, origin y, 1 / resolution, ny - 1, nx - 1) of a grid: world (x, y) of cell
    [0, 0] (m), cell size (m), (ny, nx)."""
    return np.array([origin[0], origin[1], 1.0 / resolution, shape[0] - 1, shape[1] - 1])


def _wheels(cfg: DynamicsConfig) -> np.ndarray:
    """(4, 2) fl, fr, rl, rr body points (forward, left), m (``base.wheel_offsets``)."""
    a, b = cfg.wheelbase / 2, cfg.track / 2
    return np.array([[a, b], [a, -b], [-a, b], [-a, -b]])


def _heights(terrain: TerrainMap) -> np.ndarray:
    """The map's heights as a (ny, nx, 1) float32 array (a view of the tensor)."""
    return terrain.heights.detach().numpy()[:, :, None]


def fused_head(
    layers, in_scale: tuple[float, float, float], n_points: int = 0, n_channels: int = 0
) -> list[torch.Tensor]:
    """The head's layers as bias-augmented weights: the first for sample-major inputs, the
    others for row inputs (``sequential_rollout`` says why).

    The first layer is a contiguous (in + 1, out + 1) matrix, ``x (K, in + 1) @ it`` on
    inputs whose last column is 1; each later layer i is a contiguous (out + 1, in + 1)
    matrix (out for the last), ``it @ h`` on (in + 1, K) rows. Every layer but the last
    gets an extra output that is always 1 (weight 0, bias 1), so the next layer's bias
    rides on it and each layer is one ``mm`` (a ReLU keeps the 1).
    The first layer's velocity rows take the input scaling ``in_scale`` (1 / v_max,
    1 / v_max, 1 / 2), as ``_features`` writes the velocities unscaled, and its terrain rows
    are reordered from channel-major (``8 + c * P + p``, the eager order) to the point-major
    order ``_features`` writes (``8 + p * C + c``).
    """
    out = []
    last = len(layers) - 1
    for i, (weight, bias) in enumerate(layers):
        w = torch.cat([weight.detach(), bias.detach()], dim=1)
        dev = {"device": w.device}  # explicit: nothing here depends on the default device
        if i == 0:
            w[:, :3] *= torch.tensor(in_scale, **dev)
            if n_points:
                p, c = torch.meshgrid(
                    torch.arange(n_points, **dev), torch.arange(n_channels, **dev), indexing="ij"
                )
                terrain_cols = (8 + c * n_points + p).reshape(-1)  # new column j <- old one
                order = torch.cat(
                    [
                        torch.arange(8, **dev),
                        terrain_cols,
                        torch.arange(8 + terrain_cols.numel(), w.shape[1], **dev),
                    ]
                )
                w = w[:, order]
        if i < last:
            ones = torch.zeros(1, w.shape[1], **dev)
            ones[0, -1] = 1.0
            w = torch.cat([w, ones])
        out.append((w.T if i == 0 else w).contiguous())
    return out


def sequential_rollout(
    x0: torch.Tensor,
    controls: torch.Tensor,
    terrain: TerrainMap,
    cfg: DynamicsConfig,
    weights: list[torch.Tensor],
    bicycle_rows: torch.Tensor,
    control_rows: torch.Tensor,
    field: torch.Tensor | None = None,
    field_origin: tuple[float, float] = (0.0, 0.0),
    field_resolution: float = 0.0,
    points: torch.Tensor | None = None,
    attitude_scale: torch.Tensor | None = None,
) -> torch.Tensor:
    """M2's and M3's rollout, fused (``sequential.sequential_rollout`` decides when).

    Args:
        weights: ``fused_head`` of the head (for ``len(points)`` points and the field's
            channels), the velocity inputs' scaling folded in.
        bicycle_rows, control_rows: (H, 3, K) per-step bicycle velocities and control rows.
        field: (C, ny, nx) terrain features read at ``points`` (P, 2) body points (m), on a
            grid of ``field_resolution`` m cells with cell [0, 0] at ``field_origin`` (world
            x, y; m), or None (``sequential.FieldReader`` holds them).
        attitude_scale: (3,) scale of the head's z, roll, pitch rows, or None.

    Returns:
        (K, H + 1, 12), a permuted view of a step-major (H + 1, 12, K) buffer.
    """
    k, horizon = controls.shape[:2]
    dev = {"device": x0.device}  # the CPU (``available``), named: not the default device
    states = torch.empty(horizon + 1, 12, k, **dev)
    states[0] = x0.T
    if field is None:
        field_np = np.zeros((1, 1, 1), np.float32)
        fgrid, points_np = np.zeros(5), np.zeros((0, 2))
    else:
        field_np = field.detach().permute(1, 2, 0).contiguous().numpy()  # (ny, nx, C)
        fgrid = _grid(field_origin, field_resolution, tuple(field.shape[1:]))
        points_np = points.detach().double().numpy()
    n_in = weights[0].shape[0]
    feat = torch.empty(k, n_in, **dev)  # sample-major: each sample's features contiguous
    feat[:, -1] = 1.0
    # The kernels write each sample's features contiguously (their terrain reads become
    # vector ops), so the first product takes (K, F + 1) inputs; the later ones run on
    # (n, K) rows, the faster layout for MKL at these shapes (a narrow last layer on
    # sample-major inputs took about twice as long), and their output rows are what
    # _advance reads.
    hidden = [torch.empty(k, weights[0].shape[1], **dev)]
    hidden += [torch.empty(w.shape[0], k, **dev) for w in weights[1:]]
    states_np, feat_np = states.numpy(), feat.numpy()
    bicycle_np = bicycle_rows.detach().contiguous().numpy()
    control_np = control_rows.detach().contiguous().numpy()
    heights, hgrid = _heights(terrain), _grid(terrain.origin, terrain.resolution, terrain.shape)
    wheels = _wheels(cfg)
    params = np.array([cfg.dt, cfg.ride_height, cfg.v_max])
    att = np.zeros(3) if attitude_scale is None else attitude_scale.detach().double().numpy()
    _run_split(_start, k, states_np, control_np, feat_np, field_np, fgrid, points_np)
    for step in range(horizon):
        x = torch.mm(feat, weights[0], out=hidden[0]).T  # a view mm reads without a copy
        for w, h in zip(weights[1:], hidden[1:], strict=True):
            x = torch.mm(w, x.relu_(), out=h)  # the ReLU of the layer before
        _run_split(
            _advance, k, x.numpy(), step, bicycle_np, control_np, states_np, feat_np,
            heights, hgrid, wheels, field_np, fgrid, points_np, params, att,
        )  # fmt: skip
    _run_split(_wrap_yaw, k, states_np)
    return states.permute(2, 0, 1)
