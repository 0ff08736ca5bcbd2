"""The v1 courses: ``proving_ground`` and the procedural ``hazards`` with frozen seed splits."""

import numpy as np
import pytest

from ado_gym.terrain.classes import ROCK, SAND
from ado_gym.terrain.courses import make_course
from ado_gym.terrain.hazard_courses import (
    APPROACH_M,
    MAX_TURN_DEG,
    PROCEDURAL_BUNKER_OFFSET,
    SAND_FLAT_MAX_SLOPE_DEG,
    SPLITS,
    TEST_SEEDS,
    TRAIN_SEEDS,
    TURN_SPAN_M,
    VALIDATION_SEEDS,
    _approach_turning_deg,
    _arc,
    _turning_deg,
    place_hazard,
)
from ado_gym.terrain.hazards import GROUND_CLEARANCE, rock_garden
from ado_gym.terrain.paths import footprint_slope, grid_cells, resample_polyline


def test_splits_are_disjoint_and_frozen():
    train, val, test = set(TRAIN_SEEDS), set(VALIDATION_SEEDS), set(TEST_SEEDS)
    assert not (train & val or train & test or val & test)
    assert SPLITS == {"train": TRAIN_SEEDS, "validation": VALIDATION_SEEDS, "test": TEST_SEEDS}
    assert (TRAIN_SEEDS.start, VALIDATION_SEEDS.start, TEST_SEEDS.start) == (0, 10_000, 20_000)


@pytest.mark.parametrize("seed", [0, 3, 10_000, 20_000, 20_007])
def test_procedural_hazard_courses(seed):
    course = make_course("hazards", seed=seed)
    again = make_course("hazards", seed=seed)
    np.testing.assert_array_equal(course.heights, again.heights)
    np.testing.assert_array_equal(course.labels, again.labels)
    assert course.extent == (-6.0, 6.0, -6.0, 6.0)
    assert 15.0 < course.path_length() < 45.0
    kinds = [h.kind for h in course.hazards]
    assert "bunker" in kinds and "rock_garden" in kinds
    assert seed != 3 or "sand_flat" in kinds  # a course whose sand flat is checked below
    starts = [h.s_start for h in course.hazards]
    assert starts == sorted(starts) and starts[0] > 1.0  # the start pad is clear
    # every hazard lies at the end of a straight approach (the generator's dense route)
    dense = resample_polyline(np.asarray(course.waypoints), 0.02)
    s = _arc(dense)
    for h in course.hazards:
        at = (h.s_start + h.s_end) / 2
        assert _approach_turning_deg(dense, s, at) <= MAX_TURN_DEG
        if h.kind == "sand_flat":  # on level ground (the relief plus the sand's roughness)
            span = dense[(s >= at - 1.5) & (s <= at + 1.5)]
            slope = np.degrees(footprint_slope(course.heights, course.resolution))
            cells = grid_cells(span, course.origin, course.resolution, slope.shape)
            assert slope[cells].max() <= SAND_FLAT_MAX_SLOPE_DEG + 1.0
        if h.kind == "bunker":  # off the route toward the map's edge: the free line is inside
            on_route = dense[np.searchsorted(s, at)]
            assert np.linalg.norm(h.centre) > np.linalg.norm(on_route)
            # the route crosses the wall near the rim: the centre 0.6-0.85 radii off it
            radius = (h.s_end - h.s_start) / 2 - 0.25
            off = np.linalg.norm(np.subtract(h.centre, on_route)) / radius
            low, high = PROCEDURAL_BUNKER_OFFSET
            assert low - 0.02 <= off <= high + 0.02
    # around three sides of the map: start and goal in adjacent corners
    (x0, y0), (x1, y1) = course.waypoints[0], course.waypoints[-1]
    assert min(abs(x1 - x0), abs(y1 - y0)) < 1.5 < max(abs(x1 - x0), abs(y1 - y0))
    assert not np.array_equal(course.heights, make_course("hazards", seed=seed + 1).heights)


