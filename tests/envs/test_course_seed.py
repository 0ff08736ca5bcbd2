"""``course_seed`` names one hazards course of a split; bad values are refused."""

import gymnasium as gym
import numpy as np
import pytest

import ado_gym  # noqa: F401  (registers the ids)
from ado_gym.envs.config import EnvConfig
from ado_gym.errors import ConfigError


def test_a_named_course_seed_is_driven_at_every_reset():
    env = gym.make(
        "ADOOffroadFast-v0",
        course="hazards",
        course_split="test",
        course_seed=20005,
        max_seconds=0.2,
    )
    try:
        for seed in (0, 1):
            env.reset(seed=seed)
            assert env.unwrapped.course.seed == 20005
    finally:
        env.close()


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        (
            {"course": "hazards", "course_split": "train", "course_seed": 20005},
            "not in the 'train'",
        ),
        ({"course": "proving_ground", "course_seed": 3}, "names a course of a frozen split"),
        ({"course": "hazards", "course_seed": -1}, "course_seed"),
        ({"course": "hazards", "course_seed": "3"}, "course_seed"),
    ],
)
def test_course_seed_is_checked(kwargs, message):
    with pytest.raises(ConfigError, match=message):
        EnvConfig.from_kwargs(**kwargs)


def test_the_course_seed_reset_option_names_one_episode_course_and_is_checked():
    env = gym.make("ADOOffroadFast-v0", course="hazards", course_split="train", max_seconds=0.2)
    try:
        env.reset(seed=0, options={"course_seed": 3})
        assert env.unwrapped.course.seed == 3
        env.reset(seed=0, options={"course_seed": 5})
        assert env.unwrapped.course.seed == 5
        # the option drives the episode the kwarg drives: the same draws, the same start
        obs, _ = env.reset(seed=0, options={"course_seed": 3})
        named = gym.make(
            "ADOOffroadFast-v0", course="hazards", course_split="train", course_seed=3,
            max_seconds=0.2,
        )  # fmt: skip
        try:
            want, _ = named.reset(seed=0)
            assert obs.keys() == want.keys()
            assert all(np.array_equal(obs[k], want[k]) for k in obs)
            after, again = env.step(2)[0], named.step(2)[0]
            assert all(np.array_equal(after[k], again[k]) for k in after)
        finally:
            named.close()
        with pytest.raises(ConfigError, match="not in the 'train'"):
            env.reset(seed=0, options={"course_seed": 20005})
    finally:
        env.close()


def test_course_cycle_drives_its_courses_in_turn_from_its_offset():
    from ado_gym.training.course_cycle import CourseCycle

    env = CourseCycle(
        gym.make("ADOOffroadFast-v0", course="hazards", course_split="train", max_seconds=0.2),
        (4, 1, 7),
        offset=1,
    )
    try:
        seen = []
        for _ in range(4):
            env.reset()
            seen.append(env.unwrapped.course.seed)
        assert seen == [1, 7, 4, 1]
        with pytest.raises(ConfigError, match="CourseCycle chooses the course"):
            env.reset(options={"course_seed": 4})
    finally:
        env.close()
    with pytest.raises(ConfigError, match="at least one course"):
        CourseCycle(env, ())
