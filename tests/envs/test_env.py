import gymnasium as gym
import numpy as np
import pytest

import ado_gym
from ado_gym import ENV_IDS
from ado_gym.errors import ConfigError
from ado_gym.eval.runner import run_episode
from ado_gym.policies.base import make_selector
from tests.envs.checked_envs import make


def test_procedural_variant_differs_across_seeds():
    a = make("ADOOffroadProcedural-v0")
    try:
        a.reset(seed=1)
        first = a.unwrapped.course.heights.copy()
        a.reset(seed=2)
        assert np.abs(a.unwrapped.course.heights - first).mean() > 0.01
    finally:
        a.close()


def test_invalid_actions_raise():
    env = make("ADOOffroadFast-v0")
    try:
        env.reset(seed=0)
        for bad in [3, -1, 1.5, "M1", float("nan"), np.array([0, 1]), True]:
            with pytest.raises(ValueError, match="action"):
                env.unwrapped.step(bad)
        env.unwrapped.step(np.int64(2))  # numpy integers are fine
    finally:
        env.close()


def test_bad_config_names_the_key():
    with pytest.raises(ValueError, match="unknown EnvConfig key.*'planer'"):
        gym.make("ADOOffroadFast-v0", planer="fast")
    with pytest.raises(ValueError, match="course: unknown course 'moon'"):
        gym.make("ADOOffroadFast-v0", course="moon")
    with pytest.raises(ValueError, match="reward.*'speed'"):
        gym.make("ADOOffroadFast-v0", reward={"speed": 1.0})


def test_close_twice_is_safe():
    env = make("ADOOffroadFast-v0")
    env.reset(seed=0)
    env.close()
    env.close()


def test_info_and_render():
    env = make("ADOOffroadFast-v0", render_mode="rgb_array")
    try:
        env.reset(seed=0)
        for _ in range(3):
            obs, reward, term, trunc, info = env.step(2)
        assert set(info["reward_terms"]) == {
            "progress",
            "time",
            "error",
            "compute",
            "failure",
            "goal",
        }
        assert reward == pytest.approx(sum(info["reward_terms"].values()))
        assert info["errors"].shape == (3,) and info["active_model"] == 2
        assert info["latency_ms"] == pytest.approx(17.4)
        frame = env.render()
        assert frame.ndim == 3 and frame.shape[2] == 3 and frame.dtype == np.uint8
    finally:
        env.close()


def test_async_vector_env_steps():
    # spawn, not fork: a forked child inherits torch's OpenMP pool and can hang in it
    envs = gym.vector.AsyncVectorEnv(
        [lambda: gym.make("ado_gym:ADOOffroadFast-v0")] * 2, context="spawn"
    )
    try:
        envs.reset(seed=3)
        obs, rew, term, trunc, info = envs.step(np.array([0, 1]))
        assert obs["competence"].shape == (2, 9) and rew.shape == (2,)
    finally:
        envs.close()


def test_registration_is_idempotent():
    ado_gym.register_envs()
    ado_gym.register_envs()
    assert all(i in gym.registry for i in ENV_IDS)


def test_image_observations():
    env = make("ADOOffroadFast-v0", image_obs=True)
    try:
        obs, _ = env.reset(seed=0)
        assert obs["image"].shape == (72, 96, 3) and obs["image"].dtype == np.uint8
        assert env.observation_space.contains(obs)
    finally:
        env.close()


def test_max_seconds_sets_the_step_limit_and_no_time_limit_wrapper_cuts_before():
    from ado_gym.envs.ado_offroad import max_episode_steps
    from ado_gym.envs.config import EnvConfig

    env = make("ADOOffroadFast-v0", max_seconds=0.4)  # 2 decisions of 10 cycles
    try:
        assert env.spec.max_episode_steps is None
        assert env.unwrapped.max_episode_steps == 2
        env.reset(seed=0)
        _, _, terminated, truncated, info = env.step(0)
        assert not (terminated or truncated) and "episode_metrics" not in info
        _, _, terminated, truncated, info = env.step(0)
        assert truncated and not terminated and info["outcome"] == "timeout"
        assert info["episode_metrics"]["decisions"] == 2
    finally:
        env.close()
    long = make("ADOOffroad-v0", max_seconds=300.0)
    assert long.unwrapped.max_episode_steps == 3000  # beyond the old registered 1200
    long.close()
    limits = {
        i: max_episode_steps(EnvConfig.from_kwargs(**k)) for i, k in ado_gym.ENV_SPECS.items()
    }
    joint = ado_gym.JOINT_BASES  # the joint-action ids keep their base's limit
    assert all(limits.pop(j) == limits[base] for j, base in joint.items())
    assert limits == {
        "ADOOffroad-v0": 1200,
        "ADOOffroadProcedural-v0": 1200,
        "ADOOffroadFast-v0": 600,
    }


