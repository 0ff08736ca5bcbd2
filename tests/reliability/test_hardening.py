"""Issue 37: no file names code, bad files end in one ``AdoGymError``, outputs are never
replaced when they are not files, a full disk leaves nothing half-written, one run per
output folder."""

import errno
import json
import os
import stat
import sys

import numpy as np
import pytest

sys.path.insert(0, os.path.join(os.path.dirname(__file__), os.pardir, os.pardir, "benchmarks"))
import bad_inputs  # noqa: E402

from ado_gym import io as safe_io  # noqa: E402
from ado_gym.artifacts import MAX_JSON_DEPTH, parse_json, read_json  # noqa: E402
from ado_gym.entry_points import load_entry_point  # noqa: E402
from ado_gym.errors import AdoGymError, ArtifactError, ConfigError  # noqa: E402
from ado_gym.eval.logs import read_log  # noqa: E402
from ado_gym.policies.base import file_spec, make_selector  # noqa: E402

PLUGINS = "tests.plugins.my_plugins"


def _log(tmp_path, name="seed_000.npz", **meta) -> str:
    folder = tmp_path / "logs"
    folder.mkdir(exist_ok=True)
    return bad_inputs.small_log(str(folder / name), meta=meta)


# -- no file names code ------------------------------------------------------------------------


@pytest.mark.parametrize(
    "entry_point, why",
    [
        ("os:system", "not a class or factory"),
        ("builtins:eval", "not a class or factory"),
        ("subprocess:run", "standard-library function"),
        ("subprocess:Popen", "standard-library class"),
        (f"{PLUGINS}:NOT_A_FACTORY", "not a class or factory"),
    ],
)
def test_the_loader_builds_only_plugin_classes_and_factories(entry_point, why):
    with pytest.raises(ConfigError, match=why):
        load_entry_point(entry_point)


def test_the_loader_checks_a_class_for_the_protocol_before_building_it():
    assert callable(load_entry_point(f"{PLUGINS}:scaled_bicycle_factory"))
    assert load_entry_point(f"{PLUGINS}:CycleSelector", ("reset", "select", "update"))
    with pytest.raises(ConfigError, match="has no reset, select, update method"):
        load_entry_point(f"{PLUGINS}:ScaledBicycle", ("reset", "select", "update"))


def test_a_command_spec_naming_a_builtin_runs_nothing(tmp_path):
    marker = tmp_path / "ran"
    with pytest.raises(ConfigError, match="not a class or factory"):
        make_selector(f"os:system:command=touch {marker}")
    assert not marker.exists()


@pytest.mark.parametrize(
    "spec, match",
    [
        ("os:system:command=touch MARKER", "never imported"),
        (f"{PLUGINS}:CycleSelector:every=3", "never imported"),
        ("ppo:path=EVIL,trust=1", "only from the command line"),
        ("ppo:trust=1", "only from the command line"),
        (["fixed-m1"], "must be a spec string"),
        (7, "must be a spec string"),
    ],
)
def test_a_spec_from_a_file_is_data(spec, match, tmp_path):
    if isinstance(spec, str):
        spec = spec.replace("MARKER", str(tmp_path / "ran"))
    with pytest.raises(ConfigError, match=match):
        file_spec(spec, "log x.npz")
    assert not (tmp_path / "ran").exists()


def test_a_spec_from_a_file_is_built_when_the_user_names_it():
    spec = f"{PLUGINS}:CycleSelector:every=3"
    assert file_spec(spec, "log x.npz", named=(spec,)) == spec
    assert file_spec("ado-proactive:gamma=0.2", "log x.npz") == "ado-proactive:gamma=0.2"
    assert file_spec("ppo:runs/a.zip", "log x.npz") == "ppo:runs/a.zip"  # path, no trust
    assert file_spec("fixed-m4", "log x.npz") == "fixed-m4"


@pytest.mark.parametrize("planted", ["os:system:command=touch {m}", "ppo:path={evil},trust=1"])
def test_ope_builds_no_spec_a_log_names(planted, tmp_path, monkeypatch):
    """A log whose meta names a command or trusts a crafted zip: ``ope`` refuses it before
    it makes the replay env, and the payload never runs."""
    import gymnasium as gym

    from ado_gym.eval.ope import ope

    marker = tmp_path / "ran"
    evil = bad_inputs.evil_sb3_zip(str(tmp_path / "evil.zip"), str(marker))
    spec = planted.format(m=marker, evil=evil)
    _log(tmp_path, selector=spec)

    def no_env(*a, **k):
        raise AssertionError("the replay env was made before the spec was refused")

    monkeypatch.setattr(gym, "make", no_env)
    with pytest.raises(ConfigError, match="never imported|only from the command line"):
        ope([str(tmp_path / "logs")], None, str(tmp_path / "out"))
    assert not marker.exists()


