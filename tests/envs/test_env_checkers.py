"""Gymnasium's and stable-baselines3's env checkers on every registered id."""

import pytest

from ado_gym import ENV_IDS
from tests.envs.checked_envs import OWN_COURSE, checked, no_warnings


def _gymnasium(env):
    from gymnasium.utils.env_checker import check_env

    check_env(env, skip_render_check=False)


def _sb3(env):
    from stable_baselines3.common.env_checker import check_env

    check_env(env, warn=True)


def _check(checker, env_id, own_course=False):
    env = checked(env_id, own_course)
    try:
        with no_warnings():
            checker(env.unwrapped)
    finally:
        env.close()


@pytest.mark.parametrize("env_id", ENV_IDS)
def test_gymnasium_env_checker(env_id):
    _check(_gymnasium, env_id)


@pytest.mark.parametrize("env_id", ENV_IDS)
def test_sb3_env_checker(env_id):
    _check(_sb3, env_id)


@pytest.mark.slow
@pytest.mark.parametrize("env_id", [i for i in ENV_IDS if i not in OWN_COURSE])
def test_both_checkers_on_each_ids_own_course(env_id):
    _check(_gymnasium, env_id, own_course=True)
    _check(_sb3, env_id, own_course=True)
