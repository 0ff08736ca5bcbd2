"""Every ``ado-gym`` command of README.md and docs/ parses with the real parser, and the
cheap ones run.

Commands come from two places: the shell blocks of a page (continuation lines joined,
comments dropped, ``VAR=value`` prefixes and ``$VAR`` of the block expanded) and its inline
code spans that start with ``ado-gym``. A command with placeholders (``[--env ID]``,
``NAME``, ``LOGS...``, ``ppo|dqn``) is a template: its command and every option it names
must exist. Every other command must parse as written. Inputs that an earlier step of a
page makes (``--data data/dynamics.npz``) are not checked for existence here; every output
path is, in a scratch folder.

Which commands run: ``CHEAP`` (seconds each, run here as written). Every other command is
listed in ``NOT_RUN`` with the reason (what it costs); a documented command of a name in
neither fails the test, so a new page cannot add a command nobody looked at. Python blocks
likewise: every one compiles and resets an env before stepping it; those of
``PYTHON_RUN`` run, the others are listed in ``PYTHON_NOT_RUN`` with the reason.
"""

from __future__ import annotations

import argparse
import pathlib
import re
import shlex
import textwrap

import pytest

ROOT = pathlib.Path(__file__).resolve().parents[1]
PAGES = [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]
FENCE = re.compile(r"^[ \t]*```(\w*)[^\n]*\n(.*?)^[ \t]*```", flags=re.S | re.M)

#: Commands run as written (seconds each, no episodes).
CHEAP = {"courses", "render-course", "models"}
#: Why the other commands are parsed but not run here: what one documented run costs.
NOT_RUN = {
    "leaderboard": "drives hundreds of episodes (tests/eval/test_leaderboard.py runs a tiny board)",
    "terrain-physics": "drives every terrain class in the simulator (about a minute)",
    "collect": "records hours of exploratory driving",
    "train-models": "trains M2 and M3 (about an hour) and needs a collected dataset",
    "eval-models": "needs a collected dataset (data/dynamics.npz, hours of collect)",
    "train-perception": "drives the camera over every class and fits the GMM (minutes)",
    "profile": "times hundreds of MPPI plans per model (minutes)",
    "drive": "drives a whole course with the paper planner (minutes)",
    "drive-table": "drives 45 episodes by default (an hour)",
    "compare": "drives 1-20 episodes per selector (minutes to hours)",
    "adapt": "drives the adaptation conditions (an hour)",
    "stats": "needs the logs of a compare run",
    "report": "needs the outputs of compare, adapt or sweep",
    "switch-points": "needs the logs of a compare run",
    "sweep": "needs the logs of a compare run (and replays 316,231 configs per mode)",
    "dataset": "needs the logs of a compare run",
    "ope": "needs the logs of a compare run",
    "fit-prior": "needs the logs of fixed-model runs on training courses",
    "train-selector": "trains for thousands of decisions (minutes to hours)",
    "learning-curve": "needs a train-selector run",
}

#: What makes a command a template: an optional part ``[--x ...]`` or ``[NAME]``, a choice
#: ``a|b``, a repetition ``...``, or a placeholder word: ``NAME``, ``FILE.png``, ``KxH``,
#: ``NS/NAME-vN`` (alone or after ``=``, ``/`` or ``:``).
#: Commands the pages document before the command table has them: command -> why. Their
#: commands are reported as skipped; once the table has one, its entry here fails a test.
PENDING: dict[str, str] = {}

_PLACEHOLDER = re.compile(
    r"\[(--|[A-Z])|\||\.\.\."
    r"|(^|[\s=/:])([A-Z][A-Z_]*(\.[a-z]+)?|[A-Z]x[A-Z]|[A-Z]+/[A-Z]+-v[A-Z])(?=$|[\s/,])"
)


def _shell_commands(block: str) -> list[str]:
    """The ``ado-gym`` commands of a shell block, continuation lines joined and the block's
    ``VAR=value`` assignments expanded."""
    text = re.sub(r"\\\n\s*", " ", block)
    variables, commands = {}, []
    for line in text.splitlines():
        line = line.split(" #")[0].strip() if not line.lstrip().startswith("#") else ""
        assignment = re.fullmatch(r"(\w+)=(\S.*)", line)
        if assignment and len(shlex.split(assignment[2])) == 1:
            # used inside double quotes ("{$K, ...}"), where bash does not re-split it
            variables[assignment[1]] = shlex.split(assignment[2])[0].replace('"', '\\"')
            continue
        line = re.sub(r"^(\w+=\S+\s+)+", "", line)  # OMP_NUM_THREADS=1 ado-gym ...
        line = re.sub(r"\$(\w+)", lambda m: variables.get(m[1], m[0]), line)
        if line.startswith("ado-gym "):
            commands.append(line)
        elif "&& ado-gym " in line:  # the README's one-line install and first run
            commands.append("ado-gym " + line.split("&& ado-gym ", 1)[1])
    return commands


