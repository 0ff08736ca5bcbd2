import numpy as np
import pytest

from ado_gym.config import TerrainConfig
from ado_gym.terrain.classes import CLASS_NAMES, GRASS, ROCK, SAND, terrain_class
from ado_gym.terrain.courses import COURSE_NAMES, check_drivable, make_course, uniform
from ado_gym.terrain.noise import gaussian_bump
from ado_gym.terrain.paths import (
    MAX_PATH_SLOPE,
    astar,
    drivable_mask,
    footprint_slope,
    path_max_slope,
    resample_polyline,
    straighten_polyline,
    traversal_cost,
)


@pytest.fixture(scope="module")
def courses():
    return {name: make_course(name) for name in COURSE_NAMES}


def test_procedural_is_deterministic_per_seed_and_differs_across_seeds():
    a, b = make_course("procedural", seed=3), make_course("procedural", seed=3)
    np.testing.assert_array_equal(a.heights, b.heights)
    np.testing.assert_array_equal(a.labels, b.labels)
    np.testing.assert_array_equal(a.waypoints, b.waypoints)
    c = make_course("procedural", seed=4)
    assert np.abs(a.heights - c.heights).mean() > 0.01
    assert (a.labels != c.labels).mean() > 0.2


def test_fixed_courses_do_not_depend_on_seed():
    a, b = make_course("testbed", seed=1), make_course("testbed", seed=2)
    np.testing.assert_array_equal(a.heights, b.heights)


def test_unknown_course_lists_valid_names():
    with pytest.raises(ValueError, match="valid courses: testbed, flat, rocky, procedural"):
        make_course("moon")


@pytest.mark.parametrize("seed", [-1, 1.5, "3", True])
def test_a_bad_course_seed_is_one_line(seed):
    with pytest.raises(ValueError, match="course seed must be an integer >= 0"):
        make_course("hazards", seed=seed)


@pytest.mark.parametrize(
    "kwargs",
    [
        dict(size_m=8.0, resolution_m=0.07),
        dict(size_m=-1.0),
        dict(resolution_m=0.0),
        dict(size_m=0.5, resolution_m=0.05),
    ],
)
def test_invalid_grid_raises(kwargs):
    with pytest.raises(ValueError, match="resolution_m|size_m"):
        TerrainConfig(**kwargs)


def test_other_resolution_builds():
    course = make_course("testbed", config=TerrainConfig(size_m=8.0, resolution_m=0.1))
    assert course.heights.shape == (81, 81)


