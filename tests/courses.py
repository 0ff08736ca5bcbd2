"""Small courses built for tests, and an env that drives one of them.

The registered courses are 12 x 12 m loops that take 30-60 s of simulation; the courses
here are short straight runs through one hazard each, so a closed-loop episode that
reaches the hazard costs a few seconds of wall time on the fast planner.
"""

from __future__ import annotations

import numpy as np

from ado_gym.config import TerrainConfig
from ado_gym.envs.ado_offroad import ADOOffroadEnv
from ado_gym.terrain.build import assemble, grid
from ado_gym.terrain.classes import CONCRETE, ROCK
from ado_gym.terrain.course import Course
from ado_gym.terrain.hazards import Hazard, boulder, bunker
from ado_gym.terrain.paths import resample_polyline

#: 6 x 6 m at 5 cm: big enough for a 4.5 m run, small enough to build in milliseconds.
SMALL = TerrainConfig(size_m=6.0, resolution_m=0.05)


def straight(name, heights, labels, start_x=-2.5, goal_x=2.2, hazards=(), cfg=SMALL) -> Course:
    """A course whose reference path runs along y = 0 from ``start_x`` to ``goal_x`` (m)."""
    _, _, origin = grid(cfg)
    route = resample_polyline(np.array([[start_x, 0.0], [goal_x, 0.0]]), 0.4)
    return assemble(name, cfg, 0, heights - heights.min(), labels, route, origin, hazards)


def bunker_course(cx=0.2, offset=0.35, radius=0.85, depth=0.2, wall=0.5) -> Course:
    """Concrete with one sand bunker: the route crosses the bowl ``offset`` x ``radius`` m
    from its centre (the proving ground's first bunker, scaled down to a 4.7 m run)."""
    xx, yy, _ = grid(SMALL)
    heights = np.zeros(xx.shape)
    labels = np.full(xx.shape, CONCRETE.id, np.uint8)
    cy = offset * radius
    heights, labels = bunker(heights, labels, xx, yy, cx, cy, radius, depth, wall)
    hazard = Hazard("bunker", cx - radius - 0.25, cx + radius + 0.25, (cx, cy))
    return straight("bunker", heights, labels, hazards=(hazard,))


class CourseEnv(ADOOffroadEnv):
    """``ADOOffroadEnv`` on a prepared ``Course`` (the env's ``_course`` hook, overridden):
    every reset drives ``prepared``; the other kwargs are the env's (its ``course``
    name is then unused)."""

    def __init__(self, prepared: Course, render_mode=None, **kwargs) -> None:
        self._fixed_course = prepared
        super().__init__(render_mode=render_mode, **kwargs)

    def _course(self) -> Course:
        return self._fixed_course


def tall_rock_course(height=0.22, radius=0.15, offset=0.125) -> Course:
    """Rock with one boulder taller than the wheel ``offset`` m left of the route at x = 0,
    under the crawler's left wheels (``tests/sim/test_consequences``: it tips the crawler)."""
    xx, yy, _ = grid(SMALL)
    labels = np.full(xx.shape, ROCK.id, np.uint8)
    hazard = Hazard("rock_garden", -radius, radius, (0.0, offset))
    return straight("tall_rock", boulder(xx, yy, 0.0, offset, radius, height), labels, hazards=(hazard,))


def edge_course() -> Course:
    """Flat concrete whose route ends 0.4 m beyond the map's east edge: the goal cannot be
    reached before the chassis leaves the map."""
    xx, _, _ = grid(SMALL)
    labels = np.full(xx.shape, CONCRETE.id, np.uint8)
    return straight("edge", np.zeros(xx.shape), labels, start_x=0.5, goal_x=SMALL.size_m / 2 + 0.4)
