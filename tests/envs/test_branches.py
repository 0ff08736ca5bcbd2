"""Counterfactual branches (``eval.branches``), their files (``envs.branch_data``) and the
replay env's ``branches`` option."""

import json
import os

import gymnasium as gym
import numpy as np
import pytest

import ado_gym  # noqa: F401 - registers the ids
from ado_gym.envs.branch_data import (
    JSON_NAME,
    NPZ_NAME,
    OUTCOMES,
    load_branches,
    write_branches,
)
from ado_gym.envs.replay_data import load_replay_data
from ado_gym.errors import AdoGymError, ArtifactError, ConfigError
from ado_gym.eval.branches import BranchSettings, branches_for_dataset, classify, make_branches

#: Two points of two decisions (0.4 s) each on the flat course with the lite planner:
#: cheap, and enough to see every model's latency.
SMALL_ENV = {"course": "flat", "planner": "lite"}
SMALL = BranchSettings(branch_seconds=0.4, every=2, max_decisions=4)


def test_outcomes_follow_the_env_outcome_then_the_progress():
    assert classify("success", 0.0) == "through"
    assert classify("rollover", 3.0) == "rolled"
    assert classify("stuck", 3.0) == classify("off_map", 3.0) == "stranded"
    assert classify(None, 0.1) == classify("timeout", 0.1) == "stranded"
    assert classify(None, 0.5) == classify("timeout", 0.5) == "none"


def test_settings_and_envs_are_checked(tmp_path):
    for bad in ({"branch_seconds": 0}, {"every": 0}, {"max_decisions": 1.5}):
        with pytest.raises(ConfigError):
            BranchSettings(**bad)
    with pytest.raises(ConfigError, match="test split"):
        make_branches("unused", [0], env_kwargs={"course_split": "test"})
    with pytest.raises(ConfigError, match="seeds"):
        make_branches("unused", [])
    (tmp_path / "other.txt").write_text("kept")
    with pytest.raises(ConfigError, match="holds other files"):
        make_branches(tmp_path, [0])  # refused before any episode is driven


@pytest.fixture(scope="module")
def live(tmp_path_factory):
    out = tmp_path_factory.mktemp("branches") / "flat"
    data = make_branches(out, [3], env_id="ADOOffroadFast-v0", env_kwargs=SMALL_ENV, settings=SMALL)
    return out, data


def test_live_branches_record_every_model_at_every_point(live):
    out, data = live
    assert sorted(os.listdir(out)) == [JSON_NAME, NPZ_NAME]
    a, meta = data.arrays, data.meta
    env = gym.make("ADOOffroadFast-v0", **SMALL_ENV).unwrapped
    try:
        obs, _ = env.reset(seed=3)
        first = gym.spaces.flatten(env.observation_space, obs)
        latency = [env.latency.nominal(i) for i in range(env.n)]
    finally:
        env.close()
    np.testing.assert_array_equal(a["step"], [0, 2])
    np.testing.assert_array_equal(a["action"], [2, 2])  # fixed-m3's own choice
    # the first point is the reset: its observation is the env's, flattened
    np.testing.assert_allclose(a["obs"][0], first, rtol=0, atol=1e-6)
    assert data.observation(0).keys() == obs.keys()
    for key, value in data.observation(0).items():
        np.testing.assert_allclose(value, obs[key], rtol=0, atol=1e-6)
    assert a["obs"].shape[1] == sum(hi - lo for lo, hi in meta["obs_layout"].values())
    assert meta["branch_decisions"] == 2 and meta["episodes"][0]["decisions"] == 4
    # each branch charges its own model's planning latency: cheapest first, as the library
    assert (np.diff(a["inference_ms"], axis=1) > 0).all()
    assert np.argsort(latency).tolist() == [0, 1, 2]
    assert (a["wall_s"] > 0).all() and (a["cpu_s"] > 0).all()
    assert meta["timing"]["branches"] == 6
    assert set(data.outcome_names().ravel()) <= set(OUTCOMES)
    # the robot starts at rest: the later point has more progress behind it
    assert a["progress_m"][1] > a["progress_m"][0]


