"""The course registry: per course, how it is built and how a reset draws it."""

import dataclasses

import numpy as np
import pytest

from ado_gym.envs.config import EnvConfig
from ado_gym.errors import ConfigError
from ado_gym.terrain import courses
from ado_gym.terrain.courses import COURSE_NAMES, COURSES, CourseSpec, course_spec, make_course
from ado_gym.terrain.hazard_courses import SPLITS


def test_every_course_says_how_it_is_drawn():
    drawn = {name for name in COURSE_NAMES if course_spec(name).drawn_per_reset}
    assert drawn == {"procedural", "hazards"}
    assert course_spec("hazards").draw == "split" and course_spec("procedural").draw == "any"
    assert list(COURSES) == list(COURSE_NAMES)
    assert all(course_spec(n).description for n in COURSE_NAMES)


def test_draw_seed_takes_the_seed_from_the_given_generator():
    rng = np.random.default_rng(0)
    state = rng.bit_generator.state
    assert course_spec("proving_ground").draw_seed(rng) is None
    assert rng.bit_generator.state == state  # a fixed course draws nothing
    for split, seeds in SPLITS.items():
        got = [course_spec("hazards").draw_seed(np.random.default_rng(s), split) for s in range(20)]
        assert all(g in seeds for g in got) and len(set(got)) > 1
    a = course_spec("procedural").draw_seed(np.random.default_rng(5))
    assert a == course_spec("procedural").draw_seed(np.random.default_rng(5))
    assert 0 <= a < 2**31


def test_an_unknown_course_is_one_config_error():
    for name in ("moon", None, ["flat"]):
        with pytest.raises(ConfigError, match="unknown course .*valid courses: testbed"):
            course_spec(name)
    with pytest.raises(ConfigError, match="^course: unknown course 'moon'"):
        EnvConfig.from_kwargs(course="moon")
    with pytest.raises(ValueError, match="draw must be one of"):
        CourseSpec("x", courses.flat, "sometimes")


def test_a_new_course_is_one_registry_entry(monkeypatch):
    """An entry in ``COURSES`` is all ``make_course``, the env's config and its reset read."""
    spec = CourseSpec("flat_drawn", courses.flat, "any")
    monkeypatch.setitem(COURSES, spec.name, spec)
    assert make_course("flat_drawn").name == "flat"
    assert EnvConfig.from_kwargs(course="flat_drawn").course == "flat_drawn"
    assert course_spec("flat_drawn").drawn_per_reset
    assert dataclasses.replace(spec, draw="fixed").draw_seed(np.random.default_rng(0)) is None
