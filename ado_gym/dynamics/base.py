"""The model protocol and the geometry every model shares.

State vector (12): ``x y z roll pitch yaw vx vy vz wx wy wz``: world position
(m) and ZYX Euler angles (rad), body-frame linear (m/s) and angular (rad/s)
velocities. Controls (2): ``throttle, steer`` in [-1, 1].
"""

from __future__ import annotations

import math
from typing import Protocol, runtime_checkable

import torch

from ado_gym.config import DynamicsConfig
from ado_gym.dynamics.terrain_map import TerrainMap, grid_sample_points
from ado_gym.numerics import cached_constants, drop_negligible

STATE_DIM = 12
CONTROL_DIM = 2
#: Names of the state vector's entries, in order (units in the module docstring).
STATE_FIELDS = ("x", "y", "z", "roll", "pitch", "yaw", "vx", "vy", "vz", "wx", "wy", "wz")
#: Index of each entry: ``state[VX]`` is the forward speed (m/s, body frame), ``state[WZ]``
#: the yaw rate (rad/s, body frame).
X, Y, Z, ROLL, PITCH, YAW, VX, VY, VZ, WX, WY, WZ = range(STATE_DIM)


@runtime_checkable
class KinodynamicModel(Protocol):
    """What MPPI and counterfactual replay call: the extension point for models of your own.

    Attributes:
        name: short label, unique in a library (action names, latency tables, logs).
        description: one line on what the model is.
        config: its constants; ``config.dt`` (s) is the model step and must equal the
            planner's ``MPPIConfig.model_dt`` (0.15 s).

    Optional declarations (read with ``getattr``; ``dynamics.library`` checks them):

    - ``latency_ms``: nominal planning time, ms, of one MPPI call at K = 2000, H = 30 on
      the robot's computer (the ``jetson`` latency model; M1-M3 use the paper's figures);
      without it, run with ``latency="profile:PATH"`` from ``ado-gym profile --models``;
    - ``replay_ms``: cost of one counterfactual replay window, ms (default: a tenth of
      ``latency_ms``, about the built-in models' ratio);
    - ``reads_terrain``: True if the rollout reads the terrain classes
      (``terrain.semantics``), as M3 does; every map has heights.
    """

    name: str
    description: str
    config: DynamicsConfig

    def rollout(
        self, x0: torch.Tensor, controls: torch.Tensor, terrain: TerrainMap
    ) -> torch.Tensor:
        """x0 (K, 12), controls (K, H, 2) -> states (K, H + 1, 12); states[:, 0] == x0.

        float32 in and out, finite, inputs not modified (MPPI reuses the controls), called
        under ``torch.inference_mode()``. K and H vary from call to call (planning,
        replay windows, the joint action's budgets).
        """
        ...


def check_rollout_inputs(x0: torch.Tensor, controls: torch.Tensor) -> None:
    """Shape checks shared by every model's ``rollout``.

    Raises:
        ValueError: wrong shapes, naming what was expected.
    """
    if x0.ndim != 2 or x0.shape[1] != STATE_DIM:
        raise ValueError(f"x0 must be (K, {STATE_DIM}), got {tuple(x0.shape)}")
    if controls.ndim != 3 or controls.shape[2] != CONTROL_DIM or controls.shape[0] != x0.shape[0]:
        raise ValueError(
            f"controls must be (K={x0.shape[0]}, H, {CONTROL_DIM}), got {tuple(controls.shape)}"
        )


