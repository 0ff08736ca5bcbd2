import math

import numpy as np
import pytest
import torch

from ado_gym.config import DynamicsConfig
from ado_gym.dynamics.base import KinodynamicModel, bicycle_motion, plane_fit_attitude
from ado_gym.dynamics.library import load_library
from ado_gym.dynamics.m1_bicycle import BicycleSE3
from ado_gym.dynamics.terrain_map import TerrainMap, wrap_angle
from ado_gym.orchestration.residual import rotation_matrices
from ado_gym.terrain.courses import make_course

from .reference import reference_bicycle

CFG = DynamicsConfig()


def plane(p, q, n=161, res=0.05):
    xs = torch.arange(n, dtype=torch.float32) * res - 4.0
    yy, xx = torch.meshgrid(xs, xs, indexing="ij")
    return TerrainMap(p * xx + q * yy, (-4.0, -4.0), res)


@pytest.mark.parametrize("p,q", [(0.3, 0.0), (0.0, -0.25), (0.2, 0.35)])
def test_plane_fit_is_exact_on_an_inclined_plane(p, q):
    tm = plane(p, q)
    yaw = torch.linspace(-math.pi, math.pi, 13)
    x, y = torch.full_like(yaw, 0.4), torch.full_like(yaw, -0.7)
    z, roll, pitch = plane_fit_attitude(x, y, yaw, tm, CFG)
    # the body z axis from (roll, pitch, yaw) is the plane normal
    rpy = torch.stack([roll, pitch, yaw], -1)
    body_z = rotation_matrices(rpy)[..., :, 2]
    normal = torch.tensor([-p, -q, 1.0]) / math.sqrt(1 + p * p + q * q)
    torch.testing.assert_close(body_z, normal.expand_as(body_z), atol=1e-5, rtol=0)
    # the chassis origin sits ride_height along the normal above the ground point
    ground = p * 0.4 + q * -0.7
    torch.testing.assert_close(
        z, torch.full_like(z, ground + CFG.ride_height * float(normal[2])), atol=1e-5, rtol=0
    )


def _reference_m1(x0, controls, terrain):
    """Step-by-step bicycle, the textbook way, for comparison with the matrix/cumsum form."""
    vx, vy, wz = reference_bicycle(x0, controls, CFG)
    states = [x0.clone()]
    s = x0.clone()
    for k in range(controls.shape[1]):
        mid = s[:, 5] + 0.5 * wz[:, k] * CFG.dt
        s = s.clone()
        s[:, 0] = s[:, 0] + (vx[:, k] * torch.cos(mid) - vy[:, k] * torch.sin(mid)) * CFG.dt
        s[:, 1] = s[:, 1] + (vx[:, k] * torch.sin(mid) + vy[:, k] * torch.cos(mid)) * CFG.dt
        s[:, 5] = s[:, 5] + wz[:, k] * CFG.dt
        s[:, 2], s[:, 3], s[:, 4] = plane_fit_attitude(s[:, 0], s[:, 1], s[:, 5], terrain, CFG)
        s[:, 6], s[:, 7], s[:, 11] = vx[:, k], vy[:, k], wz[:, k]
        s[:, 8:11] = 0
        states.append(s)
    out = torch.stack(states, 1)
    out[..., 5] = torch.remainder(out[..., 5] + math.pi, 2 * math.pi) - math.pi
    return out


def test_m1_horizon_parallel_equals_step_by_step():
    tm = TerrainMap.from_course(make_course("testbed"))
    g = torch.Generator().manual_seed(0)
    x0 = torch.zeros(64, 12)
    x0[:, :2] = torch.rand(64, 2, generator=g) * 4 - 2
    x0[:, 5] = torch.rand(64, generator=g) * 6 - 3
    x0[:, 6] = torch.rand(64, generator=g) * 2.4 - 0.6  # some reversing, some stopped
    x0[:, 7] = 0.1 * torch.randn(64, generator=g)
    x0[:, 11] = torch.randn(64, generator=g)
    u = torch.rand(64, 20, 2, generator=g) * 2 - 1
    ours = BicycleSE3().rollout(x0, u, tm)
    ref = _reference_m1(x0, u, tm)
    torch.testing.assert_close(ours[:, 1:], ref[:, 1:], atol=2e-4, rtol=0)


