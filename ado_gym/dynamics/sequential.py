"""The sequential rollout M2 and M3 share: the bicycle prior plus a learned correction, per step.

Both models predict one step at a time because each step's MLP input is the
previous step's predicted velocity (the paper's "sequential time dependency").
At the planner's size (K = 2000 samples, H = 30 steps) a step is a few dozen
small torch ops on (K,)-sized data, so their count, more than their
arithmetic, sets the cost (about 40 ops per step here, against about 75 when
each quantity was its own (K,) tensor).
The step therefore keeps the state in *row layout*: each quantity is an
(n, K) tensor with the samples along the last axis, so one op updates all of
(x, y), all of (vx, vy, wz) or all of (z, roll, pitch) at once, and the MLP runs
as ``W @ X`` on (features, K) rows, whose inputs are a single ``cat`` of rows.

Per step the head sees, as rows: the body velocities vx, vy (/ v_max) and wz
(/ 2 rad/s), roll and pitch (rad), the step's throttle and steer and the
bicycle's yaw rate for the step (/ 2 rad/s), then, for M3, the terrain features
read at the pose the step starts from. Its output rows 0-2 correct the step's
mean (vx, vy, wz) over the bicycle's steady state (``base.bicycle_motion``
without M1's lags), in units of (v_max, v_max, 2 rad/s); M3's rows 3-5, times
``attitude_scale``, correct the plane fit's z, roll, pitch at the new pose.
"""

from __future__ import annotations

import math
from collections.abc import Callable

import torch
from torch import nn

from ado_gym.config import DynamicsConfig
from ado_gym.dynamics import fused
from ado_gym.dynamics.base import (
    VX,
    VY,
    WZ,
    YAW,
    PlaneFit,
    bicycle_motion,
    body_projections,
    check_rollout_inputs,
    project_points,
)
from ado_gym.dynamics.terrain_map import TerrainMap, grid_sample_points, wrap_angle
from ado_gym.numerics import cached_constants

#: Rows of the step state and control every learned head starts with (see the module doc).
N_STEP_FEATURES = 8


@cached_constants(maxsize=8)
def _phases() -> tuple[torch.Tensor, torch.Tensor]:
    """Phase shifts (rad) that turn one cos call into (cos a, sin a), (2, 1), and into
    (cos a, sin a, -sin a, cos a), (4, 1); per device (``device=``, that of the rows)."""
    return (
        torch.tensor([[0.0], [-math.pi / 2]]),
        torch.tensor([[0.0], [-math.pi / 2], [math.pi / 2], [0.0]]),
    )


#: An MLP as [(weight (out, in), bias (out, 1)), ...]: Linear layers with a ReLU between each two.
Layers = list[tuple[torch.Tensor, torch.Tensor]]


def linear_layers(net: nn.Sequential) -> Layers:
    """The (weight, bias column) pairs of an MLP of Linear layers with a ReLU between each two.

    Raises:
        TypeError: ``net`` is not Linear, ReLU, Linear, ..., Linear with biases.
    """
    mods = list(net)
    shape_ok = len(mods) % 2 == 1 and all(
        isinstance(m, nn.Linear if i % 2 == 0 else nn.ReLU) for i, m in enumerate(mods)
    )
    if not shape_ok or any(m.bias is None for m in mods[::2]):
        raise TypeError(f"expected Linear, ReLU, ..., Linear layers with biases, got {net!r}")
    return [(m.weight, m.bias[:, None]) for m in mods[::2]]


def mlp_rows(layers: Layers, x: torch.Tensor) -> torch.Tensor:
    """The MLP on row-layout inputs: (in, K) -> (out, K).

    Each layer is ``mm`` then an in-place bias add (``addmm`` would first copy the
    broadcast bias into a fresh output), and each ReLU is in place on that fresh
    product; both are valid under autograd, which training needs.
    """
    last = len(layers) - 1
    for i, (weight, bias) in enumerate(layers):
        x = torch.mm(weight, x).add_(bias)
        if i < last:
            x = x.relu_()
    return x


def pose_rows(
    pos: torch.Tensor, yaw: torch.Tensor, ones: torch.Tensor, sin_shift: torch.Tensor
) -> torch.Tensor:
    """``base.pose_basis`` rows (K, 5) = [x, y, cos yaw, sin yaw, 1] from pos (2, K), yaw (K,),
    ones (1, K) and ``_phases()[0]`` on their device."""
    return torch.cat([pos, torch.cos(yaw + sin_shift), ones]).T  # sin a = cos(a - pi / 2)


