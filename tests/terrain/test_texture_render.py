import numpy as np

from ado_gym.terrain.classes import TERRAIN_CLASSES
from ado_gym.terrain.courses import make_course
from ado_gym.terrain.render import TopDownView, save_rgb
from ado_gym.terrain.texture import paint_texture


def test_each_class_paints_its_own_colour():
    labels = np.repeat(np.arange(5, dtype=np.uint8), 20)[None].repeat(20, 0)  # 5 stripes along x
    tex = paint_texture(labels, px_per_cell=2, seed=0)
    assert tex.shape == (40, 200, 3) and tex.dtype == np.uint8
    means = [tex[:, 40 * c + 8 : 40 * c + 32].reshape(-1, 3).mean(0) for c in range(5)]
    for cls, mean in zip(TERRAIN_CLASSES, means, strict=True):
        assert np.abs(mean - np.array(cls.texture.base_rgb)).max() < 25, cls.name
    # classes are distinguishable from each other by colour alone
    dists = [np.linalg.norm(means[i] - means[j]) for i in range(5) for j in range(i + 1, 5)]
    assert min(dists) > 15


def test_top_down_view_is_north_up(tmp_path):
    course = make_course("testbed")
    view = TopDownView(course, px_per_m=20)
    h, w = view.size
    assert (h, w) == (160, 160)
    # world north-west corner -> pixel (0, 0); south-east -> bottom right
    xmin, xmax, ymin, ymax = course.extent
    np.testing.assert_array_equal(view.to_px(np.array([xmin, ymax])), [0, 0])
    np.testing.assert_array_equal(view.to_px(np.array([xmax, ymin])), [w, h])
    img = view.course_image()
    assert img.shape == (h, w, 3)
    # the goal circle (red) is drawn near the goal pixel
    gx, gy = view.to_px(np.array(course.goal))
    patch = img[max(gy - 10, 0) : gy + 10, max(gx - 10, 0) : gx + 10].reshape(-1, 3).astype(int)
    assert ((patch[:, 0] > 200) & (patch[:, 1] < 100)).any()
    out = tmp_path / "c.png"
    save_rgb(str(out), img)
    assert out.stat().st_size > 1000
    assert not list(tmp_path.glob(".tmp-*")), "no temp file left behind"


def _nearest_class(rgb):
    return int(
        np.argmin(
            [np.linalg.norm(np.asarray(rgb, float) - c.texture.base_rgb) for c in TERRAIN_CLASSES]
        )
    )


def test_top_down_view_puts_classes_where_the_labels_say():
    course = make_course("testbed")
    view = TopDownView(course, px_per_m=20)
    img = view.image()
    hits = 0
    for xy in [(-3.0, -3.0), (1.8, -2.6), (0.4, 2.4), (3.3, 0.5), (-2.5, 0.5)]:
        xy = np.array(xy)
        col, row = view.to_px(xy)
        rgb = img[row - 2 : row + 3, col - 2 : col + 3].reshape(-1, 3).mean(0)
        hits += _nearest_class(rgb) == int(course.label_at(xy))
    assert hits >= 4
