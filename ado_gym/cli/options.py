"""The shared pieces of the ``ado-gym`` subcommands: the one-line-error parser, the help
formatter, argparse types (counts, sizes, output paths, JSON) and the option groups that
several commands declare alike (``--env``/``--env-kwargs``, ``--backend``/``--address``,
``--out``/``--install``, ``--models``).

One vocabulary across commands:

- ``--json`` is a flag: print JSON to stdout instead of text. ``--json-file FILE.json``
  writes the same JSON to a file.
- ``--out DIR`` is always a folder the command writes into. A command that writes one
  file names it by what it holds: ``--picture FILE.png``, ``--data FILE.npz`` (a dynamics
  dataset: written by ``collect``, read by ``train-models`` and ``eval-models``),
  ``--prior FILE.npz``, ``--params FILE.npz``, ``--json-file FILE.json``.
- ``--episodes N`` is a count of episodes (seeds ``--first-seed`` .. + N - 1) per
  selector; ``--seeds N`` is a count of training seeds (``train-selector``); ``--seed S``
  is one seed.
- ``--env`` and ``--env-kwargs`` are a registered id and its ``gym.make`` kwargs on every
  command that drives the env; ``--planner``, ``--perception`` and ``--course`` are
  shortcuts for the kwargs of those names, set over ``--env-kwargs``.

Renamed options keep their old spelling as a hidden alias (``renamed``), listed in
CHANGELOG.md.

Nothing here imports torch or pybullet at module level: ``ado-gym --help`` stays quick.
"""

from __future__ import annotations

import argparse
import dataclasses
import inspect
import json
import math
import os
from collections.abc import Callable


class Parser(argparse.ArgumentParser):
    """An ``ArgumentParser`` whose errors are one line: ``ado-gym CMD: error: ...``."""

    def error(self, message: str):
        self.exit(2, f"{self.prog}: error: {message} (see `{self.prog} --help`)\n")


class HelpFormatter(argparse.ArgumentDefaultsHelpFormatter):
    """Appends ``(default: X)`` to an option's help only when X is a real value: not for
    ``None`` (the help says what happens without the option), not for flags (``False``)."""

    def _get_help_string(self, action):
        if action.default is None or action.default is False or action.default == []:
            return action.help
        return super()._get_help_string(action)


def default_of(func: Callable, name: str):
    """The default of parameter ``name`` of ``func`` (a function or a dataclass)."""
    if dataclasses.is_dataclass(func):
        field = {f.name: f for f in dataclasses.fields(func)}[name]
        if field.default_factory is not dataclasses.MISSING:
            return field.default_factory()
        return field.default
    default = inspect.signature(func).parameters[name].default
    if default is inspect.Parameter.empty:
        raise TypeError(f"{func.__qualname__} has no default for {name}")
    return default


def number(cast, low: float, high: float = math.inf, low_open: bool = False):
    """An argparse type: a ``cast`` number in [low, high] (or (low, high])."""
    bracket = "(" if low_open else "["
    upper = "inf)" if high == math.inf else (f"{high:d}]" if cast is int else f"{high:g}]")

    def parse(text: str):
        try:
            value = cast(text)
        except ValueError:
            kind = "an integer" if cast is int else "a number"
            raise argparse.ArgumentTypeError(f"{text!r} is not {kind}") from None
        ok = math.isfinite(value) and (value > low if low_open else value >= low)
        if not (ok and value <= high):
            raise argparse.ArgumentTypeError(f"must be in {bracket}{low:g}, {upper}, got {text}")
        return value

    parse.__name__ = cast.__name__  # argparse names the type in its messages
    return parse


positive_int = number(int, 1)
non_negative_int = number(int, 0)
positive_float = number(float, 0, low_open=True)
non_negative_float = number(float, 0)
#: Image scale of the top-down pictures, px/m: an 8 m course is at most 1600 px wide.
px_per_m = number(float, 0, 200, low_open=True)
#: An episode seed (``drive_episode`` takes 32-bit seeds).
episode_seed = number(int, 0, 2**32 - 1)


def _nearest_existing(path: str) -> str:
    path = os.path.abspath(path)
    while not os.path.exists(path):
        path = os.path.dirname(path)
    return path


def _check_creatable(path: str) -> None:
    """Raise ``ArgumentTypeError`` unless ``path`` can be created: its nearest existing
    ancestor is a writable folder."""
    ancestor = _nearest_existing(os.path.dirname(os.path.abspath(path)) or ".")
    if not os.path.isdir(ancestor):
        raise argparse.ArgumentTypeError(f"{path}: {ancestor} is a file, not a folder")
    if not os.access(ancestor, os.W_OK | os.X_OK):
        raise argparse.ArgumentTypeError(f"{path}: folder {ancestor} is not writable")