@cached_constants(maxsize=16)
def _lag_filter(horizon: int, tau: float, dt: float) -> tuple[torch.Tensor, torch.Tensor]:
    """(H, H) matrix A^T and (H,) weights q with ``step means = target @ A^T + start * q``.

    The exact discretisation of ``y' = (target - y) / tau`` under a target held
    over each step: ``y_k = a y_(k-1) + (1 - a) target_k`` at step ends with
    ``a = exp(-dt / tau)``, and step k's mean is ``target_k + m (y_(k-1) - target_k)``
    with ``m = tau / dt (1 - a)``. Both are linear in (targets, start), so the
    whole horizon's means are one matrix product (built in float64, cached per device). The steer
    lag's far weights (a ** gap with a = 0.024) reach 1e-45 and are dropped: see
    ``numerics.drop_negligible``.
    """
    a = math.exp(-dt / tau)
    m = tau / dt * (1 - a)
    k = torch.arange(horizon, dtype=torch.float64)
    gap = k[:, None] - k[None, :]  # i - j
    ends = torch.where(gap >= 0, (1 - a) * a ** gap.clamp(min=0), 0.0)  # y_i from target_j
    means = (1 - m) * torch.eye(horizon, dtype=torch.float64)
    means[1:] += m * ends[:-1]  # m * y_(i-1)
    return drop_negligible(means.T.float()).contiguous(), drop_negligible((m * a**k).float())


def first_order_lag(
    target: torch.Tensor, start: torch.Tensor, tau: float, dt: float
) -> torch.Tensor:
    """Step means of a first-order lag driven by a per-step target, whole horizon at once.

    Args:
        target: (K, H) value each step drives towards. start: (K, 1) value at t = 0.
        tau: time constant, s (0: the value jumps to the target). dt: step, s.

    Returns:
        (K, H) mean of the lagged value over each step.
    """
    if tau == 0:
        return target
    means_t, q = _lag_filter(target.shape[1], float(tau), float(dt), device=target.device)
    return torch.addmm(start * q.to(target.dtype), target, means_t.to(target.dtype))


#: Speed (m/s) below which the curvature in a start state is read as going to zero.
_STOPPED_SPEED = 0.1


def bicycle_motion(
    x0: torch.Tensor,
    controls: torch.Tensor,
    cfg: DynamicsConfig,
    lagged: bool = True,
    out: tuple[torch.Tensor, torch.Tensor, torch.Tensor] | None = None,
) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """The kinematic bicycle's mean body velocities over each step: vx, vy (m/s), wz (rad/s).

    Speed and path curvature follow throttle and steer through first-order lags
    (``cfg.speed_lag``, ``cfg.steer_lag``) from their values in x0. The
    reference point is the chassis origin, midway between the axles, so the
    body slips sideways by ``beta = atan(kappa * wheelbase / 2)`` (the
    kinematic bicycle at its centre; Rajamani, Vehicle Dynamics and Control,
    section 2.2).

    Args:
        x0: (K, 12) start states. controls: (K, H, 2) throttle, steer in [-1, 1].
        lagged: False: the steady state, as if both lags were 0. x0 is then not read,
            and the result is elementwise in the controls: any (..., 2) layout works.
        out: optional (vx, vy, wz) tensors of the result's shape to write into, e.g.
            strided views of a rollout's output (not under autograd).

    Returns:
        Three (K, H) tensors (with ``lagged=False``, of the controls' leading shape).
    """
    speed = controls[..., 0] * cfg.v_max
    slip = torch.tan(controls[..., 1] * cfg.max_steer).mul_(0.5)  # tan(beta) = tan(delta) / 2
    half_base = 0.5 * cfg.wheelbase
    if lagged:
        vx0, vy0, wz0 = x0[:, 6:7], x0[:, 7:8], x0[:, 11:12]
        speed0 = torch.copysign(torch.hypot(vx0, vy0), vx0)
        # tan(beta) = kappa * wheelbase / 2 in x0, from wz = vx * kappa; it tends to 0
        # (straight) as the crawler stops. The lag is linear, so lagging tan(beta)
        # is lagging the curvature.
        slip0 = wz0 * vx0 * half_base / (vx0 * vx0 + _STOPPED_SPEED**2)
        speed = first_order_lag(speed, speed0, cfg.speed_lag, cfg.dt)
        slip = first_order_lag(slip, slip0, cfg.steer_lag, cfg.dt)
    vx_out, vy_out, wz_out = (None, None, None) if out is None else out
    vx = torch.mul(slip.square().add_(1.0).rsqrt_(), speed, out=vx_out)  # speed * cos(beta)
    vy = torch.mul(vx, slip, out=vy_out)  # speed * sin(beta)
    return vx, vy, torch.mul(vy, 1.0 / half_base, out=wz_out)  # wz = vx * kappa