# -- bad JSON in files --------------------------------------------------------------------------


def _log_with_meta_text(tmp_path, text: str) -> str:
    good = _log(tmp_path, "good.npz")
    arrays = {k: v for k, v in np.load(good).items() if k != "meta"}
    path = str(tmp_path / "bad.npz")
    np.savez(path, meta=np.asarray(text), **arrays)
    return path


@pytest.mark.parametrize(
    "meta, key",
    [
        ({"metrics": [1, 2]}, "meta.metrics must be an object"),
        ({"env_kwargs": [1]}, "meta.env_kwargs must be an object"),
        ({"selector": {"a": 1}}, "meta.selector must be a string"),
        ({"seed": "0"}, "meta.seed must be an int"),
        ({"course": 3}, "meta.course must be a string"),
        ({"course_seed": "7"}, "meta.course_seed must be an int or null"),
        ({"course_seed": True}, "meta.course_seed must be an int or null"),
        ({"metrics": {"return": [1.0]}}, "meta.metrics.return must be"),
    ],
)
def test_log_meta_of_the_wrong_json_type_is_one_error(meta, key, tmp_path):
    with pytest.raises(ArtifactError, match=key):
        read_log(_log(tmp_path, **meta))


def test_json_nested_too_deep_is_refused_before_parsing(tmp_path):
    deep = "[" * 100_000 + "]" * 100_000
    with pytest.raises(ArtifactError, match=f"deeper than {MAX_JSON_DEPTH}"):
        read_log(_log_with_meta_text(tmp_path, '{"metrics": {}, "x": ' + deep + "}"))
    f = tmp_path / "sweep.json"
    f.write_text(deep)
    with pytest.raises(ArtifactError, match="deeper than"):
        read_json(str(f), "sweep file", "rerun `ado-gym sweep`")
    # brackets inside strings are not nesting
    assert parse_json('{"a": "[[[[' + "[" * 100 + '"}') == {"a": "[[[[" + "[" * 100}


def test_a_fifo_where_a_file_is_expected_is_refused_without_opening_it(tmp_path):
    fifo = str(tmp_path / "log.npz")
    os.mkfifo(fifo)
    # opening a FIFO for reading would block here until a writer came
    with pytest.raises(ArtifactError, match="is a FIFO, not a regular file"):
        read_log(fifo)
    with pytest.raises(ArtifactError, match="is a FIFO"):
        read_json(fifo, "sweep file", "rerun `ado-gym sweep`")


# -- writes -------------------------------------------------------------------------------------


def test_a_fifo_or_device_is_never_replaced(tmp_path):
    fifo = str(tmp_path / "out.json")
    os.mkfifo(fifo)
    with pytest.raises(ConfigError, match="is a FIFO, not a file; it is never replaced"):
        safe_io.atomic_write_text(fifo, "{}")
    assert stat.S_ISFIFO(os.lstat(fifo).st_mode)
    assert os.listdir(tmp_path) == ["out.json"]  # no temp file left
    # checked from lstat alone: nothing is written to the device
    with pytest.raises(ConfigError, match="device or socket"):
        safe_io.check_writable(os.devnull, "--out")


def test_a_full_disk_names_the_disk_and_leaves_no_partial_file(tmp_path, monkeypatch):
    target = tmp_path / "stats.json"
    target.write_text("old")

    def full(*a, **k):
        raise OSError(errno.ENOSPC, "No space left on device")

    monkeypatch.setattr(safe_io.os, "replace", full)
    with pytest.raises(safe_io.DiskFullError) as info:
        safe_io.atomic_write_text(str(target), "new")
    msg = str(info.value)
    assert "\n" not in msg and safe_io.mount_point(tmp_path) in msg and "MB free" in msg
    assert target.read_text() == "old"
    assert os.listdir(tmp_path) == ["stats.json"]


def test_a_full_disk_removes_the_output_folder_a_run_made(tmp_path):
    out = tmp_path / "run"

    @safe_io.holds_out_lock("test run")
    def run(out):
        with open(os.path.join(out, "monitor.csv"), "w") as fh:
            fh.write("partial")
        raise OSError(errno.ENOSPC, "No space left on device")

    with pytest.raises(safe_io.DiskFullError, match="No space left"):
        run(str(out))
    assert not out.exists()
    # a folder that held an earlier run keeps it
    out.mkdir()
    (out / "model.zip").write_bytes(b"earlier")
    with pytest.raises(safe_io.DiskFullError):
        run(str(out))
    assert (out / "model.zip").read_bytes() == b"earlier"