def out_file(*exts: str):
    """An argparse type: a file to write (not a folder; parent creatable; extension)."""

    def parse(text: str) -> str:
        if os.path.isdir(text):
            raise argparse.ArgumentTypeError(f"{text} is a folder; give a file name")
        if exts and os.path.splitext(text)[1].lower() not in exts:
            raise argparse.ArgumentTypeError(f"{text} must end in {' or '.join(exts)}")
        if os.path.exists(text) and not os.access(text, os.W_OK):
            raise argparse.ArgumentTypeError(f"{text} is not writable")
        _check_creatable(text)
        return text

    parse.__name__ = "file"
    parse.metavar = f"FILE{exts[0]}" if exts else "FILE"  # build_parser shows it in --help
    return parse


def out_dir(text: str) -> str:
    """An argparse type: a folder to write into (not a file; creatable, writable)."""
    if os.path.exists(text) and not os.path.isdir(text):
        raise argparse.ArgumentTypeError(f"{text} is a file; give a folder")
    if os.path.isdir(text) and not os.access(text, os.W_OK | os.X_OK):
        raise argparse.ArgumentTypeError(f"folder {text} is not writable")
    _check_creatable(os.path.join(text, "x"))
    return text


out_dir.__name__ = "folder"
out_dir.metavar = "DIR"


def existing_file(text: str) -> str:
    """An argparse type: a file that exists."""
    if not os.path.isfile(text):
        raise argparse.ArgumentTypeError(f"{text} does not exist or is not a file")
    return text


existing_file.__name__ = "file"
existing_file.metavar = "FILE"


def json_object(text: str) -> dict:
    """An argparse type: a JSON object."""
    try:
        value = json.loads(text)
    except json.JSONDecodeError as exc:
        raise argparse.ArgumentTypeError(
            f"must be a JSON object, e.g. '{{\"max_seconds\": 30}}' ({exc})"
        ) from None
    if not isinstance(value, dict):
        raise argparse.ArgumentTypeError(f"must be a JSON object, got {text!r}")
    return value


json_object.__name__ = "JSON"
json_object.metavar = "JSON"


def env_kwargs(text: str) -> dict:
    """An argparse type: a JSON object of ``gym.make`` kwargs that ``EnvConfig`` accepts."""
    from ado_gym.envs.config import EnvConfig

    value = json_object(text)
    try:
        EnvConfig.from_kwargs(**value)
    except ValueError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None
    except TypeError as exc:  # e.g. a quoted number: "10" > 0
        raise argparse.ArgumentTypeError(f"a value of the wrong type in {text} ({exc})") from None
    return value


env_kwargs.__name__ = "JSON"
env_kwargs.metavar = "JSON"


def check_env_kwargs(env_id: str, kwargs: dict) -> str | None:
    """Why ``kwargs`` do not fit env ``env_id`` (an online or a replay env), or None."""
    from ado_gym.config import from_dict
    from ado_gym.envs.replay import ReplayConfig
    from ado_gym.training.train_selector import is_replay

    if not is_replay(env_id):
        try:
            env_kwargs(json.dumps(kwargs))
        except argparse.ArgumentTypeError as exc:
            return f"argument --env-kwargs: {exc}"
        return None
    try:
        from_dict(ReplayConfig, kwargs)
    except (ValueError, TypeError) as exc:
        return f"argument --env-kwargs: {exc}"
    return None


def budget_pair(text: str):
    """An argparse type: ``KxH`` (e.g. ``250x15``) -> (K, H), or ``default``."""
    from ado_gym.planning.config import check_budgets

    if text == "default":
        return text
    k, sep, h = text.partition("x")
    try:
        return check_budgets([[int(k), int(h)]])[0]
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"a budget is KxH (samples x horizon, e.g. 250x15) or 'default', got {text!r}"
        ) from None


budget_pair.__name__ = "KxH"


def renamed(p, action: argparse.Action, *old: str) -> argparse.Action:
    """Accept the old spellings ``old`` of ``action`` (same destination and type), hidden
    from ``--help``; returns ``action``. ``p`` may be a mutually exclusive group, so an
    alias excludes what the option excludes."""
    p.add_argument(
        *old,
        dest=action.dest,
        type=action.type,
        choices=action.choices,
        nargs=action.nargs,
        default=argparse.SUPPRESS,  # the new spelling's default stands
        help=argparse.SUPPRESS,
    )
    return action


def install_options(p, flag: str, default: str, what: str, out_type) -> None:
    """``flag`` (where to write; e.g. --out DIR) and --install of the training commands
    (they exclude each other)."""
    where = p.add_mutually_exclusive_group()
    out = where.add_argument(
        flag,
        dest="out",
        type=out_type,
        default=None,
        help=f"where to write the {what}; default: {default}",
    )
    if flag != "--out":
        renamed(where, out, "--out")
    where.add_argument(
        "--install",
        action="store_true",
        help=f"replace the package's shipped {what} (installed as one unit)",
    )