def test_turning_counts_both_turns_of_a_jog():
    # straight east, a 1 m jog to the north over 2 m and back, straight east again
    route = resample_polyline(
        np.array([(0.0, 0.0), (6.0, 0.0), (7.0, 1.0), (8.0, 0.0), (12.0, 0.0)]), 0.02
    )
    s = _arc(route)
    assert _turning_deg(route, s, 0.5, 5.5) == pytest.approx(0.0, abs=1e-6)
    # the end headings agree, but the jog turns 45 + 90 + 45 degrees
    assert _turning_deg(route, s, 5.0, 10.5) == pytest.approx(180.0, abs=1.0)
    # a hazard may end its first TURN_SPAN_M just before the jog, not overlap it
    assert _approach_turning_deg(route, s, 6.0 - TURN_SPAN_M - 0.2) < MAX_TURN_DEG
    assert _approach_turning_deg(route, s, 6.0 - TURN_SPAN_M + 0.2) > MAX_TURN_DEG
    assert APPROACH_M > TURN_SPAN_M  # the straight run-in is the longer part


def test_procedural_routes_run_straight_between_their_corners():
    # three sides of the map: three legs, each straightened (paths.straighten_polyline)
    for seed in (0, 10_000, 20_000):
        route = resample_polyline(np.asarray(make_course("hazards", seed=seed).waypoints), 0.02)
        s = _arc(route)
        # about a right angle at each of the two via points, little turning anywhere else
        assert _turning_deg(route, s, 0.0, s[-1]) < 2 * 90.0 + 90.0


def test_proving_ground_is_fixed_and_runs_through_both_traps():
    course = make_course("proving_ground")
    assert course.seed is None and 30.0 < course.path_length() < 45.0
    assert [h.kind for h in course.hazards].count("bunker") == 2
    assert [h.kind for h in course.hazards].count("rock_garden") == 2
    np.testing.assert_array_equal(course.heights, make_course("proving_ground").heights)


def test_bunkers_are_sand_bowls_and_rock_gardens_have_belly_high_boulders():
    rng = np.random.default_rng(3)
    n = 121
    xs = np.linspace(-3, 3, n)
    xx, yy = np.meshgrid(xs, xs)
    route = np.stack([np.linspace(-2.5, 2.5, 251), np.zeros(251)], axis=1)
    s = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(route, axis=0), axis=1))])
    flat = np.zeros((n, n))
    labels = np.zeros((n, n), np.uint8)
    h, lab, rec = place_hazard(rng, "bunker", flat, labels, xx, yy, route, s, 2.5)
    assert rec.kind == "bunker" and rec.s_start < 2.5 < rec.s_end
    assert 0.16 <= -h.min() <= 0.24  # a bowl 16-24 cm deep
    assert (lab[h < -0.05] == SAND.id).all()  # all of it loose sand
    h, lab, rec = place_hazard(rng, "rock_garden", flat, labels, xx, yy, route, s, 2.5)
    on_route = np.abs(yy) < 0.04
    assert h[on_route].max() > GROUND_CLEARANCE  # something to hang up on
    assert (lab[on_route & (np.abs(xx) < 0.8)] == ROCK.id).all()
    with pytest.raises(ValueError, match="unknown hazard kind"):
        place_hazard(rng, "lava", flat, labels, xx, yy, route, s, 2.5)


def test_rock_garden_scatter_never_stacks_above_the_tallest_small_boulder():
    # dense enough that many of the 2-5 cm boulders overlap; without belly or tall ones
    # no point may exceed 5 cm (the taller of two overlapping counts, not their sum)
    rng = np.random.default_rng(0)
    xs = np.linspace(-2, 2, 161)
    xx, yy = np.meshgrid(xs, xs)
    route = np.stack([np.linspace(-1.5, 1.5, 151), np.zeros(151)], axis=1)
    flat = np.zeros_like(xx)
    labels = np.zeros(xx.shape, np.uint8)
    h, _ = rock_garden(rng, flat, labels, xx, yy, route, 0.8, density=60.0, belly=0, tall=0)
    assert 0.03 < h.max() <= 0.05
