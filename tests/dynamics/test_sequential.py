"""The row-layout sequential rollout of M2/M3 against a plain per-step reference."""

import copy
import dataclasses
import math

import pytest
import torch
from torch import nn

from ado_gym import numerics
from ado_gym.dynamics.base import PlaneFit, plane_fit_attitude, pose_basis
from ado_gym.dynamics.library import load_library
from ado_gym.dynamics.sequential import linear_layers, mlp_rows
from ado_gym.dynamics.terrain_map import TerrainMap, bilinear
from ado_gym.terrain.courses import make_course

from .reference import reference_bicycle


@pytest.fixture(scope="module")
def library():
    return load_library()


@pytest.fixture(scope="module")
def testbed():
    return TerrainMap.from_course(make_course("testbed"), semantic=True)


def reference_rollout(model, x0, controls, terrain):
    """M2 or M3 written out step by step in the usual (K, features) layout."""
    cfg = model.config
    m3 = hasattr(model, "head")
    net = model.head.net if m3 else model.mlp.net
    x, y, z, roll, pitch, yaw, vx, vy, wz = (x0[:, i] for i in (0, 1, 2, 3, 4, 5, 6, 7, 11))
    # the heads correct the bicycle's steady state (no lags; see dynamics.sequential)
    prior = reference_bicycle(x0, controls, dataclasses.replace(cfg, speed_lag=0.0, steer_lag=0.0))
    states = [x0]
    for k in range(controls.shape[1]):
        u = controls[:, k]
        bx, by, r = (p[:, k] for p in prior)
        features = [vx / cfg.v_max, vy / cfg.v_max, wz / 2, roll, pitch, u[:, 0], u[:, 1], r / 2]
        if m3:
            c, s = torch.cos(yaw), torch.sin(yaw)
            seen = torch.stack(
                [
                    bilinear(
                        model.embedding(terrain),
                        terrain.origin,
                        2 * terrain.resolution,
                        torch.stack([x + c * f - s * left, y + s * f + c * left], -1),
                    )
                    for f, left in model.points.tolist()
                ],
                dim=2,
            )  # (K, E, P)
            features += list(seen.reshape(len(x), -1).T)  # channel-major
        out = net(torch.stack(features, dim=1))
        vx, vy, wz = bx + out[:, 0] * cfg.v_max, by + out[:, 1] * cfg.v_max, r + 2 * out[:, 2]
        mid = yaw + 0.5 * cfg.dt * wz
        x = x + cfg.dt * (torch.cos(mid) * vx - torch.sin(mid) * vy)
        y = y + cfg.dt * (torch.sin(mid) * vx + torch.cos(mid) * vy)
        yaw = yaw + cfg.dt * wz
        z, roll, pitch = plane_fit_attitude(x, y, yaw, terrain, cfg)
        if m3:
            z, roll, pitch = (
                z + out[:, 3] * 0.02,
                roll + out[:, 4] * 0.05,
                pitch + out[:, 5] * 0.05,
            )
        zero = torch.zeros_like(x)
        wrapped = torch.atan2(torch.sin(yaw), torch.cos(yaw))
        states.append(
            torch.stack([x, y, z, roll, pitch, wrapped, vx, vy, zero, zero, zero, wz], dim=1)
        )
    return torch.stack(states, dim=1)


def random_start(k, gen):
    """(K, 12) start states over the testbed, with every modelled channel non-zero."""
    x0 = torch.zeros(k, 12)
    x0[:, 0] = torch.rand(k, generator=gen) * 4 - 3
    x0[:, 1] = torch.rand(k, generator=gen) * 4 - 3
    x0[:, 2] = 0.1 + 0.05 * torch.rand(k, generator=gen)
    x0[:, 3:5] = 0.1 * torch.randn(k, 2, generator=gen)
    x0[:, 5] = torch.rand(k, generator=gen) * 2 * math.pi - math.pi
    x0[:, 6] = torch.rand(k, generator=gen) * 1.5
    x0[:, 7] = 0.1 * torch.randn(k, generator=gen)
    x0[:, 11] = torch.randn(k, generator=gen)
    return x0


