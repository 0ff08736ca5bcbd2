import numpy as np

from ado_gym.terrain.classes import TERRAIN_CLASSES
from ado_gym.terrain.course import Course
from ado_gym.terrain.courses import make_course


def test_heightfield_matches_course_heights_under_ray_casts(make_world):
    course = make_course("testbed")
    world = make_world(course)
    rng = np.random.default_rng(0)
    ny, nx = course.shape
    iy, ix = rng.integers(1, ny - 1, 60), rng.integers(1, nx - 1, 60)  # edges may miss
    xx, yy = course.grid_xy()
    starts = [[xx[a, b], yy[a, b], 5.0] for a, b in zip(iy, ix, strict=True)]
    ends = [[xx[a, b], yy[a, b], -5.0] for a, b in zip(iy, ix, strict=True)]
    hits = world.client.rayTestBatch(starts, ends)
    z = np.array([h[3][2] for h in hits])
    bodies = {h[0] for h in hits}
    np.testing.assert_allclose(z, course.heights[iy, ix], atol=2e-3)
    assert world.terrain_body in bodies


def _quadrant_course():
    """A 4 x 4 m flat course whose quadrants carry different classes."""
    n = 81
    labels = np.zeros((n, n), dtype=np.uint8)
    labels[: n // 2, : n // 2] = 0  # south-west: concrete
    labels[: n // 2, n // 2 :] = 2  # south-east: sand
    labels[n // 2 :, : n // 2] = 1  # north-west: grass
    labels[n // 2 :, n // 2 :] = 4  # north-east: rock
    return Course(
        name="quadrants",
        heights=np.zeros((n, n)),
        labels=labels,
        resolution=0.05,
        origin=(-2.0, -2.0),
        start=(0.0, 0.0, 0.0),
        goal=(1.0, 1.0),
        waypoints=np.array([[0.0, 0.0], [1.0, 1.0]]),
    )


def test_texture_orientation_in_a_top_down_render(make_world):
    """PyBullet's own renderer, looking straight down, sees each class where its labels are."""
    world = make_world(_quadrant_course())
    c = world.client
    c.removeBody(world.vehicle.body)  # keep the view clear
    size = 64
    view = c.computeViewMatrix([0, 0, 6.0], [0, 0, 0], [0, 1, 0])  # image up = +y (north)
    proj = c.computeProjectionMatrixFOV(2 * np.degrees(np.arctan(2.0 / 6.0)), 1.0, 1.0, 10.0)
    _, _, rgba, _, _ = c.getCameraImage(size, size, view, proj, renderer=c.ER_TINY_RENDERER)
    img = np.asarray(rgba, np.uint8).reshape(size, size, 4)[..., :3].astype(float)
    q = size // 4
    expected = {(q, q): 1, (q, 3 * q): 4, (3 * q, q): 0, (3 * q, 3 * q): 2}  # (row, col): class
    for (row, col), cls in expected.items():
        mean = img[row - 4 : row + 4, col - 4 : col + 4].reshape(-1, 3).mean(0)
        nearest = np.argmin([np.linalg.norm(mean - t.texture.base_rgb) for t in TERRAIN_CLASSES])
        assert nearest == cls, f"pixel {(row, col)} looks like {TERRAIN_CLASSES[nearest].name}"
