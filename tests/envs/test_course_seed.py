"""``course_seed`` names one hazards course of a split; bad values are refused."""

import gymnasium as gym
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