def models_with_random_heads(library):
    """The shipped M2 and M3, and copies whose heads are freshly initialised (seeded)."""
    torch.manual_seed(5)
    out = list(library[1:])
    for model in library[1:]:
        twin = copy.deepcopy(model)
        for layer in twin.head.net if hasattr(twin, "head") else twin.mlp.net:
            if isinstance(layer, nn.Linear):
                layer.reset_parameters()
        out.append(twin)
    return out


def assert_states_close(ours, ref, name):
    # yaw compared on the circle; everything else directly
    dyaw = torch.atan2(torch.sin(ours[..., 5] - ref[..., 5]), torch.cos(ours[..., 5] - ref[..., 5]))
    assert dyaw.abs().max() < 1e-4, name
    ours = ours.clone()
    ours[..., 5] = ref[..., 5]
    torch.testing.assert_close(ours, ref, atol=1e-4, rtol=1e-4, msg=name)


@pytest.mark.parametrize("fast", [True, False])
def test_m2_and_m3_equal_the_plain_reference(library, testbed, monkeypatch, fast):
    """Both the fused (``dynamics.fused``) and the eager steps."""
    monkeypatch.setattr(numerics, "FAST_ROLLOUTS", fast)
    gen = torch.Generator().manual_seed(3)
    k, h = 64, 12
    x0 = random_start(k, gen)
    controls = torch.rand(k, h, 2, generator=gen) * 2 - 1
    with torch.no_grad():
        for model in models_with_random_heads(library):
            ours = model.rollout(x0, controls, testbed)
            ref = reference_rollout(model, x0, controls, testbed)
            assert ours.shape == ref.shape == (k, h + 1, 12)
            assert_states_close(ours, ref, model.name)
            assert ours[:, 1:].std(dim=0).mean() > 0.01  # the samples did move apart
            assert torch.equal(ours[:, 0], x0), model.name  # the start state as given


def test_direct_writes_equal_the_stacked_steps_bit_for_bit(library, testbed, monkeypatch):
    """Without autograd the steps write into the output (out=); with it they are stacked.

    The models' weights are frozen here, so autograd records nothing and every product
    takes the same kernel on both paths (with weights that need gradients, ``matmul``
    routes the terrain reads' products differently, which moves small batches by one
    rounding step); what differs is only where each step's rows are written.
    """
    import ado_gym.dynamics.sequential as sequential

    monkeypatch.setattr(numerics, "FAST_ROLLOUTS", False)  # the eager path's two layouts
    stacked_calls = []
    stack_rows = sequential._stack_rows

    def spy(*args):
        stacked_calls.append(1)
        return stack_rows(*args)

    monkeypatch.setattr(sequential, "_stack_rows", spy)
    gen = torch.Generator().manual_seed(5)
    for k, h in ((1, 1), (7, 5), (300, 12)):
        x0 = random_start(k, gen)
        controls = torch.rand(k, h, 2, generator=gen) * 2 - 1
        for model in library[1:]:
            frozen = copy.deepcopy(model).requires_grad_(False)
            with torch.enable_grad():
                stacked = frozen.rollout(x0, controls, testbed)
            assert len(stacked_calls) == 1
            with torch.no_grad():
                direct = frozen.rollout(x0, controls, testbed)
            assert len(stacked_calls) == 1  # this one wrote directly
            assert torch.equal(direct, stacked), (model.name, k, h)
            assert direct.stride() == stacked.stride()
            stacked_calls.clear()


def test_gradients_equal_the_plain_reference(library, testbed):
    """Training differentiates the rollout: its gradients must match the reference's."""
    gen = torch.Generator().manual_seed(4)
    k, h = 16, 6
    x0 = random_start(k, gen)
    controls = torch.rand(k, h, 2, generator=gen) * 2 - 1
    weights = torch.rand(k, h + 1, 12, generator=gen)
    weights[..., 5] = 0.0  # yaw wraps differently at +-pi; the other channels carry it
    for model in library[1:]:
        params = [p for p in model.parameters() if p.requires_grad]
        grads = []
        for rollout in (model.rollout, lambda *a, m=model: reference_rollout(m, *a)):
            loss = (rollout(x0, controls, testbed) * weights).sum()
            grads.append(torch.autograd.grad(loss, params))
        for ours, ref in zip(*grads, strict=True):
            torch.testing.assert_close(ours, ref, atol=1e-4, rtol=1e-3, msg=model.name)
        assert sum(float(g.abs().sum()) for g in grads[0]) > 0


