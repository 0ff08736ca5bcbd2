"""A training env that drives a fixed list of courses in turn, one per reset.

An ``ADOOffroadProcedural-v0`` env draws each reset's course from the whole of its
``course_split`` (or drives its one ``course_seed``). Online training on a protocol's
training courses (``eval.leaderboard``) must see those courses only; ``CourseCycle``
names the next one of them in the reset option ``course_seed`` at every reset, wrapping
around at the end. The other draws of a reset (start jitter, planner noise seed) still
come from the env's ``np_random``.
"""

from __future__ import annotations

import gymnasium as gym

from ado_gym.errors import ConfigError


class CourseCycle(gym.Wrapper):
    """Reset ``k`` drives ``courses[(offset + k) % len(courses)]`` of the env's
    ``course_split``.

    Args:
        env: a hazards-course env (``course="hazards"``).
        courses: course seeds of its ``course_split``, checked at each reset by the env.
        offset: the index of the first reset's course (parallel envs start apart).

    Raises:
        ConfigError: no courses, or a caller's reset option that names a course itself.
    """

    def __init__(self, env: gym.Env, courses, offset: int = 0) -> None:
        super().__init__(env)
        self.courses = tuple(int(c) for c in courses)
        if not self.courses:
            raise ConfigError("CourseCycle needs at least one course seed")
        self._next = int(offset) % len(self.courses)

    def reset(self, *, seed=None, options=None):
        options = dict(options or {})
        if "course_seed" in options:
            raise ConfigError("CourseCycle chooses the course: drop the course_seed option")
        options["course_seed"] = self.courses[self._next]
        self._next = (self._next + 1) % len(self.courses)
        return self.env.reset(seed=seed, options=options)
