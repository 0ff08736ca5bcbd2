"""The ``causeway`` course: a narrow weaving causeway across a deep gully."""

import numpy as np
import pytest

from ado_gym.terrain.classes import SAND, STONE_DUST
from ado_gym.terrain.courses import (
    COURSE_NAMES,
    check_drivable,
    make_course,
)
from ado_gym.terrain.paths import (
    MAX_PATH_SLOPE,
    distance_to_polyline,
    footprint_slope,
    resample_polyline,
)


@pytest.fixture(scope="module")
def course():
    return make_course("causeway")


def _path_frame(course, spacing=0.05):
    """Points along the reference path and their left-pointing unit normals."""
    pts = resample_polyline(course.waypoints, spacing)
    tangent = np.gradient(pts, axis=0)
    tangent /= np.linalg.norm(tangent, axis=1, keepdims=True)
    return pts, np.stack([-tangent[:, 1], tangent[:, 0]], axis=1)


def test_registered_and_deterministic(course):
    assert "causeway" in COURSE_NAMES
    again = make_course("causeway", seed=5)  # a fixed course ignores the seed
    np.testing.assert_array_equal(course.heights, again.heights)
    np.testing.assert_array_equal(course.labels, again.labels)
    np.testing.assert_array_equal(course.waypoints, again.waypoints)
    assert course.seed is None


def test_reference_path_is_drivable_and_level(course):
    assert check_drivable(course) <= np.deg2rad(6.0) < MAX_PATH_SLOPE
    np.testing.assert_allclose(course.waypoints[0], course.start[:2])
    np.testing.assert_allclose(course.waypoints[-1], course.goal)
    assert course.contains(course.waypoints, margin=0.3).all()
    assert 8.0 < course.path_length() < 9.5
    pts, _ = _path_frame(course)
    assert np.ptp(course.height_at(pts)) < 0.03  # the causeway top is at ground level


@pytest.mark.parametrize("which", ["start", "goal"])
def test_start_and_goal_pads_are_flat(course, which):
    xy = course.start[:2] if which == "start" else course.goal
    xx, yy = course.grid_xy()
    pad = np.hypot(xx - xy[0], yy - xy[1]) < 0.3
    assert np.ptp(course.heights[pad]) < 0.01
    assert footprint_slope(course.heights, course.resolution)[pad].max() < np.deg2rad(2.0)


def test_causeway_is_narrow_stone_dust_over_a_sand_gully(course):
    pts, normal = _path_frame(course)
    in_gully = np.abs(pts[:, 0]) < 1.9
    top = course.height_at(pts[in_gully])
    assert (course.label_at(pts[in_gully]) == STONE_DUST.id).all()
    for side in (1.0, -1.0):  # half a metre to either side the ground has dropped away
        beside = pts[in_gully] + side * 0.5 * normal[in_gully]
        drop = top - course.height_at(beside)
        assert drop.min() > 0.2 and np.median(drop) > 0.35
        assert (course.label_at(beside) == SAND.id).mean() > 0.95


def test_the_causeway_is_the_only_way_across(course):
    # Inside the gully every sample near ground level lies on the causeway (within
    # 0.35 m of the path), so there is no level detour around it.
    xx, yy = course.grid_xy()
    ground = course.height_at(np.array(course.start[:2]))
    pts, _ = _path_frame(course, 0.02)
    gully = (np.abs(xx) < 2.0) & (course.heights > ground - 0.1)
    dist = distance_to_polyline(xx[gully], yy[gully], pts)
    assert dist.max() < 0.35


@pytest.mark.slow
def test_the_causeway_is_drivable_and_off_m3s_training_courses():
    """In closed loop (paper planner, seed 0) M2 reaches the goal, and M3, trained on
    ``hazards`` courses only, mispredicts here far more than M2 (the course docstring's
    and docs/world.md's account)."""
    from ado_gym.eval.drive import drive_episode

    m2, _ = drive_episode("causeway", "M2", seed=0)
    m3, _ = drive_episode("causeway", "M3", seed=0)
    assert m2.metrics["outcome"] == "success"
    assert m3.metrics["error_mean"] > 3 * m2.metrics["error_mean"]
