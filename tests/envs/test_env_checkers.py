"""Gymnasium's and stable-baselines3's env checkers on every registered id."""

import pytest

from ado_gym import ENV_IDS
from tests.envs.checked_envs import OWN_COURSE, checked, no_warnings


@pytest.mark.parametrize("env_id", ENV_IDS)
def test_gymnasium_env_checker(env_id, own_course=False):
    from gymnasium.utils.env_checker import check_env

    env = checked(env_id, own_course)
    try:
        with no_warnings():
            check_env(env.unwrapped, skip_render_check=False)
    finally:
        env.close()


@pytest.mark.parametrize("env_id", ENV_IDS)
def test_sb3_env_checker(env_id, own_course=False):
    from stable_baselines3.common.env_checker import check_env

    env = checked(env_id, own_course)
    try:
        with no_warnings():
            check_env(env.unwrapped, warn=True)
    finally:
        env.close()


@pytest.mark.slow
@pytest.mark.parametrize("env_id", [i for i in ENV_IDS if i not in OWN_COURSE])
def test_both_checkers_on_each_ids_own_course(env_id):
    test_gymnasium_env_checker(env_id, own_course=True)
    test_sb3_env_checker(env_id, own_course=True)