#: The (page, command) pairs found in inline code spans rather than shell blocks.
_INLINE: set[tuple[str, str]] = set()


def documented_commands() -> list[tuple[str, str]]:
    """(page, command) for every ``ado-gym`` command of the pages."""
    found = []
    for page in PAGES:
        text = page.read_text()
        for lang, block in FENCE.findall(text):
            if lang in ("", "bash", "sh", "shell"):
                found += [(page.name, c) for c in _shell_commands(textwrap.dedent(block))]
        prose = FENCE.sub("", text)
        for span in re.findall(r"`(?:[A-Z_]+=\S+\s+)*(ado-gym\s[^`]+)`", prose):
            if not span.split()[1].endswith(":"):  # not a message ado-gym prints
                found.append((page.name, " ".join(span.split())))
                _INLINE.add(found[-1])
    return found


COMMANDS = documented_commands()


def _parser_of(command: str) -> argparse.ArgumentParser:
    from ado_gym.cli import build_parser

    parser = build_parser(command)
    sub = next(a for a in parser._actions if a.dest == "command")
    return parser, sub.choices[command]


def _visible_options(sub: argparse.ArgumentParser) -> set[str]:
    return {s for a in sub._actions if a.help != argparse.SUPPRESS for s in a.option_strings}


def test_the_pages_have_commands_and_every_command_is_looked_at():
    from ado_gym.cli import COMMANDS as TABLE

    assert len(COMMANDS) > 80
    assert set(CHEAP) | set(NOT_RUN) == set(TABLE)  # every command of the table, once
    assert not set(CHEAP) & set(NOT_RUN)
    assert not set(PENDING) & set(TABLE), "in the table now: move it from PENDING"
    documented = {shlex.split(c)[1] for _, c in COMMANDS} - {"--help", "CMD"}
    assert documented <= set(TABLE) | set(PENDING), documented - set(TABLE)


@pytest.mark.parametrize("page, command", COMMANDS, ids=[f"{p}: {c}" for p, c in COMMANDS])
def test_every_documented_command_parses(page, command, tmp_path, monkeypatch, capsys):
    from ado_gym.cli import build_parser
    from ado_gym.cli.options import existing_file

    argv = shlex.split(command)[1:]
    if argv[0] in PENDING:
        pytest.skip(f"ado-gym {argv[0]}: {PENDING[argv[0]]}")
    if argv[0] in ("CMD", "--help", "--version"):  # options of the command itself
        with pytest.raises(SystemExit) as exit_:
            build_parser("").parse_args(["--help" if argv[0] == "CMD" else argv[0]])
        assert exit_.value.code == 0
        return
    parser, sub = _parser_of(argv[0])
    if len(argv) == 1 and (page, command) in _INLINE:  # prose naming a command
        return
    if "--help" in argv:
        with pytest.raises(SystemExit) as exit_:
            parser.parse_args(argv)
        assert exit_.value.code == 0, f"{page}: {command}"
        return
    if _PLACEHOLDER.search(command):  # a template: the command and its options exist
        named = {t.split("=")[0] for t in argv if t.startswith("--")}
        assert named <= _visible_options(sub), f"{page}: {command}: {named - _visible_options(sub)}"
        return
    for action in sub._actions:  # an input made by an earlier step of the page
        if action.type is existing_file:
            action.type = str
    monkeypatch.chdir(tmp_path)
    try:
        args = parser.parse_args(argv)
    except SystemExit:
        pytest.fail(f"{page}: {command}: {capsys.readouterr().err.strip()}")
    assert args.check(args) is None, f"{page}: {command}: {args.check(args)}"
    used = {t.split("=")[0] for t in argv if t.startswith("--")}
    assert used <= _visible_options(sub), f"{page}: {command} uses an old spelling"


def _cheap_commands() -> list[tuple[str, str]]:
    return [
        (p, c) for p, c in COMMANDS if shlex.split(c)[1] in CHEAP and not _PLACEHOLDER.search(c)
    ]


