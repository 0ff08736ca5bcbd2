import dataclasses
import inspect
import json
import os
import subprocess
import sys

import pytest

from ado_gym.cli import main
from ado_gym.terrain.courses import COURSE_NAMES


def test_courses_lists_every_course(capsys):
    assert main(["courses"]) == 0
    out = capsys.readouterr().out
    for name in COURSE_NAMES:
        assert name in out


def test_courses_json_is_parseable(capsys):
    assert main(["courses", "--json"]) == 0
    data = json.loads(capsys.readouterr().out)
    assert [d["name"] for d in data] == list(COURSE_NAMES)


def test_render_course_writes_a_png(tmp_path):
    out = tmp_path / "sub" / "tb.png"
    assert main(["render-course", "testbed", "--picture", str(out), "--px-per-m", "20"]) == 0
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_unknown_course_is_a_clear_error(capsys, tmp_path):
    with pytest.raises(SystemExit) as exit_:
        main(["render-course", "moon", "--out", str(tmp_path / "x.png")])
    assert exit_.value.code == 2
    err = capsys.readouterr().err
    assert "invalid choice: 'moon'" in err and "testbed" in err and len(err.splitlines()) == 1
    assert not (tmp_path / "x.png").exists()


def test_console_script_help_is_quick_and_does_not_import_heavy_modules():
    code = (
        "import sys\nfrom ado_gym.cli import main\n"
        "try:\n    main(['--help'])\nexcept SystemExit:\n    pass\n"
        "print(sorted(m for m in ('torch', 'pybullet', 'cv2') if m in sys.modules))"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip().splitlines()[-1] == "[]"
    assert "train-selector" in out.stdout


BAD_OPTIONS = [
    (["drive", "--seed", "-1"], "--seed: must be in [0, 4294967295]"),
    (["drive-table", "--episodes", "0"], "--episodes: must be in [1, inf)"),
    (["drive", "--planner", "huge"], "invalid choice: 'huge'"),
    (["drive", "--env-kwargs", '{"bogus": 1}'], "unknown EnvConfig key(s) ['bogus']"),
    (["drive-table", "--env", "CartPole-v1"], "invalid choice: 'CartPole-v1'"),
    (["render-course", "testbed", "--px-per-m", "0"], "--px-per-m: must be in (0, 200]"),
    (["render-course", "testbed", "--px-per-m", "-5"], "--px-per-m: must be in (0, 200]"),
    (["render-course", "testbed", "--px-per-m", "1e6"], "--px-per-m: must be in (0, 200]"),
    (["render-course", "testbed", "--px-per-m", "nan"], "--px-per-m: must be in (0, 200]"),
    (["drive", "--seed", str(2**32)], "--seed: must be in [0, 4294967295]"),
    (["terrain-physics", "--seconds", "0"], "--seconds: must be in [0.5, 600]"),
    (["terrain-physics", "--seconds", "1e4"], "--seconds: must be in [0.5, 600]"),
    (["collect", "--seconds", "-5"], "--seconds: must be in (0, inf)"),
    (["collect", "--workers", "0"], "--workers: must be in [1, inf)"),
    (["collect", "--train-courses", "-1"], "--train-courses: must be in [0, inf)"),
    (["collect", "--seconds", "inf"], "--seconds: must be in (0, inf)"),
    (["profile", "--repeats", "-5"], "--repeats: must be in [1, 10000]"),
    (["profile", "--repeats", "20000"], "--repeats: must be in [1, 10000]"),
    (["profile", "--repeats", "two"], "--repeats: 'two' is not an integer"),
    (["train-perception", "--frames-per-drive", "0"], "--frames-per-drive: must be in [1, inf)"),
    (["train-perception", "--k", "0"], "--k: must be in [1, 32]"),
    (["train-perception", "--k", "100"], "--k: must be in [1, 32]"),
    (["train-models", "--iters", "0"], "--iters: must be in [1, inf)"),
    (["train-models", "--out", "w", "--install"], "not allowed with argument --out"),
    (["train-perception", "--params", "p.npz", "--install"], "not allowed with argument --params"),
    (["train-perception", "--out", "p.npz", "--install"], "not allowed with argument --out"),
    (["compare", "--episodes", "0"], "--episodes: must be in [1, inf)"),
    (["compare", "--env", "CartPole-v1"], "invalid choice: 'CartPole-v1'"),
    (
        ["compare", "--env-kwargs", '{"max_seconds": "10"}'],
        "max_seconds must be a finite number > 0, got '10'",
    ),
    (["compare", "--env-kwargs", '{"bogus": 1}'], "unknown EnvConfig key(s) ['bogus']"),
    (["compare", "--env-kwargs", "[1]"], "must be a JSON object"),
    (["adapt", "--workers", "-1"], "--workers: must be in [1, inf)"),
    (["train-selector", "--timesteps", "0"], "--timesteps: must be in [1, inf)"),
    (["train-selector", "--n-envs", "0"], "--n-envs: must be in [1, inf)"),
    (["train-selector", "--eval-freq", "-1"], "--eval-freq: must be in [0, inf)"),
    (["train-selector", "--checkpoint-freq", "-1"], "--checkpoint-freq: must be in [0, inf)"),
    (["train-selector", "--eval-episodes", "0"], "--eval-episodes must be >= 1 when"),
    (["train-selector", "--hyperparams", '{"n_steps": "x"}'], "n_steps must be an int >= 1"),
    (["train-selector", "--hyperparams", '{"n_steps": 2.5}'], "n_steps must be an int >= 1"),
    (
        ["train-selector", "--hyperparams", '{"gamma": 1.5}'],
        "gamma must be a finite number >= 0 and <= 1",
    ),
    (["train-selector", "--hyperparams", '{"tau": 1}'], "unknown key 'tau' for ppo"),
    (["train-selector", "--algo", "a2c"], "invalid choice: 'a2c'"),
    (["sweep", "x.npz", "--max-inference-ms", "0"], "--max-inference-ms: must be in (0, inf)"),
]


@pytest.mark.parametrize("argv, message", BAD_OPTIONS, ids=lambda v: " ".join(v)[:40])
def test_bad_counts_sizes_and_values_are_one_line_errors_at_parse_time(argv, message, capsys):
    with pytest.raises(SystemExit) as exit_:
        main(argv)
    assert exit_.value.code == 2
    err = capsys.readouterr().err
    assert message in err and len(err.splitlines()) == 1, err


def test_output_paths_are_checked_before_any_work(tmp_path, capsys):
    a_file = tmp_path / "file.txt"
    a_file.write_text("x")
    cases = [
        (["render-course", "testbed", "--picture", str(tmp_path)], "is a folder; give a file name"),
        (["render-course", "testbed", "--picture", str(tmp_path / "x.gif")], "must end in .png"),
        (["render-course", "testbed", "--out", str(a_file / "x.png")], "is a file, not a folder"),
        (["compare", "--out", str(a_file)], "is a file; give a folder"),
        (["compare", "--out", str(a_file / "sub")], "is a file, not a folder"),
        (["drive-table", "--json-file", str(tmp_path)], "is a folder; give a file name"),
        (["profile", "--json-file", str(tmp_path / "p.txt")], "must end in .json"),
        (["train-models", "--data", str(tmp_path / "none.npz")], "does not exist"),
        (["learning-curve", str(tmp_path), "--picture", str(tmp_path)], "is a folder"),
        (["drive", "--picture", str(tmp_path)], "is a folder; give a file name"),
        (["eval-models", "--data", str(a_file), "--json-file", str(tmp_path)], "is a folder"),
        (["fit-prior", str(a_file), "--prior", str(tmp_path / "p.txt")], "must end in .npz"),
        (["switch-points", str(a_file), "--out", str(a_file)], "is a file; give a folder"),
        (["sweep", str(a_file), "--out", str(a_file)], "is a file; give a folder"),
        (["train-models", "--data", str(a_file), "--out", str(a_file)], "is a file; give"),
        (["collect", "--data", str(tmp_path)], "is a folder; give a file name"),
        (["fit-prior", str(a_file)], "the following arguments are required: --prior"),
        (["train-perception", "--params", str(tmp_path)], "is a folder; give a file name"),
    ]
    locked = tmp_path / "locked"
    locked.mkdir()
    locked.chmod(0o500)
    if not os.access(locked, os.W_OK):  # root may write anywhere
        cases.append((["compare", "--out", str(locked / "run")], "is not writable"))
    for argv, message in cases:
        with pytest.raises(SystemExit) as exit_:
            main(argv)
        err = capsys.readouterr().err
        assert exit_.value.code == 2 and message in err and len(err.splitlines()) == 1, err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["file.txt", "locked"]


def test_package_errors_are_one_line_on_stderr_with_status_2(tmp_path, capsys):
    assert main(["sweep", str(tmp_path / "none")]) == 2
    err = capsys.readouterr().err
    assert err.startswith("ado-gym sweep: error: ") and "neither a log file" in err
    assert len(err.splitlines()) == 1
    assert main(["report", str(tmp_path / "none")]) == 2
    assert "is not a folder" in capsys.readouterr().err


def test_interrupts_end_in_one_line_with_the_shell_status(monkeypatch, capsys):
    import signal

    from ado_gym import cli
    from ado_gym.workers import Interrupted

    def stopped_by(exc):
        def handler(args):
            raise exc

        return handler

    def courses_raising(exc):
        return dataclasses.replace(cli.COMMANDS["courses"], run=stopped_by(exc))

    monkeypatch.setitem(cli.COMMANDS, "courses", courses_raising(KeyboardInterrupt()))
    assert main(["courses"]) == 130
    assert capsys.readouterr().err == "ado-gym courses: interrupted\n"
    stop = courses_raising(Interrupted(signal.SIGTERM, "courses"))
    monkeypatch.setitem(cli.COMMANDS, "courses", stop)
    assert main(["courses"]) == 143
    err = capsys.readouterr().err
    assert "interrupted by SIGTERM" in err and len(err.splitlines()) == 1


def test_training_commands_write_a_user_folder_unless_told_to_install(tmp_path, monkeypatch):
    import functools

    from ado_gym.dynamics.weights import WEIGHTS_DIR
    from ado_gym.perception.classifier import DEFAULT_PARAMS_PATH
    from ado_gym.training import accuracy, perception_quality, train_models, train_perception

    data = tmp_path / "d.npz"
    data.write_bytes(b"")
    seen = []

    def recording(func, key=None):  # the CLI reads option defaults from func's signature
        @functools.wraps(func)
        def record(first, **kw):
            seen.append(kw[key] if key else first)
            return meta

        return record

    meta = {"heldout_error": {}, "train_seconds": 0.0}
    monkeypatch.setattr(accuracy, "format_accuracy", lambda table: "")
    monkeypatch.setattr(
        train_models, "train_models", recording(train_models.train_models, "out_dir")
    )
    for extra in ([], ["--install"], ["--out", str(tmp_path / "w")]):
        assert main(["train-models", "--data", str(data), *extra]) == 0
    assert seen == [train_models.DEFAULT_OUT, WEIGHTS_DIR, str(tmp_path / "w")]
    seen.clear()
    meta = {
        "cluster_vs_class": {},
        "timing": {"features_plus_classify_ms_per_frame": 0.0},
        "params_bytes": 0,
        "train_seconds": 0.0,
    }
    monkeypatch.setattr(perception_quality, "format_table", lambda table: "")
    monkeypatch.setattr(
        train_perception, "train_perception", recording(train_perception.train_perception)
    )
    for extra in ([], ["--install"]):
        assert main(["train-perception", *extra]) == 0
    assert seen == [train_perception.DEFAULT_OUT, DEFAULT_PARAMS_PATH]


def test_options_take_their_defaults_from_the_functions_they_call():
    from ado_gym.cli import build_parser
    from ado_gym.envs.config import EnvConfig
    from ado_gym.training.train_selector import TrainConfig

    args = build_parser("train-selector").parse_args(["train-selector"])
    assert (args.timesteps, args.n_envs, args.eval_freq) == (
        TrainConfig.timesteps,
        TrainConfig.n_envs,
        TrainConfig.eval_freq,
    )
    args = build_parser("drive").parse_args(["drive"])
    # the env follows the course's kind; course, planner and perception default to the env's
    assert (args.env, args.course, args.planner, args.perception) == (None, None, None, None)
    assert EnvConfig.perception == "camera"


def test_leaderboard_curves_take_all_or_last():
    from ado_gym.cli import build_parser

    def curves(*argv):
        return build_parser("leaderboard").parse_args(["leaderboard", *argv]).curves

    assert (curves(), curves("--curves"), curves("--curves", "last")) == (None, "all", "last")
    with pytest.raises(SystemExit):
        curves("--curves", "first")


def test_drive_drives_the_course_of_its_options_else_the_testbed():
    from ado_gym.cli import build_parser
    from ado_gym.cli.evaluate import _course_to_drive

    def course(*argv):
        return _course_to_drive(build_parser("drive").parse_args(["drive", *argv]))

    assert course() == "testbed"  # as before --env existed
    assert course("--env", "ADOOffroadProcedural-v0") == "hazards"
    assert course("--env", "ADOOffroad-v0", "--env-kwargs", '{"course": "rocky"}') == "rocky"
    assert course("--env-kwargs", '{"course": "rocky"}', "--course", "flat") == "flat"


def test_drive_and_drive_table_take_env_kwargs_and_shortcuts_on_top():
    from ado_gym.cli import build_parser
    from ado_gym.cli.options import shortcut_kwargs

    argv = ["--env", "ADOOffroadFast-v0", "--env-kwargs", '{"max_seconds": 2, "course": "rocky"}']
    args = build_parser("drive").parse_args(["drive", *argv, "--course", "flat"])
    assert args.env == "ADOOffroadFast-v0"
    assert shortcut_kwargs(args, course=args.course) == {"max_seconds": 2, "course": "flat"}
    args = build_parser("drive-table").parse_args(
        ["drive-table", *argv, "--planner", "paper", "--episodes", "3", "--first-seed", "7"]
    )
    assert (args.episodes, args.first_seed, args.planner) == (3, 7, "paper")
    assert shortcut_kwargs(args)["planner"] == "paper"


def test_the_command_table_names_every_handler_of_the_command_modules():
    from ado_gym import cli

    # every module a command's handler lives in: a new command module is covered as well
    modules = {sys.modules[e.run.__module__] for e in cli.COMMANDS.values()}
    assert {m.__name__.rsplit(".", 1)[1] for m in modules} >= {"world", "models", "offline"}
    public = {
        (m.__name__, name)
        for m in modules
        for name, f in vars(m).items()
        if inspect.isfunction(f) and f.__module__ == m.__name__ and not name.startswith("_")
    }
    named = set()
    for command, entry in cli.COMMANDS.items():
        attr = command.replace("-", "_")
        assert entry.run.__name__ == attr and entry.options.__name__ == f"{attr}_options"
        assert entry.run.__module__ == entry.options.__module__, command
        named |= {(entry.run.__module__, attr), (entry.run.__module__, f"{attr}_options")}
        if entry.check is not None:
            named.add((entry.check.__module__, entry.check.__name__))
    assert public == named  # no handler left out of the table, none listed twice
    assert cli.build_parser(None) is not None  # every command's options declare cleanly


def _subparsers():
    from ado_gym.cli import COMMANDS, build_parser

    sub = next(a for a in build_parser(None)._actions if a.dest == "command")
    return {name: sub.choices[name] for name in COMMANDS}


def _options(parser) -> dict:
    """option string -> action, hidden aliases included."""
    return {s: a for a in parser._actions for s in a.option_strings}


def test_one_vocabulary_across_commands():
    import argparse

    from ado_gym.cli.options import out_dir

    for name, p in _subparsers().items():
        opts = _options(p)
        if "--out" in opts and opts["--out"].help != argparse.SUPPRESS:
            assert opts["--out"].type is out_dir, f"{name} --out is not a folder"
        if "--json" in opts:
            assert isinstance(opts["--json"], argparse._StoreTrueAction), name
        if "--seeds" in opts and opts["--seeds"].help != argparse.SUPPRESS:
            assert name == "train-selector", f"{name} --seeds: episodes are --episodes"
    for name in ("compare", "adapt", "drive", "drive-table"):
        assert {"--env", "--env-kwargs", "--planner", "--perception"} <= set(
            _options(_subparsers()[name])
        ), name


def test_renamed_options_keep_their_old_spelling_hidden(tmp_path):
    import argparse

    from ado_gym.cli import build_parser

    pairs = [
        (["drive", "--out", "d.png"], "picture", "d.png"),
        (["drive", "--preset", "fast"], "planner", "fast"),
        (["drive-table", "--seeds", "3"], "episodes", 3),
        (["drive-table", "--preset", "fast"], "planner", "fast"),
        (["render-course", "flat", "--out", "c.png"], "picture", "c.png"),
        (["collect", "--out", "d.npz"], "data", "d.npz"),
        (["eval-models", "--out", "a.json"], "json_file", "a.json"),
        (["profile", "--out", "p.json"], "json_file", "p.json"),
        (["profile", "--preset", "fast"], "planner", "fast"),
        (["train-perception", "--out", "g.npz"], "out", "g.npz"),
        (["fit-prior", "logs", "--out", "p.npz"], "prior", "p.npz"),
        (["learning-curve", "run", "--out", "c.png"], "picture", "c.png"),
    ]
    (tmp_path / "data").mkdir()
    (tmp_path / "data" / "dynamics.npz").write_bytes(b"")  # eval-models' default --data
    for argv, dest, value in pairs:
        cwd = os.getcwd()
        os.chdir(tmp_path)
        try:
            args = build_parser(argv[0]).parse_args(argv)
        finally:
            os.chdir(cwd)
        assert getattr(args, dest) == value, argv
        alias = _options(_subparsers()[argv[0]])[argv[-2]]
        assert alias.help == argparse.SUPPRESS and alias.dest == dest, argv  # hidden from --help


def test_a_new_command_is_one_table_entry(monkeypatch, capsys):
    from ado_gym import cli

    def hello_options(p):
        p.add_argument("--name", default="world", help="who to greet")

    def hello(args):
        print(f"hello {args.name}")
        return 0

    monkeypatch.setitem(cli.COMMANDS, "hello", cli.Command("greet", hello_options, hello))
    assert main(["hello", "--name", "crawler"]) == 0
    assert capsys.readouterr().out == "hello crawler\n"
    assert "hello" in cli.build_parser("").format_help()  # listed by ado-gym --help


def test_every_option_has_its_own_help_and_no_none_default_is_printed():
    from ado_gym.cli import COMMANDS, build_parser

    parser = build_parser(None)
    sub = next(a for a in parser._actions if a.dest == "command")
    for name in COMMANDS:
        p = sub.choices[name]
        text = p.format_help()
        assert "(default: None)" not in text and "(default: False)" not in text, name
        for action in p._actions:
            assert action.help, (name, action.dest)
            assert action.help.strip().lower() != action.dest.replace("_", " "), (name, action)


def test_drive_prints_the_result_and_writes_the_picture(tmp_path, capsys):
    import re

    import cv2

    out = tmp_path / "drive.png"
    assert (
        main(
            [
                "drive",
                "--course",
                "flat",
                "--model",
                "M1",
                "--env",
                "ADOOffroadFast-v0",
                "--picture",
                str(out),
            ]
        )
        == 0
    )
    text = capsys.readouterr().out
    m = re.search(
        r"flat with fixed-m1 \(fast planner, seed 0\): (\w+), traversal ([\d.]+) s, "
        r"mean cross-track ([\d.]+) m",
        text,
    )
    assert m, text
    assert m.group(1) == "success" and 0 < float(m.group(2)) < 30 and float(m.group(3)) < 0.2
    picture = cv2.imread(str(out))
    assert picture is not None and picture.shape[2] == 3 and picture.std() > 10


def test_a_command_is_added_in_one_place(monkeypatch, capsys):
    """One ``COMMANDS`` entry is a command: parsed with its own options, checked, run, and
    listed by ``--help``."""
    from ado_gym import cli
    from ado_gym.cli.options import positive_int

    ran = []

    def options(p):
        p.add_argument("--times", type=positive_int, default=1, help="how often")

    def run(args):
        ran.append(args.times)
        return 0

    def check(args):
        return "--times 3 is not allowed here" if args.times == 3 else None

    monkeypatch.setitem(cli.COMMANDS, "echo-times", cli.Command("say it", options, run, check))
    assert main(["echo-times", "--times", "2"]) == 0 and ran == [2]
    for value, why in (("3", "not allowed here"), ("0", "--times")):  # check, then type
        with pytest.raises(SystemExit) as bad:
            main(["echo-times", "--times", value])
        assert bad.value.code == 2 and ran == [2]
        assert why in capsys.readouterr().err
    with pytest.raises(SystemExit):
        main(["--help"])
    assert "echo-times" in capsys.readouterr().out