@pytest.mark.parametrize("name", COURSE_NAMES)
def test_named_course_goal_is_reachable(courses, name):
    course = courses[name]
    # Independent of the stored path: A* on the drivable cells from start to goal.
    mask = drivable_mask(course.heights, course.resolution)
    cost = np.where(mask, 1.0, np.inf)

    def cell(xy):
        return (
            int(round((xy[1] - course.origin[1]) / course.resolution)),
            int(round((xy[0] - course.origin[0]) / course.resolution)),
        )

    assert (
        astar(
            cost[::2, ::2],
            tuple(v // 2 for v in cell(course.start[:2])),
            tuple(v // 2 for v in cell(course.goal)),
        )
        is not None
    )
    # and the reference path itself is drivable (on the hazard courses it runs into the
    # hazards on purpose: see terrain.hazard_courses), starts at start and ends at the goal
    if not course.hazards:
        assert check_drivable(course) <= MAX_PATH_SLOPE
    np.testing.assert_allclose(course.waypoints[0], course.start[:2])
    np.testing.assert_allclose(course.waypoints[-1], course.goal)
    assert course.contains(course.waypoints, margin=0.3).all()


#: A 6 x 6 m grid at 5 cm for the straightening tests: (xx, yy) sample positions, origin.
RES = 0.05
_XS = -3.0 + RES * np.arange(120)
XX, YY = np.meshgrid(_XS, _XS)
ORIGIN = (_XS[0], _XS[0])


def straightened(points: np.ndarray, heights: np.ndarray) -> np.ndarray:
    return straighten_polyline(points, traversal_cost(heights, RES), RES, ORIGIN)


def test_straighten_polyline_cuts_jogs_on_level_ground_and_keeps_around_a_steep_hill():
    zigzag = np.array([(-2.0 + 0.4 * i, 0.3 * (i % 2)) for i in range(11)])
    out = straightened(zigzag, np.zeros(XX.shape))
    np.testing.assert_array_equal(out[[0, -1]], zigzag[[0, -1]])
    assert len(out) == 2  # one straight segment: nothing on level ground to go around
    # a hill too steep to drive (footprint slope > MAX_PATH_SLOPE) between two points
    hill = gaussian_bump(XX, YY, 0.0, 0.0, radius=0.5, height=1.0)
    assert footprint_slope(hill, RES).max() > MAX_PATH_SLOPE
    around = np.array([(-2.0, 0.0), (-1.0, 1.5), (0.0, 2.0), (1.0, 1.5), (2.0, 0.0)])
    out = straightened(around, hill)
    np.testing.assert_array_equal(out[[0, -1]], around[[0, -1]])
    on_hill = path_max_slope(hill, RES, ORIGIN, out)
    assert len(out) > 2 and on_hill <= MAX_PATH_SLOPE  # no shortcut over the hill


def test_straighten_polyline_does_not_trade_a_detour_for_a_climb():
    # a small drivable hump: crossing it is shorter and, per metre, cheaper in all than
    # the way round, but steeper than anything the way round meets
    hump = gaussian_bump(XX, YY, 0.0, 0.0, radius=0.35, height=0.1)
    assert 0.1 < footprint_slope(hump, RES).max() < MAX_PATH_SLOPE
    around = resample_polyline(np.array([(-2.0, 0.0), (-0.8, 1.0), (0.8, 1.0), (2.0, 0.0)]), 0.4)
    out = straightened(around, hump)
    steepest = path_max_slope(hump, RES, ORIGIN, out)
    assert steepest <= path_max_slope(hump, RES, ORIGIN, around) + 1e-12
    assert len(out) > 2  # it still bends round the hump


@pytest.mark.parametrize("seed", range(6))
def test_procedural_paths_are_drivable(seed):
    course = make_course("procedural", seed=seed)
    assert check_drivable(course) <= MAX_PATH_SLOPE
    assert course.path_length() > 6.0


def test_testbed_matches_the_paper_setup(courses):
    course = courses["testbed"]
    assert 0.55 <= course.heights.max() - course.heights.min() <= 0.72
    assert (course.class_fractions() > 0.03).all(), "all five classes appear"
    along = course.label_at(resample_polyline(course.waypoints, 0.05))
    share = np.bincount(along, minlength=len(CLASS_NAMES)) / len(along)
    assert share[SAND.id] > 0.1 and share[ROCK.id] > 0.1 and share[GRASS.id] > 0.1
    # the rocky stretch climbs: path heights on rock are well above the start
    on_rock = course.height_at(resample_polyline(course.waypoints, 0.05))[along == ROCK.id]
    assert on_rock.max() - course.height_at(np.array(course.start[:2])) > 0.35


def test_flat_and_rocky_content(courses):
    flat = courses["flat"].class_fractions()
    assert flat[[0, 1]].sum() == pytest.approx(1.0)
    assert np.ptp(courses["flat"].heights) < 0.1
    assert courses["rocky"].class_fractions()[ROCK.id] > 0.6


def test_height_and_label_lookup_are_exact_at_samples(courses):
    course = courses["testbed"]
    xx, yy = course.grid_xy()
    idx = (np.array([0, 10, 80, 160]), np.array([5, 100, 33, 160]))
    pts = np.stack([xx[idx], yy[idx]], axis=-1)
    np.testing.assert_allclose(course.height_at(pts), course.heights[idx], atol=1e-6)
    np.testing.assert_array_equal(course.label_at(pts), course.labels[idx])
    # bilinear midway between two samples along x
    mid = (pts[1] + np.array([course.resolution / 2, 0.0]))[None]
    expected = 0.5 * (course.heights[10, 100] + course.heights[10, 101])
    np.testing.assert_allclose(course.height_at(mid), [expected], atol=1e-6)


def test_course_arrays_are_read_only(courses):
    with pytest.raises(ValueError):
        courses["flat"].heights[0, 0] = 1.0


def test_terrain_class_lookup():
    assert terrain_class("sand") is SAND and terrain_class(4) is ROCK
    with pytest.raises(ValueError, match="valid classes: 0=concrete"):
        terrain_class("lava")


def test_uniform_course_has_one_class_and_the_slope():
    course = uniform("concrete", slope_rad=0.2)
    assert (course.labels == 0).all()
    gy, gx = np.gradient(course.heights.astype(float), course.resolution)
    assert np.median(gx) == pytest.approx(np.tan(0.2), rel=0.02)
