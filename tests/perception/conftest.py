"""Shared captures for the perception tests: one world, a few frames per terrain class."""

import pytest

from ado_gym.sim.world import World
from ado_gym.terrain.classes import CLASS_NAMES
from ado_gym.terrain.courses import uniform

#: Course seed of the test captures: not used by the shipped training plan.
TEST_SEED = 20_000


@pytest.fixture(scope="session")
def class_frames():
    """{class name: [3 frames]} on flat one-class courses, from fixed poses."""
    frames = {}
    world = World(uniform(CLASS_NAMES[0], seed=TEST_SEED))
    try:
        for c, name in enumerate(CLASS_NAMES):
            course = uniform(name, seed=TEST_SEED + c)
            frames[name] = []
            for pose in ((-1.0, 0.5, 0.3), (0.8, -0.6, 2.0), (0.0, 1.5, -1.8)):
                world.reset(course=course, pose=pose, settle_s=0.3)
                frames[name].append(world.capture())
    finally:
        world.close()
    return frames


@pytest.fixture
def make_world():
    """Factory for worlds that are closed after the test."""
    worlds = []

    def _make(course, **kwargs):
        world = World(course, **kwargs)
        worlds.append(world)
        return world

    yield _make
    for world in worlds:
        world.close()
