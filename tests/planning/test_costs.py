import math

import numpy as np
import pytest
import torch

from ado_gym.dynamics.library import load_library
from ado_gym.dynamics.terrain_map import TerrainMap, bilinear, bilinear_channels
from ado_gym.planning.costs import PathCost
from ado_gym.planning.mppi import MPPI, MPPIConfig
from ado_gym.planning.path import PathField, ReferencePath
from ado_gym.terrain.courses import make_course


def stacked_reference_cost(cost: PathCost, states, controls, s0: float):
    """The cost written over stacked trailing axes, as first implemented, at progress s0."""
    w = cost.weights
    xy = states[:, 1:, :2]
    f = cost.field.sample(xy)  # (K, H, 4)
    heading_err = 1.0 - (
        f[..., 2] * torch.cos(states[:, 1:, 5]) + f[..., 3] * torch.sin(states[:, 1:, 5])
    )
    tilt = states[:, 1:, 3:5].abs()
    excess = (tilt - w.attitude_soft).clamp(min=0.0)
    running = (
        w.path * f[..., 0]
        + w.heading * heading_err
        + w.attitude * (excess**2).sum(-1)
        + w.rollover * (tilt.max(-1).values > w.rollover_limit).float()
        + w.off_map * (~cost.terrain.contains(xy, w.map_margin)).float()
        + w.reverse * (-controls[..., 0]).clamp(min=0.0)
        + w.speed_loss
        * torch.minimum(
            (controls[..., 0] * (cost.v_max * w.speed_kept) - states[:, 1:, 6]).clamp(min=0.0),
            (controls[..., 0] * (cost.v_max * w.speed_kept)).clamp(min=0.0),
        )
    )
    s = f[..., 1]
    inside = (s >= s0 - 1.0) & (s <= s0 + w.corridor_ahead)
    running = running + w.corridor * (~inside).float()
    s_in = torch.where(inside, s, torch.full_like(s, -1e9)).amax(1)
    total = -w.progress * (s_in - s0).clamp(min=0.0, max=w.corridor_ahead)
    stalled = w.stall * (w.stall_speed - states[:, -1, 6].abs()).clamp(min=0.0)
    if cost.length - s0 <= w.corridor_ahead:
        to_goal = torch.linalg.vector_norm(xy - cost.goal, dim=-1)
        reached = torch.cumsum((to_goal <= w.goal_radius).float(), dim=1) > 0
        running = running * (~reached).float()
        total = (
            total
            + w.goal * to_goal[:, -1] * (~reached[:, -1]).float()
            - w.goal_reach * reached[:, -1].float()
        )
        stalled = stalled * (~reached[:, -1]).float()
    return running.mean(1) + total + stalled


