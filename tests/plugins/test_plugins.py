"""Models and selectors of one's own: the registry, the protocol probe, the env for n models,
both env checkers, and ``ado-gym compare`` with a plug-in model and a plug-in selector."""

import json
import os
import pathlib
import subprocess
import sys

import gymnasium as gym
import numpy as np
import pytest

import ado_gym
from ado_gym.dynamics.library import DEFAULT_MODELS, load_library
from ado_gym.errors import ConfigError
from ado_gym.eval.compare import compare
from ado_gym.policies.base import make_selector
from tests.envs.checked_envs import no_warnings

#: The fast env the joint fast variant is built on (switches with ``JOINT_BASES``).
FAST = ado_gym.JOINT_BASES["ADOOffroadJointFast-v0"]
P = "tests.plugins.my_plugins"
T4 = f"{P}:ScaledBicycle"
ROOT = pathlib.Path(__file__).resolve().parents[2]
LIBRARIES = {2: ["M1", "M3"], 3: list(DEFAULT_MODELS), 4: [*DEFAULT_MODELS, T4]}


def test_a_library_mixes_registered_models_classes_and_factories():
    lib = load_library(models=["M1", f"{T4}:factor=0.7", f"{P}:scaled_bicycle_factory"])
    assert [m.name for m in lib] == ["M1", "T4", "T5"]
    assert lib[1].factor == 0.7 and lib[2].factor == 0.5


BAD = [
    ("M9", "unknown model 'M9'"),
    ("not a spec", "unknown model"),
    ("no_such_pkg.models:Model", "cannot import no_such_pkg.models"),
    (f"{P}:Missing", "has no attribute 'Missing'"),
    (f"{P}:NOT_A_FACTORY", "is not a class or factory"),
    (f"{T4}:speed=2", "has no parameter 'speed'; valid: factor, name"),
    (f"{T4}:factor", "must be key=value"),
    (f"{P}:NoStep", "needs config.dt"),
    (f"{P}:WrongShape", "returned shape (4, 6, 12), expected (K, H + 1, 12) = (4, 7, 12)"),
    (f"{P}:Float64", "returned dtype torch.float64, expected torch.float32"),
    (f"{P}:MakesNaN", "returned 1 non-finite values"),
    (f"{P}:LosesX0", "did not return x0 as states[:, 0]"),
    (f"{P}:ChangesControls", "changed x0 or controls in place"),
    (f"{P}:ReadsClasses", "declare reads_terrain = True"),
    (f"{P}:ReturnsArray", "returned a ndarray, not a torch.Tensor"),
]


@pytest.mark.parametrize("spec, message", BAD)
def test_bad_models_are_refused_in_one_line_naming_the_spec(spec, message):
    with pytest.raises(ConfigError) as err:
        load_library(models=["M1", spec])
    text = str(err.value)
    assert message in text and "\n" not in text
    if ":" in spec and "Missing" not in spec:
        assert spec.split(":")[1] in text


def test_gym_make_refuses_a_broken_model_and_duplicate_names():
    with pytest.raises(ConfigError, match="non-finite"):
        gym.make(FAST, models=["M1", f"{P}:MakesNaN"])
    with pytest.raises(ConfigError, match="each model of a library needs its own name"):
        gym.make(FAST, models=["M1", f"{T4}:name=M1"])
    with pytest.raises(ConfigError, match="models: a library needs 2"):
        gym.make(FAST, models=["M1"])
    with pytest.raises(ConfigError, match="models: unknown model 'M7'"):
        gym.make(FAST, models=["M1", "M7"])


def test_a_model_without_a_latency_needs_one_under_jetson_only():
    with pytest.raises(ConfigError, match="declare no latency_ms"):
        gym.make(FAST, models=["M1", f"{P}:NoLatency"])
    env = gym.make(FAST, models=["M1", f"{P}:NoLatency"], latency="zero")
    assert env.unwrapped.latency.nominal(1) == 0.0
    env.close()


