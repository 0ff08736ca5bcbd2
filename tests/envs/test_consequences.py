"""The model decides whether the crawler gets through: closed-loop episodes on the small
test courses (``tests/courses.py``) that end in each outcome the env reports, with the
termination flags and the reward's failure and goal terms that ``RewardConfig`` sets.

On the sand bunker MPPI with M1 (the kinematic bicycle, blind to sinkage) drives into the
bowl and strands; with M3 (the map-conditioned network) it gets through. A side slope
beyond the tipping angle rolls the crawler over; a route that ends beyond the map's edge
takes it off the map. The reward weights are not the defaults, so the terms must come
from the config.
"""

import contextlib

import numpy as np
import pytest

from ado_gym.envs.config import RewardConfig
from tests.courses import CourseEnv, bunker_course, edge_course, side_slope_course

REWARD = RewardConfig(failure=7.0, goal=3.0)
KW = dict(
    planner="lite",
    perception="privileged",
    decision_every=10,
    latency="zero",
    competence_prior=None,
    start_jitter=0.0,
    stuck_seconds=3.0,
    max_seconds=20.0,
    reward={"failure": REWARD.failure, "goal": REWARD.goal},
)


@contextlib.contextmanager
def episode(course, action, seed=0):
    """Drive ``course`` with a fixed ``action`` to the episode's end; yields (env, the
    last step's (reward, terminated, truncated, info), every step's info)."""
    env = CourseEnv(course, **KW)
    try:
        env.reset(seed=seed)
        infos = []
        while True:
            _, reward, terminated, truncated, info = env.step(action)
            infos.append(info)
            if terminated or truncated:
                break
        yield env, (reward, terminated, truncated, info), infos
    finally:
        env.close()


def assert_only_the_last_step_ends(infos):
    assert all(i["outcome"] is None for i in infos[:-1])
    assert all(
        i["reward_terms"]["failure"] == 0 and i["reward_terms"]["goal"] == 0 for i in infos[:-1]
    )


def test_m1_strands_in_the_bunker():
    course = bunker_course()
    (hazard,) = course.hazards
    with episode(course, 0) as (env, (reward, terminated, truncated, info), infos):
        assert env.model_names[0] == "M1"
        assert info["outcome"] == "stuck" and truncated and not terminated
        assert info["reward_terms"]["failure"] == -REWARD.failure
        assert info["reward_terms"]["goal"] == 0.0
        assert reward == pytest.approx(sum(info["reward_terms"].values()))
        assert hazard.s_start < info["progress_m"] < hazard.s_end  # in the bowl, not short of it
        assert info["episode_metrics"]["outcome"] == "stuck"
        assert not info["episode_metrics"]["success"]
        assert_only_the_last_step_ends(infos)


def test_m3_gets_through_the_bunker():
    with episode(bunker_course(), 2) as (env, (reward, terminated, truncated, info), infos):
        assert env.model_names[2] == "M3"
        assert info["outcome"] == "success" and terminated and not truncated
        assert info["reward_terms"]["goal"] == REWARD.goal
        assert info["reward_terms"]["failure"] == 0.0
        assert info["episode_metrics"]["success"]
        assert np.hypot(*(info["cycle_states"][-1, :2] - env.course.goal)) < 0.5
        assert_only_the_last_step_ends(infos)


def test_a_side_slope_beyond_the_tipping_angle_rolls_the_crawler_over():
    with episode(side_slope_course(), 0) as (_, (_, terminated, truncated, info), infos):
        assert info["outcome"] == "rollover" and terminated and not truncated
        assert info["reward_terms"]["failure"] == -REWARD.failure
        assert info["reward_terms"]["goal"] == 0.0
        assert_only_the_last_step_ends(infos)


def test_a_route_beyond_the_edge_takes_the_crawler_off_the_map():
    with episode(edge_course(), 0) as (env, (_, terminated, truncated, info), infos):
        assert info["outcome"] == "off_map" and terminated and not truncated
        assert info["reward_terms"]["failure"] == -REWARD.failure
        assert info["reward_terms"]["goal"] == 0.0
        assert not env.course.contains(env._loop.world.state()[:2], 0.05)
        assert_only_the_last_step_ends(infos)