def _m1_assembled(x0, controls, terrain):
    """M1 with every channel computed fresh and stacked at the end (no writes in place)."""
    dt = CFG.dt
    vx, vy, wz = bicycle_motion(x0, controls, CFG)
    dyaw = wz * dt
    yaw_end = x0[:, 5:6] + torch.cumsum(dyaw, dim=1)
    mid = yaw_end - 0.5 * dyaw
    cos, sin = torch.cos(mid), torch.sin(mid)
    x = x0[:, 0:1] + torch.cumsum((cos * vx - sin * vy) * dt, dim=1)
    y = x0[:, 1:2] + torch.cumsum((sin * vx + cos * vy) * dt, dim=1)
    z, roll, pitch = plane_fit_attitude(x, y, yaw_end, terrain, CFG)
    zeros = torch.zeros_like(x)
    steps = torch.stack(
        [x, y, z, roll, pitch, wrap_angle(yaw_end), vx, vy, zeros, zeros, zeros, wz], dim=2
    )
    return torch.cat([x0[:, None], steps], dim=1)


def test_m1_direct_writes_match_fresh_results():
    """M1 writes each channel into its strided (K, H) view of the output: the same values,
    bit for bit, as computed fresh and stacked; the plane fit's and the bicycle's ``out=``
    likewise; bad ``out`` and autograd get clear errors."""
    tm = TerrainMap.from_course(make_course("testbed"))
    g = torch.Generator().manual_seed(1)
    with torch.inference_mode():
        for k, h in ((1, 1), (7, 30), (37, 11), (300, 20)):
            x0 = torch.zeros(k, 12)
            x0[:, :2] = torch.rand(k, 2, generator=g) * 4 - 2
            x0[:, 5], x0[:, 6] = torch.rand(k, generator=g) * 6 - 3, torch.rand(k, generator=g)
            x0[:, 11] = torch.rand(k, generator=g) - 0.5
            u = torch.rand(k, h, 2, generator=g) * 2 - 1
            assert torch.equal(BicycleSE3().rollout(x0, u, tm), _m1_assembled(x0, u, tm))
    k, h = 37, 11
    x, y = torch.rand(k, h, generator=g) * 4 - 2, torch.rand(k, h, generator=g) * 4 - 2
    yaw = torch.rand(k, h, generator=g) * 6 - 3
    buffer = torch.full((3, k, h + 1), float("nan"))
    views = tuple(buffer[:, :, 1:])
    written = plane_fit_attitude(x, y, yaw, tm, CFG, out=views)
    for got, view, fresh in zip(
        written, views, plane_fit_attitude(x, y, yaw, tm, CFG), strict=True
    ):
        assert got.data_ptr() == view.data_ptr() and torch.equal(view, fresh)
    assert torch.isnan(buffer[:, :, 0]).all()  # nothing written outside
    with pytest.raises(ValueError, match="one shape"):
        plane_fit_attitude(x, y, yaw, tm, CFG, out=(views[0], views[1], views[2][:, :5]))
    x0 = torch.zeros(k, 12)
    x0[:, 6], x0[:, 11] = 1.0, 0.3
    u = torch.rand(k, h, 2, generator=g) * 2 - 1
    buffer = torch.empty(3, k, h)
    bicycle_motion(x0, u, CFG, out=tuple(buffer))
    for got, fresh in zip(buffer, bicycle_motion(x0, u, CFG), strict=True):
        assert torch.equal(got, fresh)
    with pytest.raises(ValueError, match="not differentiable"):
        BicycleSE3().rollout(x0.requires_grad_(), u, tm)


def test_bicycle_lags_settle_on_the_command_and_slip_sideways():
    """Held controls: speed and curvature reach the command; the centre slips by beta."""
    x0 = torch.zeros(3, 12)
    x0[:, 6] = torch.tensor([0.0, 1.0, -0.5])
    u = torch.tensor([[0.5, 0.0], [0.8, 1.0], [-0.3, -0.6]])[:, None].expand(3, 40, 2).contiguous()
    vx, vy, wz = bicycle_motion(x0, u, CFG)
    speed = u[:, 0, 0] * CFG.v_max
    kappa = torch.tan(u[:, 0, 1] * CFG.max_steer) / CFG.wheelbase
    beta = torch.atan(0.5 * CFG.wheelbase * kappa)
    torch.testing.assert_close(vx[:, -1], speed * torch.cos(beta))
    torch.testing.assert_close(vy[:, -1], speed * torch.sin(beta))
    torch.testing.assert_close(wz[:, -1], speed * torch.cos(beta) * kappa)
    # the first step lags: from rest the mean speed is well below the command
    assert 0.1 * speed[0] < vx[0, 0] < 0.7 * speed[0]
    # with no lag the first step already moves at the command
    instant = DynamicsConfig(speed_lag=0.0, steer_lag=0.0)
    torch.testing.assert_close(bicycle_motion(x0, u, instant)[0][:, 0], vx[:, -1])


@pytest.fixture(scope="module")
def library():
    return load_library()