class FieldReader:
    """A ``read`` for ``sequential_rollout``: a field bilinearly read at fixed body points.

    Calling it maps pose rows (K, 5) (``pose_rows``) to (C * P, K) rows, row ``c * P + p``
    being channel c at point p (point-major reads, so the ``grid_sample`` output is
    already in rows; see ``base.point_projection``). Passing one, rather than a plain
    function, opts the rollout into the fused path (``dynamics.fused``), which reads the
    same field at the same points.

    Args:
        field: (C, ny, nx) values on a grid whose cell [0, 0] is at ``origin`` (world x, y;
            m) with cells of ``resolution`` m.
        points: (P, 2) body-frame (forward, left) read points, m, on the field's device.
        key: ``point_key(points)``, if the caller keeps it (else it is read from ``points``,
            which off the CPU waits for the device).
    """

    def __init__(
        self,
        field: torch.Tensor,
        origin: tuple[float, float],
        resolution: float,
        points: torch.Tensor,
        key: tuple[tuple[float, float], ...] | None = None,
    ) -> None:
        self.field = field
        self.origin = (float(origin[0]), float(origin[1]))
        self.resolution = float(resolution)
        self.points = points
        _, self.projection = body_projections(
            point_key(points) if key is None else key,
            origin,
            self.resolution,
            tuple(field.shape[1:]),
            device=field.device,
        )

    def __call__(self, basis: torch.Tensor) -> torch.Tensor:
        coords = project_points(basis, self.projection)  # (P, K, 2)
        # a view, except for split reads that were padded (see grid_sample_points)
        return grid_sample_points(self.field, coords).reshape(-1, basis.shape[0])


def point_key(points: torch.Tensor) -> tuple[tuple[float, float], ...]:
    """(P, 2) read points as a tuple of (forward, left) floats, m: their projections' cache
    key (``base.body_projections``)."""
    return tuple(map(tuple, points.tolist()))


