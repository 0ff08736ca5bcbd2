import math

import numpy as np
import pytest
import torch

from ado_gym.dynamics.terrain_map import TerrainMap, bilinear
from ado_gym.terrain.courses import make_course


def plane_map(p=0.2, q=-0.1, n=81, res=0.05):
    xs = torch.arange(n) * res - 2.0
    yy, xx = torch.meshgrid(xs, xs, indexing="ij")
    return TerrainMap(p * xx + q * yy + 0.3, (-2.0, -2.0), res)


def test_bilinear_matches_course_lookup():
    course = make_course("testbed")
    tm = TerrainMap.from_course(course)
    rng = np.random.default_rng(0)
    pts = rng.uniform(-3.9, 3.9, size=(500, 2))
    ours = tm.height(torch.from_numpy(pts).float()).numpy()
    np.testing.assert_allclose(ours, course.height_at(pts), atol=2e-4)


def test_bilinear_is_exact_on_a_plane_and_keeps_batch_shape():
    tm = plane_map()
    xy = torch.rand(7, 5, 2) * 3 - 1.5
    h = tm.height(xy)
    assert h.shape == (7, 5)
    torch.testing.assert_close(h, 0.2 * xy[..., 0] - 0.1 * xy[..., 1] + 0.3, atol=1e-5, rtol=0)


def test_multichannel_bilinear_and_semantics():
    course = make_course("flat")
    tm = TerrainMap.from_course(course)
    xy = torch.tensor([[-3.0, -3.0], [2.0, 1.0]])
    probs = tm.semantic(xy)
    assert probs.shape == (2, 5)
    torch.testing.assert_close(probs.sum(-1), torch.ones(2))
    field = torch.stack([tm.heights, 2 * tm.heights])
    out = bilinear(field, tm.origin, tm.resolution, xy)
    torch.testing.assert_close(out[:, 1], 2 * out[:, 0])


def test_rotated_patches_follow_the_heading():
    tm = plane_map(p=0.2, q=0.0)
    centre = torch.tensor([[0.0, 0.0], [0.0, 0.0]])
    yaw = torch.tensor([0.0, math.pi / 2])
    patch = tm.patches(centre, yaw, size=9)
    assert patch.shape == (2, 1, 9, 9)
    assert patch[0, 0, 4, 4].abs() < 1e-5  # relative to the centre height
    # facing +x the height rises along the patch rows (forward); facing +y it is flat there
    assert patch[0, 0, -1, 4] - patch[0, 0, 0, 4] == pytest.approx(0.2 * 0.4, abs=1e-4)
    assert abs(patch[1, 0, -1, 4] - patch[1, 0, 0, 4]) < 1e-4
    # columns run along the vehicle's left; facing +y, left is -x, so column 0 lies at +x
    assert patch[1, 0, 4, 0] - patch[1, 0, 4, -1] == pytest.approx(0.2 * 0.4, abs=1e-4)


def test_noise_is_seeded():
    course = make_course("flat")
    a = TerrainMap.from_course(course, 0.01, torch.Generator().manual_seed(1))
    b = TerrainMap.from_course(course, 0.01, torch.Generator().manual_seed(1))
    torch.testing.assert_close(a.heights, b.heights)
    assert (a.heights - torch.tensor(course.heights)).std() == pytest.approx(0.01, rel=0.1)


def test_bad_shapes_raise():
    with pytest.raises(ValueError, match="heights must be"):
        TerrainMap(torch.zeros(5), (0, 0), 0.1)
    with pytest.raises(ValueError, match="semantics must be"):
        TerrainMap(torch.zeros(5, 5), (0, 0), 0.1, torch.zeros(5, 4, 4))


@pytest.mark.parametrize(
    "channels, threads, n, entry_channels",
    [
        (6, 3, 1001, 2),  # split by channel: 3 threads x 2 channels
        (3, 2, 1001, 3),  # by point, unequal chunks (padded)
        (3, 2, 1002, 3),  # by point, equal chunks
    ],
)
def test_split_grid_sample_equals_one_batch_bit_for_bit(
    monkeypatch, channels, threads, n, entry_channels
):
    import ado_gym.dynamics.terrain_map as terrain_map
    from ado_gym.dynamics.terrain_map import grid_sample_points

    g = torch.Generator().manual_seed(2)
    field = torch.randn(channels, 40, 50, generator=g)
    old_threads = torch.get_num_threads()

    def read(f, grid, split: bool):
        for name in ("SPLIT_POINTS", "SPLIT_CHANNEL_POINTS"):
            monkeypatch.setattr(terrain_map, name, 1 if split else 10**9)
        torch.set_num_threads(threads)
        try:
            return grid_sample_points(f, grid)
        finally:
            torch.set_num_threads(old_threads)

    entries = []  # (batch size, channels per entry, points)
    grid_sample = terrain_map.F.grid_sample

    def counting(fields, points, **kwargs):
        entries.append((fields.shape[0], fields.shape[1], points.shape[1]))
        return grid_sample(fields, points, **kwargs)

    monkeypatch.setattr(terrain_map.F, "grid_sample", counting)
    grid = torch.rand(n, 2, generator=g) * 2.4 - 1.2  # some points off the grid
    whole, split = read(field, grid, False), read(field, grid, True)
    points_per_entry = n if entry_channels < channels else -(-n // threads)
    assert entries == [(1, channels, n), (threads, entry_channels, points_per_entry)]
    assert whole.shape == split.shape == (channels, n)
    assert torch.equal(whole, split)
    # a non-contiguous field splits the same way (dim 0 always splits into a view)
    strided = field.transpose(1, 2).contiguous().transpose(1, 2)
    assert torch.equal(read(strided, grid, True), whole)
    assert entries[-1] == entries[1]
    # under autograd it does not split, so the field's gradient keeps its summation order
    grads = []
    for want_split in (False, True):
        f = field.clone().requires_grad_()
        with torch.enable_grad():
            read(f, grid, want_split).sum().backward()
        grads.append(f.grad)
    assert torch.equal(*grads)
    # and it is the bilinear value: exact at a grid node
    node = torch.tensor([[-1.0, -1.0]])
    assert torch.equal(grid_sample_points(field, node)[:, 0], field[:, 0, 0])