def wheel_offsets(wheelbase: float, track: float, device="cpu") -> torch.Tensor:
    """(4, 2) body-frame (forward, left) wheel contact points: fl, fr, rl, rr (m), on
    ``device``."""
    return torch.tensor(_wheel_points(wheelbase, track), dtype=torch.float32, device=device)


def _wheel_points(wheelbase: float, track: float) -> tuple[tuple[float, float], ...]:
    """``wheel_offsets`` as a tuple (a cache key for ``body_projections``)."""
    a, b = wheelbase / 2, track / 2
    return ((a, b), (a, -b), (-a, b), (-a, -b))


def pose_basis(x: torch.Tensor, y: torch.Tensor, yaw: torch.Tensor) -> torch.Tensor:
    """(N, 5) rows ``[x, y, cos yaw, sin yaw, 1]`` for poses given as tensors of one shape
    (...): x, y in m, yaw in rad; N is their number of elements.

    Any body-frame point of a pose, in any grid's normalised coordinates, is a
    linear function of this row (``grid_projection``), so reading terrain at
    many points of many poses costs one matrix product.
    """
    # stacked in their own shape, so strided views (M1's output rows) are read in place
    ones = x.new_ones(()).expand(x.shape)
    rows = torch.stack([x, y, torch.cos(yaw), torch.sin(yaw), ones]).view(5, -1)
    return rows.T  # a transposed view: matmul takes it without a copy


def grid_projection(
    points: torch.Tensor, origin: tuple[float, float], resolution: float, shape: tuple[int, int]
) -> torch.Tensor:
    """(5, 2P) map from ``pose_basis`` rows to grid_sample coordinates of body points.

    Args:
        points: (P, 2) body-frame (forward, left) offsets, m.
        origin, resolution, shape: the grid (world (x, y) of cell [0, 0], m; m; (ny, nx)).

    Returns:
        M such that ``pose_basis(...) @ M`` is (N, 2P) = [gx_0, gy_0, gx_1, gy_1, ...],
        ``align_corners=True`` normalised coordinates in [-1, 1] over the grid.
    """
    ny, nx = shape
    sx, sy = 2.0 / (resolution * (nx - 1)), 2.0 / (resolution * (ny - 1))
    f, left = points[:, 0].double(), points[:, 1].double()
    zero, one = torch.zeros_like(f), torch.ones_like(f)
    # world x = x + cos * f - sin * l;  world y = y + sin * f + cos * l
    gx = torch.stack([one * sx, zero, f * sx, -left * sx, one * (-origin[0] * sx - 1.0)])
    gy = torch.stack([zero, one * sy, left * sy, f * sy, one * (-origin[1] * sy - 1.0)])
    return torch.stack([gx, gy], dim=2).reshape(5, -1).float()


def point_projection(
    points: torch.Tensor, origin: tuple[float, float], resolution: float, shape: tuple[int, int]
) -> torch.Tensor:
    """``grid_projection`` as (P, 5, 2): ``basis (K, 5) @ it`` is (P, K, 2), point-major.

    Point-major coordinates make ``grid_sample_points`` return (C, P * K), which
    reshapes to (C * P, K) rows (the row layout of ``sequential``), without a copy
    unless a split read had to be padded.
    """
    m = grid_projection(points, origin, resolution, shape)
    return m.view(5, -1, 2).permute(1, 0, 2).contiguous()


