"""SemanticMap arithmetic and projecting patches through the depth image onto the right cells."""

import numpy as np
import pytest

from ado_gym.config import CameraConfig
from ado_gym.perception.features import ground_mask, patch_features
from ado_gym.perception.projection import patch_centres, patch_ground_points, patch_index_image
from ado_gym.perception.semantic_map import SemanticMap
from ado_gym.sim.camera import unproject
from ado_gym.terrain.courses import uniform

FAR = CameraConfig().far
EXTENT = (-4.0, 4.0, -4.0, 4.0)


def test_unseen_cells_are_uniform_and_unobserved():
    m = SemanticMap(EXTENT, resolution=0.1, k=4)
    assert m.shape == (81, 81)  # the max edge (x = 4) still falls into a cell
    xy = np.array([[0.0, 0.0], [3.99, -3.99], [4.0, 4.0]])
    np.testing.assert_allclose(m.sample(xy), 0.25)
    assert not m.observed(xy).any() and m.observed_fraction() == 0.0


def test_update_is_a_capped_running_weighted_average():
    m = SemanticMap(EXTENT, resolution=0.5, k=2, max_count=3.0)
    # Two points in one cell, one frame: averaged into one observation of weight 0.75.
    n = m.update(
        np.array([[0.1, 0.1], [0.2, 0.3]]), np.array([[1.0, 0.0], [0.0, 1.0]]), np.array([1.0, 0.5])
    )
    assert n == 1
    iy, ix, inside = m.cell_index(np.array([0.1, 0.1]))
    assert inside
    q = (1.0 * np.array([1, 0]) + 0.5 * np.array([0, 1])) / 1.5
    np.testing.assert_allclose(m.probs[iy, ix], q)
    assert m.count[iy, ix] == pytest.approx(0.75)
    m.update(np.array([[0.3, 0.4]]), np.array([[0.0, 1.0]]))
    np.testing.assert_allclose(m.probs[iy, ix], (0.75 * q + np.array([0, 1])) / 1.75)
    for _ in range(10):
        m.update(np.array([[0.3, 0.4]]), np.array([[0.0, 1.0]]))
    assert m.count[iy, ix] == 3.0  # capped: later views keep a weight of 1/4 at least
    np.testing.assert_allclose(m.probs.sum(axis=-1), 1.0)
    before = m.probs[iy, ix, 0]
    m.update(np.array([[0.3, 0.4]]), np.array([[1.0, 0.0]]))
    assert m.probs[iy, ix, 0] == pytest.approx((3.0 * before + 1.0) / 4.0)


def test_outside_points_and_bad_inputs():
    m = SemanticMap(EXTENT, resolution=0.1, k=3)
    assert m.update(np.array([[9.0, 0.0], [0.0, -4.5]]), np.full((2, 3), 1 / 3)) == 0
    assert m.observed_fraction() == 0.0
    with pytest.raises(ValueError, match="probs"):
        m.update(np.zeros((2, 2)), np.zeros((2, 4)))
    with pytest.raises(ValueError, match="weights"):
        m.update(np.zeros((1, 2)), np.ones((1, 3)) / 3, np.array([-1.0]))
    with pytest.raises(ValueError, match="extent"):
        SemanticMap((1.0, 0.0, 0.0, 1.0))
    with pytest.raises(ValueError, match="mode"):
        m.sample(np.zeros(2), mode="cubic")


def test_sample_nearest_and_bilinear():
    m = SemanticMap((0.0, 1.0, 0.0, 1.0), resolution=0.5, k=2)  # 3 x 3 cells
    m.update(np.array([[0.25, 0.25]]), np.array([[1.0, 0.0]]))
    m.update(np.array([[0.75, 0.25]]), np.array([[0.0, 1.0]]))
    np.testing.assert_allclose(m.sample(np.array([0.3, 0.3]), mode="nearest"), [1, 0])
    np.testing.assert_allclose(m.sample(np.array([0.25, 0.25])), [1, 0])  # a cell centre
    np.testing.assert_allclose(m.sample(np.array([0.5, 0.25])), [0.5, 0.5])  # half-way
    np.testing.assert_allclose(m.sample(np.array([[5.0, 5.0]])), [[0.5, 0.5]])  # outside
    assert m.sample(np.zeros((4, 7, 2))).shape == (4, 7, 2)
    assert m.observed(np.array([[0.3, 0.3], [0.3, 0.8]])).tolist() == [True, False]
    assert m.channels().shape == (2, 3, 3)
    m.clear()
    assert m.observed_fraction() == 0.0


def test_patch_index_image_tiles_the_grid():
    pixels = np.array([[4.0, 4.0], [12.0, 20.0]])
    index = patch_index_image((24, 20), pixels, 8)
    assert (index[:8, :8] == 0).all() and (index[16:24, 8:16] == 1).all()
    assert (index[:, 16:] == -1).all() and (index == -1).sum() == 24 * 20 - 128
    with pytest.raises(ValueError, match="outside"):
        patch_index_image((24, 20), np.array([[30.0, 4.0]]), 8)


@pytest.mark.parametrize("yaw", [0.0, np.pi / 2, -2.5])
def test_a_patch_lands_on_the_ground_cell_it_sees(make_world, yaw):
    """On a flat course, the bottom-centre patch is 0.2-0.6 m straight ahead of the robot,
    and the map cells updated from it are exactly the cells under its ground pixels."""
    course = uniform("concrete")
    world = make_world(course)
    x0, y0 = 0.7, -1.2
    world.reset(pose=(x0, y0, yaw), settle_s=0.3)
    frame = world.capture()
    _, pixels = patch_features(frame.rgb, ground_mask(frame.depth, FAR))
    bottom = np.flatnonzero((pixels[:, 1] == 68.0) & (pixels[:, 0] == 44.0))
    assert len(bottom) == 1
    centre = patch_centres(frame, pixels[bottom])[0]
    # the same world point unproject gives for the pixel holding the centre (row 68, col 44)
    np.testing.assert_allclose(centre, unproject(frame)[68, 44], atol=0.01)
    rel = centre[:2] - world.state()[:2]
    heading = np.array([np.cos(yaw), np.sin(yaw)])
    forward = rel @ heading
    lateral = rel @ np.array([-heading[1], heading[0]])
    assert 0.2 < forward < 0.6 and abs(lateral) < 0.05, (forward, lateral)
    assert abs(centre[2] - course.height_at(centre[:2])) < 0.01

    points, patch, distance = patch_ground_points(frame, pixels, 8, FAR)
    np.testing.assert_allclose(distance, np.linalg.norm(points - frame.pose[:3, 3], axis=1))
    assert distance.min() > 0.2  # nothing closer than the ground in front of the bumper
    mine = points[patch == bottom[0], :2]
    assert len(mine) == 64
    m = SemanticMap(course.extent, resolution=0.1, k=5)
    probs = np.zeros((len(mine), 5))
    probs[:, 3] = 1.0
    n = m.update(mine, probs)
    iy, ix, _ = m.cell_index(mine)
    expected = set(zip(iy.tolist(), ix.tolist(), strict=True))
    assert n == len(expected) >= 1
    assert set(zip(*np.nonzero(m.count > 0), strict=True)) == expected
    assert m.observed(centre[:2]) and m.sample(centre[:2], mode="nearest")[3] == 1.0
    assert not m.observed(world.state()[:2] - 0.5 * heading)  # behind the robot: unseen
