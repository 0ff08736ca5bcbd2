"""Exploratory driving for data collection: smooth random commands and path-following segments.

The collector switches between segment kinds every few seconds:

- ``random``: throttle and steer follow Ornstein-Uhlenbeck processes (smooth,
  band-limited), so the data covers transients, not only steady states;
- ``path``: pure pursuit along the course's reference path at a random speed,
  so the data also covers the terrain the benchmark routes cross;
- a guard overrides steering near the map edge and turns the vehicle back
  toward the centre;
- when the vehicle is stuck (a sand slope, a boulder) it backs off for a
  moment with the wheels turned, as a driver would.

All randomness comes from the generator passed in.
"""

from __future__ import annotations

import math

import numpy as np

from ado_gym.terrain.course import Course
from ado_gym.terrain.paths import resample_polyline

#: Distance from the map edge (m) below which the guard steers back inward.
EDGE_GUARD = 1.4


def pure_pursuit_steer(
    state: np.ndarray, target: np.ndarray, wheelbase: float, max_steer: float
) -> float:
    """Steer fraction in [-1, 1] that points the bicycle at ``target`` (x, y)."""
    dx, dy = target[0] - state[0], target[1] - state[1]
    alpha = math.atan2(dy, dx) - state[5]
    alpha = math.atan2(math.sin(alpha), math.cos(alpha))
    if abs(alpha) > math.pi / 2:  # target behind: pure pursuit's steer vanishes; full lock
        return math.copysign(1.0, alpha)
    dist = max(math.hypot(dx, dy), 1e-3)
    delta = math.atan2(2.0 * wheelbase * math.sin(alpha), dist)
    return float(np.clip(delta / max_steer, -1.0, 1.0))


class Explorer:
    """Produces one (throttle, steer) per control cycle for a course.

    Args:
        course: the course being driven.
        rng: numpy generator (the collector's, seeded per episode).
        control_period: s between calls.
    """

    def __init__(
        self,
        course: Course,
        rng: np.random.Generator,
        control_period: float,
        wheelbase: float = 0.32,
        max_steer: float = 0.5,
    ) -> None:
        self.course = course
        self.rng = rng
        self.dt = control_period
        self.wheelbase = wheelbase
        self.max_steer = max_steer
        self.path = resample_polyline(course.waypoints, 0.1)
        self.throttle, self.steer = 0.0, 0.0
        self._segment_left = 0.0
        self._kind = "random"
        self._stuck_s = 0.0
        self._recover_s = 0.0
        self._new_segment()

    def _new_segment(self) -> None:
        r = self.rng
        self._kind = "path" if r.random() < 0.4 else "random"
        self._segment_left = r.uniform(2.0, 5.0)
        self._mean_throttle = r.choice(
            [r.uniform(0.2, 1.0), r.uniform(0.5, 1.0), r.uniform(-0.6, -0.2)], p=[0.55, 0.37, 0.08]
        )
        self._throttle_sigma = r.uniform(0.05, 0.5)
        self._steer_sigma = r.uniform(0.2, 1.0)
        self._tau = r.uniform(0.3, 1.5)  # OU time constant, s

    def _ou(self, value: float, mean: float, sigma: float) -> float:
        """One Ornstein-Uhlenbeck step with stationary std ``sigma``."""
        a = math.exp(-self.dt / self._tau)
        return a * value + (1 - a) * mean + sigma * math.sqrt(1 - a * a) * self.rng.normal()

    def _edge_guard(self, state: np.ndarray) -> float | None:
        xmin, xmax, ymin, ymax = self.course.extent
        x, y = state[0], state[1]
        if min(x - xmin, xmax - x, y - ymin, ymax - y) > EDGE_GUARD:
            return None
        centre = np.array([(xmin + xmax) / 2, (ymin + ymax) / 2])
        return pure_pursuit_steer(state, centre, self.wheelbase, self.max_steer)

    def __call__(self, state: np.ndarray) -> tuple[float, float]:
        """Next command for the vehicle ``state`` (12,)."""
        if self._recover_s > 0:
            self._recover_s -= self.dt
            return self.throttle, self.steer
        commanded = abs(self.throttle) > 0.2
        self._stuck_s = self._stuck_s + self.dt if commanded and abs(state[6]) < 0.05 else 0.0
        if self._stuck_s > 1.5:
            self._stuck_s, self._recover_s = 0.0, self.rng.uniform(1.0, 2.0)
            self.throttle = -0.8 if self.throttle > 0 else 0.8
            self.steer = float(self.rng.choice([-1.0, 1.0]))
            return self.throttle, self.steer
        self._segment_left -= self.dt
        if self._segment_left <= 0:
            self._new_segment()
        self.throttle = float(
            np.clip(self._ou(self.throttle, self._mean_throttle, self._throttle_sigma), -1, 1)
        )
        if self._kind == "path":
            d = np.hypot(self.path[:, 0] - state[0], self.path[:, 1] - state[1])
            ahead = min(int(np.argmin(d)) + 8, len(self.path) - 1)  # 0.8 m look-ahead
            target = pure_pursuit_steer(state, self.path[ahead], self.wheelbase, self.max_steer)
            self.steer = float(np.clip(target + 0.15 * self.rng.normal(), -1, 1))
            self.throttle = abs(self.throttle)
        else:
            self.steer = float(np.clip(self._ou(self.steer, 0.0, self._steer_sigma), -1, 1))
        guard = self._edge_guard(state)
        if guard is not None:  # drive forward, back toward the centre
            self.throttle, self.steer = 0.7, guard
        return self.throttle, self.steer
