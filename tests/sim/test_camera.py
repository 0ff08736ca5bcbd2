import numpy as np

from ado_gym.config import CameraConfig
from ado_gym.sim.camera import unproject
from ado_gym.terrain.classes import TERRAIN_CLASSES
from ado_gym.terrain.courses import make_course, uniform


def test_frame_shapes_and_metric_depth(make_world):
    world = make_world(uniform("concrete"))
    frame = world.capture()
    cfg = world.camera_config
    assert frame.rgb.shape == (cfg.height, cfg.width, 3) and frame.rgb.dtype == np.uint8
    assert frame.depth.shape == (cfg.height, cfg.width) and frame.depth.dtype == np.float32
    assert (frame.depth >= cfg.near - 1e-4).all() and (frame.depth <= cfg.far + 1e-3).all()
    assert frame.intrinsics.shape == (3, 3) and frame.pose.shape == (4, 4)


def test_unprojected_pixels_lie_on_the_ground(make_world):
    course = make_course("testbed")
    world = make_world(course)
    frame = world.capture()
    pts = unproject(frame)
    hit = frame.depth < world.camera_config.far * 0.99
    assert hit.mean() > 0.5  # the camera looks at the ground
    err = pts[hit][:, 2] - course.height_at(pts[hit][:, :2])
    assert np.median(np.abs(err)) < 0.02
    # the ground seen is ahead of the vehicle (it faces +x at the testbed start)
    assert (pts[hit][:, 0] > world.state()[0]).mean() > 0.95


def test_camera_sees_the_class_in_front(make_world):
    """Each class looks like its texture through the camera (TinyRenderer shades it a bit)."""
    means = []
    for cls in TERRAIN_CLASSES:
        world = make_world(uniform(cls.name), camera=CameraConfig(width=48, height=36))
        mean = world.capture().rgb[18:].reshape(-1, 3).mean(0)  # lower half: ground
        ratio = mean / np.asarray(cls.texture.base_rgb)
        assert (ratio > 0.6).all() and (ratio < 1.1).all(), (cls.name, ratio)
        means.append(mean)
    dists = [np.linalg.norm(means[i] - means[j]) for i in range(5) for j in range(i + 1, 5)]
    assert min(dists) > 15


def test_capture_is_deterministic_and_does_not_disturb_physics(make_world):
    a = make_world(uniform("grass"))
    b = make_world(uniform("grass"))
    np.testing.assert_array_equal(a.capture().rgb, b.capture().rgb)
    for _ in range(10):
        a.capture()
        for w in (a, b):
            w.apply(1.0, 0.2)
            w.simulate(0.02)
    np.testing.assert_array_equal(a.state(), b.state())