@pytest.mark.parametrize("n", sorted(LIBRARIES))
def test_the_env_follows_the_number_of_models(n):
    env = gym.make(FAST, models=LIBRARIES[n], max_seconds=1.0)
    try:
        base = env.unwrapped
        k = base.k
        assert env.action_space == gym.spaces.Discrete(n)
        shapes = {key: s.shape for key, s in env.observation_space.spaces.items()}
        assert shapes["competence"] == (3 * n,) and shapes["active_model"] == (n,)
        assert shapes["competence_map"] == (2 * n * k,)
        obs, info = env.reset(seed=0)
        assert len(info["errors"]) == n and (obs["competence"][2 * n :] > 0).all()  # C_i
        for _ in range(3):
            obs, _, _, _, info = env.step(n - 1)
        assert info["active_model"] == n - 1 and obs["active_model"][n - 1] == 1.0
        # the speed limit and the compute term follow the last model's own latency
        nominal = base.latency.nominal(n - 1)
        assert info["latency_ms"] == pytest.approx(1000 * nominal)
        gain = base.config.speed_limit_gain
        assert base._throttle_max == pytest.approx(1 / (1 + gain * nominal / 0.02))
        if n == 4:
            assert nominal == pytest.approx(0.0035)  # ScaledBicycle.latency_ms
            with pytest.raises(ValueError, match=r"0\.\.3 \(M1, M2, M3, T4\)"):
                env.step(4)
    finally:
        env.close()


#: Two cheap budgets for the joint action in tests (the default eight reach K = 2000).
BUDGETS = [[64, 10], [128, 15]]


# n = 3 and the joint ids with their default budgets: every registered id
# (tests/envs/test_env_checkers.py)
@pytest.mark.parametrize("n, budgets", [(2, None), (4, None), (2, BUDGETS), (4, BUDGETS)])
def test_both_env_checkers_pass_for_n_models(n, budgets):
    from gymnasium.utils.env_checker import check_env
    from stable_baselines3.common.env_checker import check_env as sb3_check_env

    env = gym.make(FAST, models=LIBRARIES[n], budgets=budgets, max_seconds=1.0, course="flat")
    if budgets is not None:
        assert env.action_space == gym.spaces.MultiDiscrete([n, len(budgets)])
    try:
        with no_warnings():
            check_env(env.unwrapped, skip_render_check=True)
            sb3_check_env(env.unwrapped, warn=True)
    finally:
        env.close()


def test_fixed_selectors_name_any_model_and_refuse_a_missing_one():
    obs = {"active_model": np.zeros(4, np.float32)}
    assert make_selector("fixed-m4").select(obs, {}) == 3
    with pytest.raises(ConfigError, match="fixed-m1 .. fixed-m4"):
        make_selector("fixed-m5").select(obs, {})
    assert make_selector(f"{P}:CycleSelector:every=1").select(obs, {}) == 0


def test_a_selector_that_breaks_the_protocol_is_refused_in_one_line():
    with pytest.raises(ConfigError) as err:
        make_selector(f"{P}:NoSelect")
    text = str(err.value)
    assert "NoSelect has no select method" in text and "\n" not in text


def test_a_selector_choosing_a_missing_model_fails_compare_in_one_line(tmp_path, capsys):
    from ado_gym.cli import main

    args = ["compare", "--env", FAST, "--episodes", "1", "--workers", "1"]
    args += ["--selectors", f"{P}:OutOfRange", "--out", str(tmp_path)]
    args += ["--env-kwargs", json.dumps({"models": ["M1", "M3"], "max_seconds": 1.0})]
    assert main(args) == 2
    err = capsys.readouterr().err.strip().splitlines()[-1]  # after the progress bar
    assert err.startswith("ado-gym compare: error: ")
    assert "selector 'cycle:every=2' chose 2: action 2 out of range" in err
    assert "valid model indices are 0..1 (M1, M3)" in err


def test_compare_runs_a_plugin_model_and_a_plugin_selector(tmp_path):
    kwargs = {"models": LIBRARIES[4], "max_seconds": 2.0}
    specs = ["fixed-m4", f"{P}:CycleSelector:every=1"]
    rows = compare(FAST, specs, 1, str(tmp_path), workers=1, env_kwargs=kwargs, progress=False)
    assert rows[0]["model_names"] == ["M1", "M2", "M3", "T4"]
    assert rows[0]["model_share"] == [0.0, 0.0, 0.0, 1.0]
    assert all(share > 0.1 for share in rows[1]["model_share"])  # every model in turn
    table = (tmp_path / "compare.md").read_text()
    assert "model share M1 / M2 / M3 / T4" in table
    assert "| fixed-m4 | 1 |" in table and "0% / 0% / 0% / 100%" in table