@pytest.mark.parametrize("page, command", _cheap_commands())
def test_the_cheap_commands_run_as_written(page, command, tmp_path, monkeypatch, capsys):
    from ado_gym.cli import main

    monkeypatch.chdir(tmp_path)
    if "ado_plugins" in command:  # the page runs it with PYTHONPATH=examples
        monkeypatch.syspath_prepend(str(ROOT / "examples"))
    assert main(shlex.split(command)[1:]) == 0, f"{page}: {command}"
    assert capsys.readouterr().out.strip()


def test_the_cheap_commands_include_one_of_each_kind():
    ran = {shlex.split(c)[1] for _, c in _cheap_commands()}
    assert ran == CHEAP, CHEAP - ran


#: Pages whose python blocks run here (seconds each).
PYTHON_RUN = {"offline.md", "own-selector.md"}
#: Pages whose python blocks are compiled, not run, and why.
PYTHON_NOT_RUN = {
    "README.md": "run by tests/test_readme.py",
    "selectors.md": "builds my_pkg.selectors:MySelector, a module of the reader's",
    "plugins.md": "builds my_pkg.models:MyModel, a module of the reader's",
    "joint.md": "plans with the paper planner (the joint ids: tests/envs/test_env_checkers.py)",
    "planner.md": "plans on a CUDA GPU (tests/envs/test_device.py, where torch sees one)",
}


def _python_blocks() -> list[tuple[str, str]]:
    return [
        (page.name, textwrap.dedent(block))
        for page in PAGES
        for lang, block in FENCE.findall(page.read_text())
        if lang == "python"
    ]


def test_python_blocks_compile_and_reset_before_they_step():
    blocks = _python_blocks()
    assert {p for p, _ in blocks} == PYTHON_RUN | set(PYTHON_NOT_RUN)  # each page looked at
    for page, code in blocks:
        compile(code, page, "exec")
        step, reset = code.find(".step("), code.find(".reset(")
        assert step < 0 or 0 <= reset < step, f"{page}: a block steps before reset"


#: How a run block is shrunk to seconds: page -> (text as documented, text run). The
#: offline page's branches drive 8 whole hazard courses and re-drive a dataset's episodes
#: (CPU-minutes); here one course and one dataset episode, 10 decisions, 0.5 s branches.
SHRINK = {
    "offline.md": (
        ("seeds=range(8))", "seeds=range(1), settings=SMALL)"),
        ("settings=BranchSettings(branch_seconds=2.0, every=5),", "settings=SMALL, episodes=[0],"),
    ),
}
#: What a shrunk page's blocks run after (the names its SHRINK texts use).
SHRINK_PRELUDE = {
    "offline.md": "from ado_gym.eval.branches import BranchSettings\n"
    "SMALL = BranchSettings(branch_seconds=0.5, every=5, max_decisions=10)\n",
}


@pytest.mark.parametrize("page", sorted(PYTHON_RUN))
def test_the_cheap_python_blocks_run(page, tmp_path, monkeypatch):
    # the offline page reads the shipped dataset (MINARI_DATASETS_PATH=ROOT in its text)
    monkeypatch.setenv("MINARI_DATASETS_PATH", str(ROOT / "ado_gym" / "envs" / "datasets"))
    monkeypatch.chdir(tmp_path)
    text = "\n".join(code for name, code in _python_blocks() if name == page)
    for documented, _ in SHRINK.get(page, ()):
        assert documented in text, f"{page} no longer has {documented!r}: update SHRINK"
    for name, code in _python_blocks():
        if name == page:
            for documented, run in SHRINK.get(page, ()):
                code = code.replace(documented, run)
            exec(compile(SHRINK_PRELUDE.get(page, "") + code, page, "exec"), {})


def test_every_command_has_a_row_on_the_commands_page_and_a_name_in_the_readme():
    from ado_gym.cli import COMMANDS

    page = (ROOT / "docs" / "commands.md").read_text()
    listed = set(re.findall(r"^\| `ado-gym ([a-z-]+)", page, flags=re.M))
    assert listed == set(COMMANDS), set(COMMANDS) ^ listed
    readme = (ROOT / "README.md").read_text()
    section = readme.split("## Commands\n", 1)[1].split("\n## ", 1)[0]
    named = set(re.findall(r"`([a-z-]+)`", section))
    assert set(COMMANDS) <= named, set(COMMANDS) - named
