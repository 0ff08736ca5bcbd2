"""The hazards of ``ADOOffroad-v0`` have physical consequences, produced by the simulation:
loose sand strands the crawler on a slope it climbs on firm ground, a belly-high boulder
between the wheels hangs it up while the same boulder under one wheel does not, and a rock
taller than the wheel tips it over."""

import numpy as np
import pytest

from ado_gym.config import TerrainConfig
from ado_gym.sim.world import World
from ado_gym.terrain.build import assemble, grid
from ado_gym.terrain.classes import CONCRETE, ROCK, terrain_class
from ado_gym.terrain.hazards import GROUND_CLEARANCE, boulder
from ado_gym.terrain.paths import resample_polyline

CFG = TerrainConfig()


def _straight(name, heights, labels):
    xx, yy, origin = grid(CFG)
    route = resample_polyline(np.array([[-3.0, 0.0], [3.5, 0.0]]), 0.4)
    return assemble(name, CFG, 0, heights - heights.min(), labels, route, origin)


def ramp(class_name, slope_deg):
    """Concrete run-up, then ``class_name`` rising at ``slope_deg`` from x = -0.5 for 2.5 m."""
    xx, _, _ = grid(CFG)
    labels = np.full(xx.shape, CONCRETE.id, np.uint8)
    labels[xx >= -0.8] = terrain_class(class_name).id
    heights = np.tan(np.radians(slope_deg)) * np.clip(xx + 0.5, 0.0, 2.5)
    return _straight("ramp", heights, labels)


def one_boulder(height, radius, offset):
    """Rock with one boulder ``offset`` m left of the straight route at x = 0."""
    xx, yy, _ = grid(CFG)
    return _straight(
        "boulder",
        boulder(xx, yy, 0.0, offset, radius, height),
        np.full(xx.shape, ROCK.id, np.uint8),
    )


def drive(course, throttle, seconds=8.0, until_x=2.0):
    """Hold ``throttle`` straight ahead: (got past ``until_x``, max |roll|, last state)."""
    with World(course) as world:
        max_roll = 0.0
        for _ in range(int(seconds / 0.02)):
            world.apply(throttle, 0.0)
            world.simulate(0.02)
            s = world.state()
            max_roll = max(max_roll, abs(s[3]))
            if s[0] > until_x:
                return True, max_roll, s
        return False, max_roll, s


@pytest.mark.parametrize(
    "class_name, slope, through",
    [("sand", 0.0, True), ("sand", 12.0, False), ("concrete", 20.0, True), ("grass", 20.0, True)],
)
def test_loose_sand_strands_the_crawler_on_a_slope_firm_ground_climbs(class_name, slope, through):
    got_through, _, state = drive(ramp(class_name, slope), 1.0, until_x=2.5)
    assert got_through == through
    if not through:
        assert abs(state[6]) < 0.05  # stopped, not merely slow


def test_a_belly_high_boulder_between_the_wheels_hangs_the_crawler_up():
    assert 0.14 > GROUND_CLEARANCE
    between, _, state = drive(one_boulder(0.14, 0.15, 0.0), 0.6)
    assert not between and abs(state[6]) < 0.05
    under_a_wheel, roll, _ = drive(one_boulder(0.14, 0.15, 0.125), 0.6)
    assert under_a_wheel and roll > 0.15  # it tilts the crawler but lets it pass


def test_a_rock_taller_than_the_wheel_under_one_side_rolls_the_crawler():
    _, roll, _ = drive(one_boulder(0.22, 0.15, 0.125), 0.6)
    assert roll > 1.2  # the env's rollover limit