def test_the_cluster_count_comes_from_the_perception(monkeypatch):
    from ado_gym.envs import ado_offroad
    from ado_gym.perception.classifier import TerrainGMM
    from ado_gym.perception.pipeline import perception_clusters

    assert perception_clusters("camera") == TerrainGMM.load().k
    monkeypatch.setattr(ado_offroad, "perception_clusters", lambda mode: 4)
    env = ado_offroad.ADOOffroadEnv(**ado_gym.ENV_SPECS["ADOOffroadFast-v0"])
    assert env.k == 4
    assert env.observation_space["competence_map"].shape == (2 * 3 * 4,)
    assert env.observation_space["terrain_now"].shape == (4,)
    env.close()


def test_info_has_no_side_effects_and_the_competence_map_is_saved_once_at_the_end(tmp_path):
    path = tmp_path / "competence.npz"
    env = make("ADOOffroadFast-v0", max_seconds=0.4, save_competence=str(path))
    try:
        env.reset(seed=0)
        env.unwrapped._info({}, [], outcome="success")  # reporting writes nothing
        env.step(0)
        assert not path.exists()
        env.step(0)
        assert path.exists()
    finally:
        env.close()


def test_lookahead_sets_the_terrain_ahead_span_and_is_checked():
    env = gym.make("ADOOffroadFast-v0", planner="lite", lookahead=20, max_seconds=0.4)
    try:
        env.reset(seed=0)
        env.step(0)
        assert env.unwrapped._loop.lookahead == 20  # the lite preset's whole horizon
    finally:
        env.close()
    with pytest.raises(ConfigError, match="lookahead"):
        gym.make("ADOOffroadFast-v0", planner="lite", lookahead=21)  # beyond H = 20
    with pytest.raises(ConfigError, match="lookahead"):
        gym.make("ADOOffroadFast-v0", lookahead=31)  # beyond the fast preset's H = 30


def test_a_reset_on_the_same_course_keeps_it_and_replays_the_same_episode():
    env = make("ADOOffroadFast-v0", max_seconds=2.0)
    try:
        env.reset(seed=3)
        course = env.unwrapped.course
        env.step(0)
        env.reset(seed=7)  # the fixed course is kept, not rebuilt
        assert env.unwrapped.course is course
        first = [env.step(a)[1] for a in (0, 2, 1, 2)]
    finally:
        env.close()
    fresh = make("ADOOffroadFast-v0", max_seconds=2.0)
    try:
        fresh.reset(seed=7)
        assert [fresh.step(a)[1] for a in (0, 2, 1, 2)] == first
    finally:
        fresh.close()


def test_driven_path_is_the_read_only_path_of_the_episode_so_far():
    env = make("ADOOffroadFast-v0", course="flat", planner="lite")
    base = env.unwrapped
    try:
        xy, models = base.driven_path
        assert xy.shape == (0, 2) and models.shape == (0,)  # before the first reset
        env.reset(seed=0)
        xy, models = base.driven_path
        assert xy.shape == (1, 2)
        assert np.hypot(*(xy[0] - np.asarray(base.course.start[:2]))) < 0.1  # start, jittered
        for action in (0, 2):
            env.step(action)
        xy, models = base.driven_path
        every = base.config.decision_every
        assert xy.shape == (2 * every + 1, 2) and xy.dtype == np.float64
        np.testing.assert_array_equal(models, [0] * every + [2] * every)
        assert np.hypot(*np.diff(xy, axis=0).T).sum() > 0  # it moved
        with pytest.raises(ValueError, match="read-only"):
            xy[0, 0] = 99.0
        with pytest.raises(ValueError, match="read-only"):
            models[0] = 1
        env.reset(seed=1)
        assert base.driven_path[0].shape == (1, 2) and base.driven_path[1].shape == (0,)
        # the episode runner's record is the env's driven path
        record = run_episode(env, make_selector("fixed-m1"), seed=0, max_steps=2)
        np.testing.assert_array_equal(record.xy, base.driven_path[0])
        np.testing.assert_array_equal(record.models, [0] * (2 * every))
    finally:
        env.close()


def test_the_replay_env_drives_no_path():
    env = make(ado_gym.REPLAY_ENV_IDS[0])
    env.reset(seed=0)
    xy, models = env.unwrapped.driven_path
    assert xy.shape == (0, 2) and models.shape == (0,) and not xy.flags.writeable
    env.close()