def test_a_second_train_selector_on_one_out_is_refused_before_it_starts(tmp_path, monkeypatch):
    from ado_gym.training import train_selector as ts

    def started(*a, **k):
        raise AssertionError("training started on a locked --out")

    monkeypatch.setattr(ts, "_vec_env", started)
    out = str(tmp_path / "run")
    cfg = ts.TrainConfig(env_id="ADOOffroadReplay-v0", timesteps=64, eval_freq=0)
    with safe_io.FolderLock(out, "the first run"):
        with pytest.raises(AdoGymError, match="is in use by another ado-gym train-selector"):
            ts.train_selector(cfg, out)


def test_switch_points_refuses_a_file_as_out_before_reading_logs(tmp_path):
    from ado_gym.eval.switches import switch_points

    out = tmp_path / "taken"
    out.write_text("a file")
    with pytest.raises(ConfigError, match="is a file; give a folder"):
        switch_points([str(tmp_path / "no-such-logs")], out=str(out))
    assert json.dumps(out.read_text()) == '"a file"'


# -- one range checker ----------------------------------------------------------------------------


def test_check_number_is_the_one_range_check_and_takes_the_error_type():
    from ado_gym.config import check_number

    assert check_number("n", np.int64(3), 1, 5, integer=True) == 3
    assert isinstance(check_number("x", np.float32(0.5), 0, 1), float)
    for bad in (True, "1", float("nan"), float("inf"), 2.0):
        with pytest.raises(ConfigError, match="n must be an int >= 1 and <= 5"):
            check_number("n", bad, 1, 5, integer=True)
    with pytest.raises(ArtifactError) as info:
        check_number(
            "eta", 2.0, 0, 1, low_open=True, error=ArtifactError, where="map m.npz: ", fix="redo it"
        )
    assert (
        str(info.value) == "map m.npz: eta must be a finite number > 0 and <= 1, got 2.0; redo it"
    )


def test_number_option_parses_and_bounds_a_command_line_value():
    import argparse

    from ado_gym.config import number_option

    parse = number_option(1, 100, integer=True)
    assert parse("7") == 7
    for text, why in (("x", "is not an integer"), ("0", ">= 1"), ("1000", "<= 100")):
        with pytest.raises(argparse.ArgumentTypeError, match=why):
            parse(text)
    with pytest.raises(argparse.ArgumentTypeError, match="finite"):
        number_option(0, low_open=True)("inf")


def test_the_old_checkers_are_gone():
    import ado_gym.artifacts as artifacts
    import ado_gym.policies.bandits as bandits

    assert not hasattr(artifacts, "check_number") and not hasattr(bandits, "check_param")
    with pytest.raises(ConfigError, match="ucb1 parameter c must be a finite number >= 0"):
        make_selector("ucb1:c=-1")


# -- absurd numbers ---------------------------------------------------------------------------


def test_counts_have_upper_bounds_that_refuse_before_any_work(tmp_path):
    from ado_gym.eval.compare import MAX_EPISODES, check_run
    from ado_gym.eval.stats import MAX_REPS, check_reps
    from ado_gym.orchestration.competence import MAX_CLUSTERS, CompetenceMap
    from ado_gym.training.collect import MAX_EPISODE_SECONDS, plan_episodes
    from ado_gym.training.train_selector import TrainConfig

    check_run("ADOOffroadFast-v0", MAX_EPISODES)
    with pytest.raises(ConfigError, match=f"<= {MAX_EPISODES}"):
        check_run("ADOOffroadFast-v0", MAX_EPISODES + 1)
    with pytest.raises(ConfigError, match=f"--reps must be an int >= 1 and <= {MAX_REPS}"):
        check_reps(10**9, 0)
    assert len(plan_episodes(1, 0, MAX_EPISODE_SECONDS, 0, 0)) == 1
    for kw, key in (
        ({"seconds": 1e308}, "--seconds"),
        ({"train_procedural": 10**6}, "--train-courses"),
        ({"seed": 2**40}, "--seed"),
    ):
        with pytest.raises(ConfigError, match=key):
            plan_episodes(**kw)
    with pytest.raises(ConfigError, match="n_clusters must be an int >= 1 and <= 1024"):
        CompetenceMap(("M1",), MAX_CLUSTERS + 1)
    with pytest.raises(ConfigError, match="hyperparams: n_steps must be an int >= 1 and <= "):
        TrainConfig(hyperparams={"n_steps": 10**12})
    with pytest.raises(ConfigError, match="n_envs must be an int >= 1 and <= 256"):
        TrainConfig(n_envs=10**6)