def test_a_branch_file_is_checked_when_read(live, tmp_path):
    out, data = live
    broken = dict(data.arrays, outcome=np.full_like(data.arrays["outcome"], 9))
    with pytest.raises(ArtifactError, match="outcome out of"):
        write_branches(tmp_path / "bad", data.meta, broken)
    with pytest.raises(ArtifactError, match="obs_layout"):
        write_branches(
            tmp_path / "bad", {**data.meta, "obs_layout": {"vehicle": [0, 999]}}, data.arrays
        )
    target = tmp_path / "copy"
    write_branches(target, data.meta, data.arrays)
    meta = json.loads((target / JSON_NAME).read_text())
    (target / JSON_NAME).write_text(json.dumps({**meta, "format": 99}))
    with pytest.raises(ArtifactError, match="format 99"):
        load_branches(target)
    (target / NPZ_NAME).write_bytes(b"not a zip")
    (target / JSON_NAME).write_text(json.dumps(meta))
    with pytest.raises(ArtifactError, match=NPZ_NAME):
        load_branches(target)


def _synthetic(folder, replay, outcomes):
    """A branch file on episode 0 of ``replay`` with branch points at steps 0 and 2."""
    n = replay.n
    arrays = {
        "obs": np.zeros((2, 4), np.float32),
        "episode": np.zeros(2, np.int64),
        "step": np.array([0, 2]),
        "time_s": np.zeros(2),
        "progress_m": np.zeros(2),
        "action": np.zeros(2, np.int64),
        "outcome": np.array([[OUTCOMES.index(o) for o in row] for row in outcomes], np.int8),
        **{k: np.zeros((2, n)) for k in ("branch_progress_m", "error", "inference_ms")},
        "wall_s": np.zeros((2, n)),
        "cpu_s": np.zeros((2, n)),
    }
    meta = {
        "model_names": list(replay.model_names),
        "obs_layout": {"vehicle": [0, 4]},
        "episodes": [{"seed": 0, "dataset_episode": 0}],
        "source": {
            "dataset": replay.dataset_id,
            "episodes": replay.episodes,
            "steps": replay.steps,
        },
    }
    write_branches(folder, meta, arrays)
    return str(folder)


def test_the_replay_env_charges_the_chosen_models_branch(tmp_path):
    replay = load_replay_data()
    folder = _synthetic(tmp_path / "b", replay, [["none", "stranded", "rolled"]] * 2)
    env = gym.make("ADOOffroadReplay-v0", branches=folder).unwrapped
    plain = gym.make("ADOOffroadReplay-v0").unwrapped
    weight = -env.reward_config.failure
    assert weight < 0
    for model, outcome, terminated in ((1, "stuck", False), (2, "rollover", True)):
        env.reset(options={"episode": 0})
        plain.reset(options={"episode": 0})
        _, r, term, trunc, info = env.step(0)  # through the first point unharmed
        assert info["branch_outcome"] == "none" and not (term or trunc)
        assert r == plain.step(0)[1]
        _, r, term, trunc, info = env.step(model)  # step 1 has no branch point
        assert info["branch_outcome"] is None and r == plain.step(model)[1]
        _, r, term, trunc, info = env.step(model)  # the point at step 2
        assert (term, trunc) == (terminated, not terminated)
        assert info["outcome"] == outcome and info["reward_terms"]["failure"] == weight
        assert r == pytest.approx(plain.step(model)[1] + weight)
        assert info["episode_metrics"]["outcome"] == outcome
        with pytest.raises(AdoGymError, match="ended"):
            env.step(0)


def test_the_replay_env_refuses_branches_of_another_dataset(tmp_path, live):
    out, _ = live
    with pytest.raises(ArtifactError, match="branches_for_dataset"):
        gym.make("ADOOffroadReplay-v0", branches=str(out))
    with pytest.raises(ConfigError, match="branches"):
        gym.make("ADOOffroadReplay-v0", branches=5)


def test_branches_of_a_dataset_are_keyed_by_its_episodes_and_steps(tmp_path):
    settings = BranchSettings(branch_seconds=0.2, every=2, max_decisions=3)
    # the shipped dataset was recorded when the fast preset was K = 256, H = 20: the lite one
    data = branches_for_dataset(
        tmp_path / "ds", episodes=[1], settings=settings, env_kwargs={"planner": "lite"}
    )
    replay = load_replay_data()
    lo = int(replay.step_start[1])
    assert data.lookup() == {(1, 0): 0, (1, 2): 1}
    np.testing.assert_array_equal(data.arrays["action"], replay.logged_action[[lo, lo + 2]])
    ep = data.meta["episodes"][0]
    assert ep["dataset_episode"] == 1 and ep["seed"] == int(replay.seeds[1])
    assert data.meta["env_kwargs"] == {**replay.block["env_kwargs"], "planner": "lite"}
    # the re-driven line (continued from fast restores) stays close to the recording
    assert 0 <= ep["progress_drift_m"] < 0.05
    assert 0 <= ep["progress_drift_first_m"] <= ep["progress_drift_m"]
    env = gym.make("ADOOffroadReplay-v0", branches=str(tmp_path / "ds")).unwrapped
    env.reset(options={"episode": 1})
    assert env.step(int(replay.logged_action[lo]))[4]["branch_outcome"] in OUTCOMES


