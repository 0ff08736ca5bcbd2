import pytest

from ado_gym.sim.world import World
from ado_gym.terrain.courses import uniform


@pytest.fixture
def make_world():
    """Factory for worlds that are closed after the test."""
    worlds = []

    def _make(course=None, **kwargs):
        world = World(course if course is not None else uniform("concrete"), **kwargs)
        worlds.append(world)
        return world

    yield _make
    for world in worlds:
        world.close()


def drive(world, throttle, steer, seconds, control_hz=50.0):
    """Hold a command for ``seconds``; returns the (T, 12) states after each cycle."""
    import numpy as np

    states = []
    for _ in range(int(round(seconds * control_hz))):
        world.apply(throttle, steer)
        world.simulate(1.0 / control_hz)
        states.append(world.state())
    return np.array(states)