def test_cost_equals_the_stacked_form_bit_for_bit_for_every_model_layout():
    course = make_course("testbed")
    terrain = TerrainMap.from_course(course)
    path = ReferencePath(course.waypoints)
    cost = PathCost(PathField(path, course.extent), terrain)
    g = torch.Generator().manual_seed(0)
    k, h = 300, 12
    for model in load_library():  # M1 and M2/M3 return differently permuted states
        for s0 in (3.0, path.length - 2.0):  # mid-course, and the goal branch
            p = path.point_at(s0)
            x0 = torch.zeros(k, 12)
            x0[:, 0], x0[:, 1], x0[:, 6] = float(p[0]), float(p[1]), 0.5
            controls = torch.rand(k, h, 2, generator=g) * 2 - 1
            with torch.inference_mode():
                states = model.rollout(x0, controls, terrain)
            states = states.clone()  # a normal tensor, to edit below
            # the rollouts stay nearly level here: spread roll and pitch over [-1, 1] rad in
            # half of the samples so the attitude and rollover terms are not all zero
            states[: k // 2, :, 3:5] = torch.rand(k // 2, h + 1, 2, generator=g) * 2 - 1
            at_s0 = cost.at(s0)
            ours, ref = at_s0(states, controls), stacked_reference_cost(cost, states, controls, s0)
            assert torch.equal(ours, ref), (model.name, s0)
            # and the terms respond: tipping a level sample past the limit, in roll or in
            # pitch alone, costs the rollover penalty on each tipped step
            for angle in (3, 4):
                tipped = states.clone()
                tipped[-1, 3:, angle] = 1.0
                assert at_s0(tipped, controls)[-1] > ours[-1] + cost.weights.rollover / 2
            # a NaN attitude makes the sample's cost NaN in both forms (MPPI drops it)
            broken = states.clone()
            broken[-2, 4, 3] = float("nan")
            broken[-2, 4, 4] = 1.0
            assert (
                at_s0(broken, controls)[-2].isnan()
                and stacked_reference_cost(cost, broken, controls, s0)[-2].isnan()
            )


def test_cost_under_autograd_raises_a_clear_error():
    """The terms are summed in place: refuse to be recorded rather than fail in backward."""
    course = make_course("flat")
    terrain = TerrainMap.from_course(course)
    cost = PathCost.for_course(course, terrain)
    states = torch.zeros(4, 6, 12)
    states[..., 0], states[..., 1] = float(course.start[0]), float(course.start[1])
    controls = torch.zeros(4, 5, 2)
    expected = cost(states, controls)
    with pytest.raises(ValueError, match="not differentiable"):
        cost(states.clone().requires_grad_(), controls)
    with torch.no_grad():
        assert torch.equal(cost(states.clone().requires_grad_(), controls), expected)


def test_bilinear_rejects_points_that_are_not_pairs():
    tm = TerrainMap.from_course(make_course("flat"))
    with pytest.raises(ValueError, match=r"\(\.\.\., 2\)"):
        bilinear_channels(tm.heights[None], tm.origin, tm.resolution, torch.zeros(4, 3))


def test_bilinear_channels_is_bilinear_with_the_channels_first():
    course = make_course("rocky")
    tm = TerrainMap.from_course(course)
    xy = torch.rand(40, 3, 2, generator=torch.Generator().manual_seed(1)) * 6 - 3
    field = torch.stack([tm.heights, -tm.heights, tm.heights**2])
    first = bilinear_channels(field, tm.origin, tm.resolution, xy)
    assert first.shape == (3, 40, 3) and first[0].is_contiguous()
    assert torch.equal(first.permute(1, 2, 0), bilinear(field, tm.origin, tm.resolution, xy))


def test_noise_is_the_ar1_recursion_scaled_by_sigma():
    cfg = MPPIConfig(samples=64, horizon=9, sigma=(0.3, 0.5), smoothing=0.6, seed=4)
    noise = MPPI(cfg).sample_noise()
    white = torch.randn(64, 9, 2, generator=torch.Generator().manual_seed(4))
    a, scale = 0.6, math.sqrt(1 - 0.36)
    ref = torch.empty_like(white)
    ref[:, 0] = white[:, 0]
    for k in range(1, 9):
        ref[:, k] = a * ref[:, k - 1] + scale * white[:, k]
    ref = ref * torch.tensor([0.3, 0.5])
    ref[0] = 0.0
    assert noise.is_contiguous() and torch.equal(noise, ref)


def test_each_cost_term_pushes_the_right_way_by_its_weight():
    """Hand-made trajectories on `flat` that differ from a clean one in one way each."""
    import dataclasses

    course = make_course("flat")
    terrain = TerrainMap.from_course(course)
    cost = PathCost.for_course(course, terrain)
    path, w, h = cost.field.path, cost.weights, 20

    def along(s_from, s_to, offset=0.0, yaw=0.0):
        """(H + 1, 12) states on the path from s_from to s_to (m), moved sideways by offset."""
        s = torch.linspace(s_from, s_to, h + 2).tolist()
        pts = torch.from_numpy(np.array([path.point_at(v) for v in s], dtype=np.float32))
        d = pts[1:] - pts[:-1]
        heading = torch.atan2(d[:, 1], d[:, 0])
        states = torch.zeros(h + 1, 12)
        normal = torch.stack([-torch.sin(heading), torch.cos(heading)], -1)
        states[:, :2] = pts[:-1] + offset * normal
        states[:, 5] = heading + yaw
        return states

    def costs(*trajectories, controls=None, s0=2.0, weights=w):
        c = PathCost(cost.field, terrain, weights)
        states = torch.stack(trajectories)
        u = torch.zeros(len(trajectories), h, 2) if controls is None else controls
        return c(states, u, progress=s0)

    clean = along(2.0, 4.0)
    base, off, turned, short = costs(
        clean, along(2.0, 4.0, offset=0.3), along(2.0, 4.0, yaw=math.pi / 2), along(2.0, 2.5)
    )
    # 0.3 m off the path on every step: + w.path * 0.3 (bilinear lookup of the distance)
    assert 0.8 * w.path * 0.3 < off - base < 1.2 * w.path * 0.3
    # heading across the path: 1 - cos(90 deg) = 1 per step
    assert 0.9 * w.heading < turned - base < 1.1 * w.heading
    # 1.5 m less progress along the path: the terminal reward shrinks by w.progress * 1.5
    assert 0.9 * w.progress * 1.5 < short - base < 1.1 * w.progress * 1.5
    # roll 0.5 rad: beyond the soft limit (0.3), below the rollover limit
    tilted = clean.clone()
    tilted[1:, 3] = 0.5
    assert torch.isclose(costs(tilted) - base, torch.tensor(w.attitude * 0.2**2), atol=1e-4)
    # reversing: w.reverse per unit of negative throttle
    reverse = torch.zeros(1, h, 2)
    reverse[..., 0] = -0.5
    assert torch.isclose(
        costs(clean, controls=reverse) - base, torch.tensor(w.reverse * 0.5), atol=1e-5
    )
    # bogging down: full throttle commanded, the states standing still: w.speed_loss per
    # m/s of the kept share of the commanded speed not reached (on every step)
    no_stall = dataclasses.replace(w, stall=0.0)
    full = torch.zeros(1, h, 2)
    full[..., 0] = 1.0
    moving = clean.clone()
    moving[1:, 6] = cost.v_max
    assert torch.isclose(
        costs(clean, controls=full, weights=no_stall)
        - costs(moving, controls=full, weights=no_stall),
        torch.tensor(w.speed_loss * w.speed_kept * cost.v_max),
        atol=1e-4,
    )
    # ending the horizon at a standstill (not at the goal): w.stall per m/s below stall_speed
    # (moving backwards counts as moving)
    going, backing = clean.clone(), clean.clone()
    going[-1, 6], backing[-1, 6] = w.stall_speed, -w.stall_speed
    assert torch.isclose(
        costs(clean) - costs(going), torch.tensor(w.stall * w.stall_speed), atol=1e-4
    )
    assert costs(backing) == costs(going)
    # off the map: only the off-map weight tells the two apart, on the steps outside
    x_max = terrain.origin[0] + (terrain.shape[1] - 1) * terrain.resolution
    outside = clean.clone()
    outside[h // 2 + 1 :, 0] = x_max + 1.0
    no_off_map = dataclasses.replace(w, off_map=0.0)
    delta = costs(outside) - costs(outside, weights=no_off_map)
    assert torch.isclose(delta, torch.tensor(w.off_map * (h // 2) / h), atol=1e-4)
    assert costs(clean) == costs(clean, weights=no_off_map)
    # near the goal: entering the goal circle beats stopping 0.8 m short of it
    end = path.length
    reach, stop = costs(along(end - 1.5, end), along(end - 1.5, end - 0.8), s0=end - 1.5)
    assert reach < stop - w.goal_reach / 2