def sequential_rollout(
    x0: torch.Tensor,
    controls: torch.Tensor,
    terrain: TerrainMap,
    cfg: DynamicsConfig,
    layers: Layers,
    read: Callable[[torch.Tensor], torch.Tensor] | None = None,
    attitude_scale: torch.Tensor | None = None,
) -> torch.Tensor:
    """x0 (K, 12), controls (K, H, 2) -> states (K, H + 1, 12), one model step at a time.

    ``states[:, 0]`` is x0 as given; later steps have yaw wrapped and the unmodelled
    vz, wx, wy zero.

    Where ``fused.available`` allows it (the switch on, numba, CPU float32, no autograd)
    and ``read`` is None or a ``FieldReader``, the steps run fused (``fused``: the same
    equations in float64, stored float32); otherwise, e.g. for a plug-in's own ``read``
    function or in training, eagerly in torch.

    Args:
        layers: the head (``linear_layers``): (N_STEP_FEATURES + R) rows in, 3 rows out
            (6 with ``attitude_scale``).
        read: pose rows (K, 5) (``pose_rows``) -> (R, K) terrain features at those poses
            (a ``FieldReader`` or any function), or None for a head without terrain input.
        attitude_scale: (3, 1) scale of the head's z, roll, pitch rows, or None.
    """
    check_rollout_inputs(x0, controls)
    dt = cfg.dt
    k, horizon = controls.shape[:2]
    plane = PlaneFit(terrain, cfg)
    # The bicycle's steady state (no lags): the head sees its own previous velocity
    # and learns the transients; an x0-anchored lag would make its target depend on
    # the step index, which it does not see.
    # Without lags it is elementwise, so it runs on the controls in step-major
    # layout (H, K, 2): one transposing copy, and the per-step rows for the whole
    # horizon, (H, 3, K), are plain stacks: the bicycle's mean (vx, vy, wz) and the
    # head's control inputs.
    steps = controls.transpose(0, 1).contiguous()
    vx, vy, wz = bicycle_motion(x0, steps, cfg, lagged=False)  # (H, K) each
    bicycle_rows = torch.stack([vx, vy, wz], dim=1)
    control_rows = torch.stack([steps[..., 0], steps[..., 1], 0.5 * wz], dim=1)
    weights = [t for layer in layers for t in layer]
    # exactly a FieldReader: a subclass may read differently from what the kernels do
    if (read is None or type(read) is FieldReader) and fused.available(
        x0, controls, *weights, *(() if read is None else (read.field,))
    ):
        return fused.sequential_rollout(
            x0,
            controls,
            terrain,
            cfg,
            fused.fused_head(
                layers,
                (1.0 / cfg.v_max, 1.0 / cfg.v_max, 0.5),
                *(() if read is None else (len(read.points), read.field.shape[0])),
            ),
            bicycle_rows,
            control_rows,
            *(() if read is None else (read.field, read.origin, read.resolution, read.points)),
            attitude_scale=None if attitude_scale is None else attitude_scale.reshape(3),
        )
    in_scale = x0.new_tensor([[1.0 / cfg.v_max], [1.0 / cfg.v_max], [0.5]])
    out_scale = x0.new_tensor([[cfg.v_max], [cfg.v_max], [2.0]])
    ones = x0.new_ones(1, k)
    sin_shift, rotation = _phases(device=x0.device)
    rows = x0.T
    pos, att, yaw, vel = rows[0:2], rows[2:5], rows[YAW], rows[[VX, VY, WZ]]
    # Without autograd each step writes its rows straight into the output (out=), which
    # saves stacking them at the end (about 1 ms per 2000 x 30 rollout); autograd does
    # not take out=, so training keeps the steps and stacks them once.
    states = x0.new_empty(horizon + 1, 12, k) if not torch.is_grad_enabled() else None
    vels = x0.new_empty(horizon, 3, k) if states is not None else None  # vx, vy, wz
    history = []  # steps 1..H, with autograd
    seen = read(pose_rows(pos, yaw, ones, sin_shift)) if read is not None else None
    for step in range(horizon):
        to_pos, to_att, to_yaw, to_vel = _step_outputs(states, vels, step)
        features = [vel * in_scale, att[1:3], control_rows[step]]
        out = mlp_rows(layers, torch.cat(features if seen is None else [*features, seen]))
        vel = torch.addcmul(bicycle_rows[step], out[:3], out_scale, **to_vel)  # mean vx, vy, wz
        mid = torch.add(yaw, vel[2], alpha=0.5 * dt)  # midpoint-rule heading
        rot = torch.cos(mid + rotation)  # cos, sin, -sin, cos of mid
        pos = torch.add(pos, torch.addcmul(rot[0:2] * vel[0], rot[2:4], vel[1]), alpha=dt, **to_pos)
        yaw = torch.add(yaw, vel[2], alpha=dt, **to_yaw)  # unwrapped; wrapped at the end
        basis = pose_rows(pos, yaw, ones, sin_shift)  # the new pose, shared by both terrain reads
        att = plane.rows(basis, **to_att)
        if attitude_scale is not None:
            att = torch.addcmul(att, out[3:6], attitude_scale, **to_att)
        if states is None:
            history.append((pos, att, yaw, vel))
        if read is not None and step + 1 < horizon:
            seen = read(basis)
    if states is None:
        return _stack_rows(x0, history)
    states[0] = x0.T
    states[1:, 6:8] = vels[:, 0:2]
    states[1:, 8:11] = 0.0
    states[1:, 11] = vels[:, 2]
    wrap_angle(states[1:, 5], out=states[1:, 5])
    return states.permute(2, 0, 1)


def _step_outputs(
    states: torch.Tensor | None, vels: torch.Tensor | None, step: int
) -> tuple[dict, dict, dict, dict]:
    """``out=`` keyword arguments for step ``step``'s pos (2, K), att (3, K), yaw (K,) rows in
    ``states`` (H + 1, 12, K) and its vel rows (3, K) in ``vels`` (H, 3, K); empty without."""
    if states is None:
        return {}, {}, {}, {}
    here = states[step + 1]
    return {"out": here[0:2]}, {"out": here[2:5]}, {"out": here[5]}, {"out": vels[step]}


def _stack_rows(x0: torch.Tensor, history: list) -> torch.Tensor:
    """(K, H + 1, 12): x0 (K, 12), then the per-step (pos, att, yaw, vel) rows, with one copy
    (the autograd path; the same layout as the direct writes of ``sequential_rollout``).

    vz, wx, wy are not modelled by the library and stay zero after x0. The result is a
    permuted view of a (H + 1, 12, K) buffer written contiguously.
    """
    zeros = x0.new_zeros(3, x0.shape[0])
    flat = [x0.T]
    for pos, att, yaw, vel in history:
        flat += [pos, att, yaw[None], vel[0:2], zeros, vel[2:3]]
    out = torch.cat(flat).view(len(history) + 1, 12, x0.shape[0])
    out[1:, 5] = wrap_angle(out[1:, 5])
    return out.permute(2, 0, 1)