@pytest.mark.parametrize("threads, entry_channels", [(4, 2), (5, 8)])
def test_m3_reads_split_across_threads(library, testbed, monkeypatch, threads, entry_channels):
    """6 K >= SPLIT_POINTS: 4 threads split M3's 8 channels, 5 split the points (K odd: padded)."""
    import ado_gym.dynamics.terrain_map as terrain_map

    entries = []
    grid_sample = terrain_map.F.grid_sample

    def counting(fields, points, **kwargs):
        entries.append(tuple(fields.shape[:2]))
        return grid_sample(fields, points, **kwargs)

    monkeypatch.setattr(terrain_map.F, "grid_sample", counting)
    m3 = library[2]
    old_threads = torch.get_num_threads()
    k = 5463
    gen = torch.Generator().manual_seed(6)
    x0 = random_start(k, gen)
    basis = pose_basis(x0[:, 0], x0[:, 1], x0[:, 5])
    with torch.no_grad():
        emb = m3.embedding(testbed)
        read = m3.terrain_reader(testbed, emb)
        try:
            torch.set_num_threads(1)
            whole = read(basis)
            torch.set_num_threads(threads)
            split = read(basis)
        finally:
            torch.set_num_threads(old_threads)
    assert entries == [(1, m3.embed), (threads, entry_channels)]  # one batch, then split
    assert whole.shape == split.shape == (m3.embed * len(m3.points), k)
    assert torch.equal(whole, split)


def test_plane_rows_equal_from_basis(testbed):
    from ado_gym.config import DynamicsConfig

    gen = torch.Generator().manual_seed(1)
    n = 500
    x, y = torch.rand(n, generator=gen) * 7 - 3.5, torch.rand(n, generator=gen) * 7 - 3.5
    yaw = torch.rand(n, generator=gen) * 6.3 - 3.15
    plane = PlaneFit(testbed, DynamicsConfig())
    basis = pose_basis(x, y, yaw)
    rows = plane.rows(basis)
    z, roll, pitch = plane.from_basis(basis)
    assert rows.shape == (3, n)
    torch.testing.assert_close(rows, torch.stack([z, roll, pitch]), atol=2e-6, rtol=1e-5)
    assert roll.abs().max() > 0.05 and pitch.abs().max() > 0.05  # the testbed's slopes


def test_mlp_rows_equals_the_module():
    torch.manual_seed(0)
    net = nn.Sequential(
        nn.Linear(32, 48), nn.ReLU(), nn.Linear(48, 48), nn.ReLU(), nn.Linear(48, 6)
    )
    for k in (1, 7, 2000):
        x = torch.randn(k, 32)
        rows = x.T.contiguous()
        before = rows.clone()
        with torch.inference_mode():
            out = mlp_rows(linear_layers(net), rows)
            torch.testing.assert_close(out, net(x).T, atol=1e-5, rtol=1e-5)
        assert torch.equal(rows, before)  # the input is never written
    x = torch.randn(3, 32)
    ours = torch.autograd.grad(mlp_rows(linear_layers(net), x.T).sum(), list(net.parameters()))
    ref = torch.autograd.grad(net(x).sum(), list(net.parameters()))
    for a, b in zip(ours, ref, strict=True):  # training runs it under autograd
        torch.testing.assert_close(a, b, atol=1e-5, rtol=1e-5)
    assert ours[0].abs().sum() > 0
    for bad in (
        nn.Sequential(nn.Tanh()),
        nn.Sequential(nn.ReLU(), nn.Linear(4, 2)),
        nn.Sequential(nn.Linear(4, 4), nn.Linear(4, 2)),
        nn.Sequential(nn.Linear(4, 2, bias=False)),
    ):
        with pytest.raises(TypeError, match="Linear, ReLU"):
            linear_layers(bad)
