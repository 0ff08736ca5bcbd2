"""Small courses built for tests, and an env that drives one of them.

The registered courses are 12 x 12 m loops that take 30-60 s of simulation; the courses
here are 6 x 6 m with a short straight route, each made to produce one thing (a bunker
that strands the wrong model, a side slope that rolls the crawler over, a route that
ends beyond the map, a start turned away from the route), so a closed-loop episode that
reaches it costs a few seconds of simulation on the lite planner (K = 256, H = 20).
"""

from __future__ import annotations

import dataclasses

import numpy as np

from ado_gym.config import TerrainConfig
from ado_gym.envs.ado_offroad import ADOOffroadEnv
from ado_gym.terrain.build import assemble, grid
from ado_gym.terrain.classes import CONCRETE
from ado_gym.terrain.course import Course
from ado_gym.terrain.hazards import Hazard, bunker
from ado_gym.terrain.paths import resample_polyline

#: 6 x 6 m at 5 cm: big enough for a 4.5 m run, small enough to build in milliseconds.
SMALL = TerrainConfig(size_m=6.0, resolution_m=0.05)
#: Where the straight routes start and end by default (x, m; y = 0).
START_X, GOAL_X = -2.5, 2.2


def straight(
    name, heights, labels, start_x=START_X, goal_x=GOAL_X, hazards=(), cfg=SMALL
) -> Course:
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
    # the span in arc length along the route, which starts at START_X
    span = (cx - radius - 0.25 - START_X, cx + radius + 0.25 - START_X)
    hazard = Hazard("bunker", *span, (cx, cy))
    return straight("bunker", heights, labels, hazards=(hazard,))


class CourseEnv(ADOOffroadEnv):
    """``ADOOffroadEnv`` on a prepared ``Course`` (the env's ``_course`` hook, overridden):
    every reset drives ``prepared``; the other kwargs are the env's (its ``course``
    name is then unused)."""

    def __init__(self, prepared: Course, render_mode=None, **kwargs) -> None:
        self._fixed_course = prepared
        super().__init__(render_mode=render_mode, **kwargs)

    def _course(self, named: int | None = None) -> Course:
        # ``named`` (the ``course_seed`` reset option) is refused by the env's reset on a
        # course without seeds, so it is always None here
        return self._fixed_course


def side_slope_course(slope_deg=50.0, half_width=1.0) -> Course:
    """Concrete tilted about the route at ``slope_deg`` (the height rises with y, clipped
    ``half_width`` m either side): the crawler rests on it at about 0.9 rad of roll, and
    driving on tips it beyond the env's 1.2 rad rollover limit within a second."""
    xx, yy, _ = grid(SMALL)
    labels = np.full(xx.shape, CONCRETE.id, np.uint8)
    heights = np.tan(np.radians(slope_deg)) * np.clip(yy, -half_width, half_width)
    return straight("side_slope", heights, labels)


def turned_start_course(yaw=0.6) -> Course:
    """Flat concrete with the crawler started ``yaw`` rad to the left of the route: the
    first plans must steer right (negative steering) to come back to the path."""
    xx, _, _ = grid(SMALL)
    labels = np.full(xx.shape, CONCRETE.id, np.uint8)
    course = straight("turned_start", np.zeros(xx.shape), labels)
    x, y, heading = course.start
    return dataclasses.replace(course, start=(x, y, heading + yaw))


def edge_course() -> Course:
    """Flat concrete whose route ends 0.4 m beyond the map's east edge: the goal cannot be
    reached before the chassis leaves the map."""
    xx, _, _ = grid(SMALL)
    labels = np.full(xx.shape, CONCRETE.id, np.uint8)
    return straight("edge", np.zeros(xx.shape), labels, start_x=0.5, goal_x=SMALL.size_m / 2 + 0.4)