def test_ado_gym_compare_command_with_plugins_on_pythonpath(tmp_path):
    """The command as a user runs it: their package on PYTHONPATH, named by entry point."""
    env = {**os.environ, "PYTHONPATH": str(ROOT), "OMP_NUM_THREADS": "1"}
    kwargs = json.dumps({"models": ["M1", T4], "max_seconds": 2.0})
    args = [sys.executable, "-m", "ado_gym.cli", "compare", "--env", FAST, "--episodes", "1"]
    args += ["--selectors", "fixed-m2", f"{P}:CycleSelector", "--workers", "1"]
    args += ["--env-kwargs", kwargs, "--out", str(tmp_path)]
    done = subprocess.run(args, capture_output=True, text=True, cwd=tmp_path, env=env)
    assert done.returncode == 0, done.stderr
    assert "model share M1 / T4" in done.stdout and "0% / 100%" in done.stdout
    bad = [*args[:-2], "--out", str(tmp_path / "bad")]
    bad[bad.index(kwargs)] = json.dumps({"models": ["M1", f"{P}:LosesX0"]})
    done = subprocess.run(bad, capture_output=True, text=True, cwd=tmp_path, env=env)
    assert done.returncode == 2 and len(done.stderr.strip().splitlines()) == 1
    assert "did not return x0 as states[:, 0]" in done.stderr


def test_compare_on_the_joint_action_reports_budget_shares(tmp_path):
    """ADO scores (model, budget) pairs: with gamma > 0 the cheapest budget of its model
    wins (competence is shared by a model's budgets); ``budget=1`` fixes the budget; a
    model-only selector runs at the reference budget (the last here)."""
    kwargs = {"models": LIBRARIES[2], "budgets": BUDGETS, "max_seconds": 2.0}
    specs = ["ado-proactive", "ado-proactive:budget=1", "fixed-m2", f"{P}:CycleSelector:budget=0"]
    rows = compare(FAST, specs, 1, str(tmp_path), workers=1, env_kwargs=kwargs, progress=False)
    shares = {r["selector"]: r["budget_share"] for r in rows}
    assert rows[0]["budget_names"] == ["64x10", "128x15"]
    assert shares["ado-proactive"] == [1.0, 0.0]
    assert shares["ado-proactive:budget=1"] == [0.0, 1.0]
    assert shares["fixed-m2"] == [0.0, 1.0]
    assert shares[specs[3]] == [1.0, 0.0]
    table = (tmp_path / "compare.md").read_text()
    assert "budget share" in table and "64x10 100%" in table and "128x15 100%" in table


def test_ado_gym_models_lists_a_library_with_plugins_and_refuses_a_broken_one(capsys):
    from ado_gym.cli import main

    assert main(["models", "--models", "M1", T4, "--json"]) == 0
    rows = json.loads(capsys.readouterr().out)
    assert [(r["name"], r["spec"], r["latency_ms"]) for r in rows] == [
        ("M1", "M1", 2.7),
        ("T4", T4, 3.5),
    ]
    assert rows[1]["reads_terrain"] is False and "scaled" in rows[1]["description"]
    assert main(["models", "--models", "M1", f"{P}:Float64"]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "expected torch.float32" in err


def test_a_profile_per_budget_sets_the_joint_action_latencies(tmp_path, capsys):
    """``ado-gym profile --models --budgets``: a measured time per (model, budget), used
    as it is by an env with those budgets."""
    from ado_gym.cli import main

    out = str(tmp_path / "profile.json")
    args = ["profile", "--planner", "lite", "--repeats", "1", "--models", "M1", T4]
    assert main([*args, "--budgets", "32x5", "64x10", "--out", out]) == 0
    profile = json.loads(pathlib.Path(out).read_text())
    assert set(profile["budget_ms"]) == {"32x5", "64x10", "256x20"}  # + the preset's own
    assert 0.0 <= profile["fixed_share"] <= 1.0
    env = gym.make(FAST, models=["M1", T4], budgets=[[32, 5], [64, 10]], latency=f"profile:{out}")
    try:
        for b, key in enumerate(("32x5", "64x10")):
            for i, name in enumerate(("M1", "T4")):
                ms = profile["budget_ms"][key][name]
                assert env.unwrapped.latency.nominal(i, b) == pytest.approx(ms / 1000)
    finally:
        env.close()