def test_merged_parts_keep_each_episodes_points_and_refuse_other_settings(tmp_path):
    from ado_gym.envs.branch_data import merge_branches

    replay = load_replay_data()
    a = _synthetic(tmp_path / "a", replay, [["none", "stranded", "rolled"]] * 2)
    b = _synthetic(tmp_path / "b", replay, [["through", "none", "none"]] * 2)
    with open(os.path.join(b, JSON_NAME)) as fh:  # part b: dataset episode 1
        meta = json.load(fh)
    meta["episodes"] = [{"seed": 1, "dataset_episode": 1}]
    write_branches(tmp_path / "b1", meta, dict(load_branches(b).arrays))
    merged = merge_branches(tmp_path / "m", [a, str(tmp_path / "b1")])
    assert merged.arrays["episode"].tolist() == [0, 0, 1, 1]
    assert [e["dataset_episode"] for e in merged.meta["episodes"]] == [0, 1]
    assert merged.lookup() == {(0, 0): 0, (0, 2): 1, (1, 0): 2, (1, 2): 3}
    assert merged.outcome_names()[2].tolist() == ["through", "none", "none"]
    assert merged.meta["timing"]["branches"] == 4 * replay.n
    meta["every"] = 7
    write_branches(tmp_path / "c", meta, dict(load_branches(b).arrays))
    with pytest.raises(ArtifactError, match="differs .* in every"):
        merge_branches(tmp_path / "m2", [a, str(tmp_path / "c")])
    with pytest.raises(ConfigError, match="at least one"):
        merge_branches(tmp_path / "m3", [])
    with pytest.raises(ArtifactError, match="more than once"):
        merge_branches(tmp_path / "m4", [a, a])


def test_a_re_drive_env_that_decides_otherwise_than_the_recording_is_refused(tmp_path):
    with pytest.raises(ConfigError, match="decides every 3 cycles"):
        branches_for_dataset(
            tmp_path / "x", episodes=[0], env_kwargs={"planner": "lite", "decision_every": 3}
        )
    with pytest.raises(ConfigError, match="twice"):
        branches_for_dataset(tmp_path / "y", episodes=[1, 1], env_kwargs={"planner": "lite"})


def test_branch_separation_counts_patterns_and_ends_a_constant_choice_where_it_fails(
    tmp_path, monkeypatch
):
    """``benchmarks/branch_separation.py``: the outcome patterns of the points, and a
    constant choice's replay ending at its first failed branch."""
    monkeypatch.syspath_prepend(
        os.path.join(os.path.dirname(__file__), os.pardir, os.pardir, "benchmarks")
    )
    from branch_separation import constant_returns, outcome_patterns, report

    replay = load_replay_data()
    rows = [["none", "stranded", "rolled"], ["through", "stranded", "none"]]
    folder = _synthetic(tmp_path / "b", replay, rows)
    assert outcome_patterns(load_branches(folder)) == [
        (("none", "stranded", "rolled"), 1),
        (("through", "stranded", "none"), 1),
    ]
    length = int(replay.step_start[1] - replay.step_start[0])
    safe = constant_returns(None, folder, 0, episodes=1)
    assert (safe["ended"], safe["steps"], safe["n"]) == (0, length, 1)
    assert safe["return"] == constant_returns(None, None, 0, episodes=1)["return"]
    for model in (1, 2):  # stranded or rolled at the first point, the step at 0
        failed = constant_returns(None, folder, model, episodes=1)
        assert (failed["ended"], failed["steps"]) == (1, 1)
    text = report(folder, None, episodes=1)
    assert text.startswith("2 branch points")
    assert "| none | stranded | rolled | 1 |" in text and "| 1 of 1 |" in text