# -- resource bombs ---------------------------------------------------------------------------


def test_a_declared_network_is_sized_before_it_is_built(tmp_path, monkeypatch):
    import torch

    from ado_gym.policies import policy_file

    def built(*a, **k):
        raise AssertionError("the policy was built before its size was checked")

    monkeypatch.setattr(torch.nn.Linear, "__init__", built)
    for arch, why in (
        ([40000, 40000], "layer widths in 1..4096"),
        ([8] * 1000, "at most 16 layer widths"),
        ([4096] * 16, "declares about"),
        ({"pi": [64], "qf": [64]}, "only pi and vf"),
    ):
        bomb = bad_inputs._bomb_zip(str(tmp_path / "b.zip"), arch)
        with pytest.raises(ArtifactError, match=why):
            policy_file.load_policy(bomb, "ppo")


def test_a_large_description_is_refused_from_the_zip_directory(tmp_path, monkeypatch):
    from ado_gym.policies import policy_file

    monkeypatch.setattr(policy_file, "MAX_DESCRIPTION_BYTES", 1 << 20)
    bomb = bad_inputs._bomb_zip(str(tmp_path / "b.zip"), description_bytes=2 << 20)
    assert os.path.getsize(bomb) < 1 << 20  # small on disk, large once inflated
    with pytest.raises(ArtifactError, match="ado_gym_policy.json is larger than 1048576 bytes"):
        policy_file.load_policy(bomb, "ppo")


# -- files of a training run and logs -----------------------------------------------------------


def test_monitor_files_are_checked_and_never_opened_when_special(tmp_path):
    from ado_gym.training.train_selector import monitor_episodes

    monitor = tmp_path / "monitor"
    monitor.mkdir()
    (monitor / "0.monitor.csv").write_text('#{"t_start": 0}\nr,l,t\n1.5,10,0.2\n')
    assert monitor_episodes(str(tmp_path)) == [(0.2, 1.5, 10)]
    (monitor / "1.monitor.csv").write_text("#{}\nr,l,t\nnan,x\n")
    with pytest.raises(ArtifactError, match="monitor file .*1.monitor.csv is corrupt"):
        monitor_episodes(str(tmp_path))
    os.unlink(monitor / "1.monitor.csv")
    os.mkfifo(monitor / "2.monitor.csv")
    with pytest.raises(ArtifactError, match="is a FIFO"):
        monitor_episodes(str(tmp_path))


def test_a_command_needing_logs_reports_the_first_unreadable_one_in_one_line(tmp_path, capsys):
    from ado_gym.eval.batch import read_logs

    bad = [_log(tmp_path, f"seed_00{i}.npz", metrics=[i]) for i in range(3)]
    with pytest.raises(ArtifactError) as info:
        read_logs(bad, required=True)
    assert "meta.metrics must be an object" in str(info.value)
    assert "and 2 more unreadable logs" in str(info.value)
    assert capsys.readouterr().err == ""  # no warnings before the error
    good = _log(tmp_path, "seed_009.npz")
    assert len(read_logs([*bad, good], required=True)) == 1
    assert capsys.readouterr().err.count("warning: skipping") == 3


def test_a_dataset_refuses_logs_without_a_selector_before_writing(tmp_path):
    from ado_gym.eval.dataset import write_dataset

    _log(tmp_path, selector=...)
    with pytest.raises(ArtifactError, match="has no meta.selector"):
        write_dataset([str(tmp_path / "logs")], str(tmp_path / "out"), "ado-gym/t/x-v0")
    assert not (tmp_path / "out" / "ado-gym").exists()


def test_a_full_disk_reported_by_a_c_library_is_a_full_disk(tmp_path):
    """HDF5 (the dataset's writer) reports ENOSPC as a RuntimeError quoting the errno."""
    hdf5 = RuntimeError(
        "Disable slist on flush dest failure failed (file write failed: errno = 28, "
        "error message = 'No space left on device')"
    )
    assert safe_io.disk_full_error(hdf5).errno == errno.ENOSPC
    wrapped = ValueError("save failed")
    wrapped.__cause__ = OSError(errno.EDQUOT, "Disk quota exceeded")
    assert safe_io.disk_full_error(wrapped).errno == errno.EDQUOT
    assert safe_io.disk_full_error(RuntimeError("errno = 2")) is None

    @safe_io.holds_out_lock("test run")
    def run(out):
        os.makedirs(os.path.join(out, "data"))
        raise hdf5

    with pytest.raises(safe_io.DiskFullError, match="No space left on device on the disk"):
        run(str(tmp_path / "new"))
    assert not (tmp_path / "new").exists()