def project_points(basis: torch.Tensor, projection: torch.Tensor) -> torch.Tensor:
    """``torch.matmul(basis, projection)`` for basis (K, 5) and a ``point_projection`` (P, 5, 2):
    (P, K, 2) point-major grid coordinates.

    Unless an operand requires grad, ``matmul`` expands ``basis`` over the P points and
    calls ``bmm``; calling that directly skips about 7 us of dispatch per read (two reads
    per step of M3). When one does, ``matmul`` folds the product into an ``mm`` (which
    differs from ``bmm`` in the last bit for small K), so that route is left to it.
    """
    if basis.requires_grad or projection.requires_grad:
        return torch.matmul(basis, projection)
    return torch.bmm(basis.expand(projection.shape[0], -1, -1), projection)


def sample_grid(field: torch.Tensor, coords: torch.Tensor) -> torch.Tensor:
    """Bilinear read of ``field`` (C, ny, nx) at (N, 2P) normalised coords -> (N, P, C)."""
    n, p2 = coords.shape
    out = grid_sample_points(field, coords)  # (C, N * P)
    return out.T.reshape(n, p2 // 2, field.shape[0])


class PlaneFit:
    """z, roll, pitch of a chassis resting on the terrain under its four wheels.

    Fits ``h = a + b * forward + c * left`` through the heights at the four wheel
    contact points (least squares; closed form because the points are
    symmetric), then ``pitch = -atan(b)``, ``roll = atan(c cos(pitch))`` (the ZYX
    Euler angles of a body lying on that plane) and ``z = a + ride_height * n_z``
    with ``n_z`` the plane normal's vertical component. Exact on a plane.

    Cheap to build per (terrain, rollout): the fit matrix and the projections of
    the wheel points depend only on the wheel geometry and the grid, and are
    cached across instances (``_wheel_fit``, ``body_projections``), so each call
    is two small matrix products and one ``grid_sample``. ``from_basis`` returns
    per-pose columns (M1 fits all K x H poses at once); ``rows`` returns (3, N)
    rows for the sequential models.
    """

    def __init__(self, terrain: TerrainMap, cfg: DynamicsConfig) -> None:
        self.terrain = terrain
        self.cfg = cfg
        device = terrain.heights.device  # the constants live where the map does
        # heights -> (a, b, c): (4, 3) for from_basis, (3, 4) for rows
        self.fit, self.fit_rows = _wheel_fit(cfg.wheelbase, cfg.track, device=device)
        # the wheels' (5, 8) grid_projection (from_basis), (4, 5, 2) point_projection (rows)
        self.projection, self.point_projection = body_projections(
            _wheel_points(cfg.wheelbase, cfg.track),
            terrain.origin,
            terrain.resolution,
            terrain.shape,
            device=device,
        )

    def from_basis(
        self,
        basis: torch.Tensor,
        out: tuple[torch.Tensor, torch.Tensor, torch.Tensor] | None = None,
    ) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """z (m), roll, pitch (rad), each (N,), for ``pose_basis`` rows (N, 5).

        Args:
            out: optional (z, roll, pitch) tensors of N elements each, of one shape, to
                write into (e.g. strided (K, H) views of M1's output; not under autograd).
                The results then have that shape.

        Raises:
            ValueError: ``out`` is not three tensors of one shape with N elements.
        """
        h = sample_grid(self.terrain.heights[None], basis @ self.projection)[..., 0]
        # a, b, c as strided columns of the (N, 3) product: the elementwise ops below read
        # them in place, and a transposing copy into rows cost more than that saves
        # (0.53 against 0.10 ms with the ops after it, at N = 60000). (Not fit_rows @ h.T:
        # for N < 12 that product differs from h @ fit in the last bit.)
        a, b, c = (h @ self.fit).unbind(1)
        z_out = roll_out = pitch_out = None
        if out is not None:
            shapes = {tuple(t.shape) for t in out}
            if len(out) != 3 or len(shapes) != 1 or out[0].numel() != a.numel():
                raise ValueError(
                    f"out must be (z, roll, pitch) tensors of one shape with "
                    f"{a.numel()} elements each, got shapes {sorted(shapes)}"
                )
            z_out, roll_out, pitch_out = out
            a, b, c = a.view(z_out.shape), b.view(z_out.shape), c.view(z_out.shape)
        bb = b * b
        cos_pitch = torch.rsqrt(1 + bb)  # cos(atan(b))
        pitch = torch.neg(torch.atan(b), out=pitch_out)
        roll = torch.atan(c * cos_pitch)
        if roll_out is not None:
            # copied rather than atan(out=): into a strided view the kernel would take its
            # scalar tail loop for part of each row, whose atan may differ in the last bit
            roll = roll_out.copy_(roll)
        z = torch.add(
            a,
            self.cfg.ride_height * torch.rsqrt(bb.add_(1).add_(c * c)),  # n_z
            out=z_out,
        )
        return z, roll, pitch

    def rows(self, basis: torch.Tensor, out: torch.Tensor | None = None) -> torch.Tensor:
        """(3, N) rows [z, roll, pitch] for ``pose_basis`` rows (N, 5); ``from_basis`` in rows.

        Args:
            out: optional (3, N) tensor to write the rows into (not under autograd).
        """
        n = basis.shape[0]
        # Point-major reads give (4, N) rows. (One (N, 5) @ (5, 8) product, then a
        # transpose, is faster than this batched one, but for N < 40 it differs from
        # it in the last bit, and counterfactual replay rolls out a few windows.)
        h = grid_sample_points(
            self.terrain.heights[None], project_points(basis, self.point_projection)
        ).view(4, n)
        abc = self.fit_rows @ h  # (3, N): a, b, c
        # cumsum of [b^2, c^2] is [b^2, b^2 + c^2], so this is [cos(pitch), n_z]
        inv = torch.rsqrt(torch.cumsum(abc[1:] * abc[1:], 0) + 1)
        roll_pitch = torch.stack([abc[2] * inv[0], -abc[1]])  # tan of roll, pitch
        z = torch.add(
            abc[0], inv[1], alpha=self.cfg.ride_height, out=None if out is None else out[0]
        )
        if out is None:
            return torch.cat([z[None], torch.atan(roll_pitch)])
        torch.atan(roll_pitch, out=out[1:])
        return out


@cached_constants(maxsize=8)
def _wheel_fit(wheelbase: float, track: float) -> tuple[torch.Tensor, torch.Tensor]:
    """The least-squares plane fit, wheel heights (fl, fr, rl, rr) -> (a, b, c), as a
    contiguous (4, 3) matrix and its contiguous (3, 4) transpose."""
    sign_f = torch.tensor([1.0, 1.0, -1.0, -1.0])
    sign_l = torch.tensor([1.0, -1.0, 1.0, -1.0])
    fit = torch.stack([torch.full((4,), 0.25), sign_f / (2 * wheelbase), sign_l / (2 * track)], 1)
    return fit, fit.T.contiguous()


@cached_constants(maxsize=32)
def body_projections(
    points: tuple[tuple[float, float], ...],
    origin: tuple[float, float],
    resolution: float,
    shape: tuple[int, int],
) -> tuple[torch.Tensor, torch.Tensor]:
    """``grid_projection`` (5, 2P) and ``point_projection`` (P, 5, 2) of fixed body points
    (forward, left; m) on a grid, cached per points and grid (the plane fit's wheels, M3's
    read points), per device; shared, read-only."""
    offsets = torch.tensor(points, dtype=torch.float32)
    return (
        grid_projection(offsets, origin, resolution, shape),
        point_projection(offsets, origin, resolution, shape),
    )


def plane_fit_attitude(
    x: torch.Tensor,
    y: torch.Tensor,
    yaw: torch.Tensor,
    terrain: TerrainMap,
    cfg: DynamicsConfig,
    out: tuple[torch.Tensor, torch.Tensor, torch.Tensor] | None = None,
) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """``PlaneFit`` for poses of any shape (...): z (m), roll, pitch (rad), each (...).

    Args:
        out: optional (z, roll, pitch) tensors of shape (...) to write into (not under
            autograd).
    """
    fit = PlaneFit(terrain, cfg).from_basis(pose_basis(x, y, yaw), out=out)
    return fit if out is not None else tuple(t.view(x.shape) for t in fit)