def backend_options(p) -> None:
    """--backend and --address of the batch commands (``backends.run_tasks``)."""
    from ado_gym.backends import BACKENDS, run_tasks

    p.add_argument(
        "--backend",
        choices=BACKENDS,
        default=default_of(run_tasks, "backend"),
        help="where the work runs: local processes, or Ray (pip install -e '.[ray]')",
    )
    p.add_argument(
        "--address",
        default=None,
        help="Ray cluster to join: 'auto' (this machine's) or HOST:PORT; default: a new "
        "Ray instance on this machine with --workers CPUs",
    )


def env_options(p, by_course: bool = False) -> None:
    """--env and --env-kwargs (default: the first id, no extra kwargs), --planner and
    --perception (shortcuts for the kwargs of those names). ``by_course``: --env defaults to
    None, the id of the course's kind (``eval.drive.env_id_for``)."""
    import ado_gym
    from ado_gym.envs.config import PERCEPTION_MODES
    from ado_gym.planning.config import PRESETS

    if by_course:
        p.add_argument(
            "--env",
            choices=ado_gym.ENV_IDS,
            default=None,
            help="registered env id; default: ADOOffroadProcedural-v0 for a course drawn per "
            "reset (hazards, procedural), else ADOOffroad-v0",
        )
    else:
        p.add_argument(
            "--env", choices=ado_gym.ENV_IDS, default=ado_gym.ENV_IDS[0], help="registered env id"
        )
    p.add_argument(
        "--env-kwargs",
        type=env_kwargs,
        default={},
        help="JSON of extra gym.make kwargs, e.g. '{\"max_seconds\": 30}'",
    )
    planner = p.add_argument(
        "--planner",
        choices=tuple(PRESETS),
        default=None,
        help="MPPI preset (sets the env kwarg planner); default: the env's",
    )
    renamed(p, planner, "--preset")
    p.add_argument(
        "--perception",
        choices=PERCEPTION_MODES,
        default=None,
        help="terrain perception (sets the env kwarg perception); default: the env's",
    )


def shortcut_kwargs(args, **more) -> dict:
    """--env-kwargs with the shortcut options that were given (``more``: name -> value,
    e.g. the course) set on top; a shortcut left at None keeps the env's value."""
    kwargs = dict(args.env_kwargs)
    for name in ("planner", "perception"):
        if getattr(args, name, None) is not None:
            kwargs[name] = getattr(args, name)
    kwargs.update({k: v for k, v in more.items() if v is not None})
    return kwargs


def episode_options(
    p,
    func: Callable,
    out: str | None,
    first_seed: bool = False,
    by_course: bool = False,
    old_episodes: tuple[str, ...] = (),
) -> None:
    """The options of the commands that run episodes in batches, defaults ``func``'s:
    ``env_options`` (``by_course`` as there), --episodes (``old_episodes``: its earlier
    spellings), --out
    (default ``out``; None: the command writes no folder), --first-seed (with
    ``first_seed``), --workers, --backend, --address."""
    env_options(p, by_course=by_course)
    episodes = p.add_argument(
        "--episodes",
        type=positive_int,
        default=default_of(func, "episodes"),
        help="episodes (seeds) per selector" + (" and course" if by_course else ""),
    )
    if old_episodes:
        renamed(p, episodes, *old_episodes)
    if out is not None:
        p.add_argument(
            "--out", type=out_dir, default=out, help="output folder (a rerun resumes its episodes)"
        )
    if first_seed:
        p.add_argument(
            "--first-seed",
            type=non_negative_int,
            default=default_of(func, "first_seed"),
            help="seed of the first episode",
        )
    p.add_argument(
        "--workers",
        type=positive_int,
        default=default_of(func, "workers"),
        help="episodes run at once (local processes, or Ray CPUs)",
    )
    backend_options(p)


def model_options(p, func: Callable) -> None:
    """--models of the commands that build a library (specs: names or entry points)."""
    p.add_argument(
        "--models",
        nargs="+",
        default=list(default_of(func, "models")),
        help="model specs: M1, M2, M3 or package.module:ModelClass[:key=value,...]",
    )


def json_options(p, what: str, file: bool = True, old_file: tuple[str, ...] = ()) -> None:
    """--json (print ``what`` as JSON instead of text) and, with ``file``, --json-file
    (also write it to FILE.json); ``old_file``: earlier spellings of --json-file."""
    p.add_argument("--json", action="store_true", help=f"print {what} as JSON instead of text")
    if file:
        action = p.add_argument(
            "--json-file",
            type=out_file(".json"),
            default=None,
            help=f"also write {what} as JSON to this file",
        )
        if old_file:
            renamed(p, action, *old_file)


def write_json(path: str | None, doc) -> None:
    """Write ``doc`` as indented JSON to ``path`` atomically (None: nothing)."""
    if path:
        from ado_gym.io import atomic_write_text

        atomic_write_text(path, json.dumps(doc, indent=2) + "\n")