def test_every_model_keeps_the_protocol(library):
    tm = TerrainMap.from_course(make_course("testbed"))
    x0 = torch.zeros(5, 12)
    x0[:, 0], x0[:, 6] = -3.0, 0.5
    u = torch.zeros(5, 7, 2)
    u[..., 0] = 0.5
    for model in library:
        assert isinstance(model, KinodynamicModel)
        assert model.name in ("M1", "M2", "M3") and model.description
        with torch.inference_mode():
            out = model.rollout(x0, u, tm)
        assert out.shape == (5, 8, 12) and out.dtype == torch.float32
        torch.testing.assert_close(out[:, 0], x0)
        assert torch.isfinite(out).all()
        assert (out[:, -1, 0] > x0[:, 0] + 0.2).all(), model.name  # half throttle moves it
        # states[:, 0] is x0 as given, also its unmodelled channels and an unwrapped yaw
        start = torch.rand(5, 12, generator=torch.Generator().manual_seed(1)) - 0.5
        start[:, 5] = 4.0
        with torch.inference_mode():
            assert torch.equal(model.rollout(start, u, tm)[:, 0], start), model.name
    with pytest.raises(ValueError, match="controls must be"):
        library[0].rollout(x0, torch.zeros(4, 7, 2), tm)
    with pytest.raises(ValueError, match="x0 must be"):
        library[1].rollout(torch.zeros(5, 11), u, tm)


def test_m3_needs_a_semantic_layer(library):
    tm = TerrainMap(torch.zeros(20, 20), (0.0, 0.0), 0.1)
    with pytest.raises(ValueError, match="semantic layer"):
        library[2].rollout(torch.zeros(1, 12), torch.zeros(1, 3, 2), tm)


def test_m3_embedding_is_cached_per_map_version(library):
    m3 = library[2]
    tm = TerrainMap.from_course(make_course("flat"))
    with torch.inference_mode():
        a = m3.embedding(tm)
        assert m3.embedding(tm) is a
        tm.version += 1
        assert m3.embedding(tm) is not a


def test_learned_models_are_deterministic(library):
    tm = TerrainMap.from_course(make_course("rocky"))
    g = torch.Generator().manual_seed(3)
    x0 = torch.zeros(32, 12)
    x0[:, 6] = 1.0
    u = torch.rand(32, 10, 2, generator=g) * 2 - 1
    for model in library[1:]:
        with torch.inference_mode():
            torch.testing.assert_close(model.rollout(x0, u, tm), model.rollout(x0, u, tm))


def test_learned_models_beat_m1_on_held_out_rough_terrain(library):
    """Sand and rock windows from courses the models never saw (tests/fixtures): M3, which
    sees the terrain, has well under half M1's error; M2's residual, blind to the terrain,
    still beats M1 where the crawler digs in or hangs up, if by less."""
    import os

    from ado_gym.orchestration.residual import discounted_residual_error

    path = os.path.join(os.path.dirname(__file__), "..", "fixtures", "rough_windows.npz")
    with np.load(path, allow_pickle=False) as f:
        data = {k: f[k] for k in f.files}
    from ado_gym.training.windows import course_maps

    maps = course_maps(data)
    states, controls = torch.from_numpy(data["states"]), torch.from_numpy(data["controls"])
    course = torch.from_numpy(data["course"])
    errors = {}
    with torch.inference_mode():
        for model in library:
            e = torch.empty(len(states))
            for c in range(len(maps)):
                sel = course == c
                pred = model.rollout(states[sel, 0], controls[sel], maps[c])
                e[sel] = discounted_residual_error(pred, states[sel], 0.9)
            errors[model.name] = float(e.mean())
    assert errors["M2"] < 0.95 * errors["M1"], errors
    assert errors["M3"] < 0.5 * errors["M1"], errors


def test_constants_cached_under_inference_mode_still_serve_autograd():
    """The plane fit's and lag filters' cached tensors, first built inside the planner's
    inference mode, are normal tensors: a later gradient through them works (training)."""
    from ado_gym.dynamics.base import _lag_filter, _wheel_fit, body_projections, first_order_lag

    for cache in (_lag_filter, _wheel_fit, body_projections):
        cache.cache_clear()
    tm = plane(0.2, -0.1)
    x0 = torch.zeros(4, 12)
    x0[:, 6] = 1.0
    u = torch.full((4, 5, 2), 0.3)
    with torch.inference_mode():
        BicycleSE3(CFG).rollout(x0, u, tm)  # fills the caches
    yaw = torch.linspace(-1.0, 1.0, 4, requires_grad=True)
    z, roll, pitch = plane_fit_attitude(torch.zeros(4), torch.zeros(4), yaw, tm, CFG)
    (roll + pitch).sum().backward()
    assert torch.isfinite(yaw.grad).all() and yaw.grad.abs().sum() > 0
    target = u[..., 1].clone().requires_grad_(True)
    first_order_lag(target, torch.zeros(4, 1), CFG.steer_lag, CFG.dt).sum().backward()
    assert target.grad.abs().sum() > 0
