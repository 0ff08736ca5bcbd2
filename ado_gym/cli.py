"""The ``ado-gym`` command.

Each subcommand's options are declared next to the function it calls: their defaults
are that function's (or its config dataclass's) defaults, read when the subcommand's
parser is built, so there is no second copy here. ``ado-gym --help`` builds no
subcommand options (no torch or pybullet import); ``ado-gym CMD ...`` builds only
CMD's. Counts, sizes and output paths are checked while parsing, before any work.
Handlers are thin: they call the package and print.

Errors a user can cause (``AdoGymError``, ``ValueError``, ``FileNotFoundError``) print
one line to stderr and exit with status 2; a run stopped by Ctrl-C or SIGTERM prints one
line and exits with 130 or 143 (128 + the signal), its workers stopped.
"""

from __future__ import annotations

import argparse
import dataclasses
import inspect
import json
import math
import os
import shlex
import sys
from collections.abc import Callable, Sequence

from ado_gym.errors import AdoGymError
from ado_gym.workers import Interrupted

# --------------------------------------------------------------------------- parsing


class _Parser(argparse.ArgumentParser):
    """An ``ArgumentParser`` whose errors are one line: ``ado-gym CMD: error: ...``."""

    def error(self, message: str):
        self.exit(2, f"{self.prog}: error: {message} (see `{self.prog} --help`)\n")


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


def _number(cast, low: float, high: float = math.inf, low_open: bool = False):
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


positive_int = _number(int, 1)
non_negative_int = _number(int, 0)
positive_float = _number(float, 0, low_open=True)
non_negative_float = _number(float, 0)
#: Image scale of the top-down pictures, px/m: an 8 m course is at most 1600 px wide.
px_per_m = _number(float, 0, 200, low_open=True)
#: An episode seed (``drive_episode`` takes 32-bit seeds).
episode_seed = _number(int, 0, 2**32 - 1)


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


def existing_file(text: str) -> str:
    """An argparse type: a file that exists."""
    if not os.path.isfile(text):
        raise argparse.ArgumentTypeError(f"{text} does not exist or is not a file")
    return text


existing_file.__name__ = "file"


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


def _check_hyperparams(algo: str, hyperparams: dict) -> str | None:
    """Why ``hyperparams`` do not fit ``algo``'s, or None: known keys, values of the
    default's kind and range (``train_selector.check_hyperparam``)."""
    from ado_gym.training.train_selector import DEFAULT_HYPERPARAMS, check_hyperparam

    defaults = DEFAULT_HYPERPARAMS[algo]
    for key, value in hyperparams.items():
        if key not in defaults:
            return f"--hyperparams: unknown key {key!r} for {algo}; valid: {', '.join(defaults)}"
        try:
            check_hyperparam(key, value, defaults[key])
        except AdoGymError as exc:
            return f"--{exc}"  # "--hyperparams: n_steps must be an int >= 1, got 'x'"
    return None


def _check_train_selector(args) -> str | None:
    """Why train-selector's options do not fit together, or None."""
    if args.eval_freq and args.eval_episodes < 1:
        return "--eval-episodes must be >= 1 when --eval-freq > 0 (--eval-freq 0: no evaluations)"
    if args.seeds is not None and not args.eval_freq:
        return "--seeds chooses the shipped seed by its evaluations: give --eval-freq > 0"
    problem = _check_env_kwargs(args.env, args.env_kwargs)
    if problem is None and args.eval_env_kwargs is not None:
        problem = _check_env_kwargs(args.env, args.eval_env_kwargs)
        problem = problem and problem.replace("--env-kwargs", "--eval-env-kwargs")
    return problem or _check_hyperparams(args.algo, args.hyperparams)


def _check_env_kwargs(env_id: str, kwargs: dict) -> str | None:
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


# --------------------------------------------------------------------------- commands
# Each command: an ``_opts_NAME(p)`` that declares its options, and a ``_cmd_NAME(args)``.


def _opts_courses(p):
    p.add_argument("--seed", type=non_negative_int, default=None, help="procedural course seed")
    p.add_argument("--json", action="store_true", help="print JSON summaries")


def _cmd_courses(args) -> int:
    from ado_gym.terrain.courses import COURSE_DESCRIPTIONS, COURSE_NAMES, make_course

    summaries = [make_course(n, seed=args.seed).summary() for n in COURSE_NAMES]
    if args.json:
        print(json.dumps(summaries, indent=2))
        return 0
    width = max(len(n) for n in COURSE_NAMES)
    for name, s in zip(COURSE_NAMES, summaries, strict=True):
        print(f"{name:<{width}}  {COURSE_DESCRIPTIONS[name]}")
        classes = ", ".join(f"{k} {v:.0%}" for k, v in s["classes"].items() if v > 0)
        print(
            f"{'':<{width}}  path {s['path_length_m']:.1f} m, elevation range "
            f"{s['elevation_range_m']:.2f} m, {classes}"
        )
    return 0


def _opts_render_course(p):
    from ado_gym.terrain.courses import COURSE_NAMES
    from ado_gym.terrain.render import TopDownView

    p.add_argument("name", choices=COURSE_NAMES, help="course name")
    p.add_argument("--out", type=out_file(".png", ".jpg", ".jpeg"), default="course.png")
    p.add_argument("--seed", type=non_negative_int, default=None, help="procedural course seed")
    p.add_argument(
        "--px-per-m",
        type=px_per_m,
        default=default_of(TopDownView, "px_per_m"),
        help="image scale, pixels per metre, in (0, 200]",
    )


def _cmd_render_course(args) -> int:
    from ado_gym.terrain.courses import make_course
    from ado_gym.terrain.render import TopDownView, save_rgb

    course = make_course(args.name, seed=args.seed)
    save_rgb(args.out, TopDownView(course, px_per_m=args.px_per_m).course_image())
    print(f"wrote {args.out} ({course.name}, path {course.path_length():.1f} m)")
    return 0


def _opts_terrain_physics(p):
    from ado_gym.sim.calibration import terrain_table

    p.add_argument(
        "--seconds",
        type=_number(float, 0.5, 600),
        default=default_of(terrain_table, "seconds"),
        help="duration of each test drive, s, in [0.5, 600]",
    )


def _cmd_terrain_physics(args) -> int:
    from ado_gym.sim.calibration import (
        format_step_response,
        format_table,
        step_response,
        terrain_table,
    )

    print(format_table(terrain_table(seconds=args.seconds)))
    print()
    print(format_step_response(step_response()))
    return 0


def _opts_collect(p):
    from ado_gym.training.collect import collect, plan_episodes

    p.add_argument("--out", type=out_file(".npz"), default="data/dynamics.npz", help="(resumable)")
    for flag, name, kind, text in (
        ("--train-courses", "train_procedural", non_negative_int, "procedural training courses"),
        ("--heldout-courses", "heldout_procedural", non_negative_int, "procedural held out"),
        ("--named-repeats", "named_repeats", non_negative_int, "episodes per named course"),
        ("--seconds", "seconds", positive_float, "length of each episode, s"),
        ("--seed", "seed", non_negative_int, "seed of the exploration commands"),
    ):
        default = default_of(plan_episodes, name)
        p.add_argument(flag, type=kind, default=default, help=text)
    p.add_argument("--workers", type=positive_int, default=default_of(collect, "workers"))


def _cmd_collect(args) -> int:
    from ado_gym.training.collect import collect, plan_episodes

    episodes = plan_episodes(
        args.train_courses, args.heldout_courses, args.seconds, args.seed, args.named_repeats
    )
    summary = collect(args.out, episodes, workers=args.workers, command=args.command_line)
    print(json.dumps(summary, indent=2))
    return 0


def _install_options(p, default: str, what: str, out_type) -> None:
    """--out and --install of the training commands (they exclude each other)."""
    where = p.add_mutually_exclusive_group()
    where.add_argument("--out", type=out_type, default=None, help=f"default: {default}")
    where.add_argument(
        "--install",
        action="store_true",
        help=f"replace the package's shipped {what} (installed as one unit)",
    )


def _opts_train_models(p):
    from ado_gym.training.train_models import DEFAULT_OUT, train_models

    p.add_argument("--data", type=existing_file, default="data/dynamics.npz")
    _install_options(p, DEFAULT_OUT, "weights", out_dir)
    p.add_argument("--seed", type=non_negative_int, default=default_of(train_models, "seed"))
    for flag, name, text in (
        ("--iters", "iters", "optimiser steps for M2"),
        ("--m3-iters", "m3_iters", "optimiser steps for M3"),
        ("--ae-iters", "ae_iters", "autoencoder pretraining steps"),
    ):
        default = default_of(train_models, name)
        p.add_argument(flag, type=positive_int, default=default, help=text)


def _cmd_train_models(args) -> int:
    from ado_gym.training.accuracy import format_accuracy
    from ado_gym.training.train_models import out_dir_for, train_models

    out = out_dir_for(args.out, args.install)
    meta = train_models(
        args.data,
        out_dir=out,
        seed=args.seed,
        iters=args.iters,
        ae_iters=args.ae_iters,
        m3_iters=args.m3_iters,
        command=args.command_line,
    )
    print(format_accuracy(meta["heldout_error"]))
    print(f"weights written to {out} in {meta['train_seconds']} s")
    return 0


def _opts_eval_models(p):
    p.add_argument("--data", type=existing_file, default="data/dynamics.npz")
    p.add_argument("--weights", default=None, help="weights folder (default: the package's)")
    p.add_argument("--json", type=out_file(".json"), default=None, help="also write JSON here")


def _cmd_eval_models(args) -> int:
    from ado_gym.io import atomic_write_text
    from ado_gym.training.accuracy import format_accuracy, format_foresight
    from ado_gym.training.train_models import heldout_accuracy

    table = heldout_accuracy(args.data, args.weights)
    print(format_accuracy(table))
    print()
    print(format_foresight(table["stall_foresight"]))
    if args.json:
        atomic_write_text(args.json, json.dumps(table, indent=2) + "\n")
    return 0


def _env_options(p):
    """--preset, --perception (defaults and choices of ``EnvConfig``)."""
    from ado_gym.envs.config import PERCEPTION_MODES, EnvConfig
    from ado_gym.planning.config import PRESETS

    p.add_argument("--preset", choices=tuple(PRESETS), default=default_of(EnvConfig, "planner"))
    p.add_argument(
        "--perception", choices=PERCEPTION_MODES, default=default_of(EnvConfig, "perception")
    )


def _opts_drive(p):
    from ado_gym.dynamics.library import MODEL_NAMES
    from ado_gym.envs.config import EnvConfig
    from ado_gym.terrain.courses import COURSE_NAMES

    p.add_argument("--course", choices=COURSE_NAMES, default=default_of(EnvConfig, "course"))
    p.add_argument("--model", choices=MODEL_NAMES, default=MODEL_NAMES[0], help="fixed model")
    p.add_argument(
        "--selector", default=None, help="selector spec instead of --model, e.g. ado-proactive"
    )
    _env_options(p)
    p.add_argument("--seed", type=episode_seed, default=0, help="episode seed")
    p.add_argument(
        "--out",
        type=lambda t: t and out_file(".png", ".jpg", ".jpeg")(t),
        default="drive.png",
        help="top-down picture of the drive ('' = none)",
    )
    p.add_argument("-v", "--verbose", action="store_true", help="list the switch points")


def _cmd_drive(args) -> int:
    import numpy as np

    from ado_gym.eval.drive import drive_episode, escalations, switch_points
    from ado_gym.eval.plots import drive_picture
    from ado_gym.terrain.classes import CLASS_NAMES
    from ado_gym.terrain.render import save_rgb

    record, course = drive_episode(
        args.course,
        args.selector or args.model,
        seed=args.seed,
        planner=args.preset,
        perception=args.perception,
    )
    m = record.metrics
    share = np.bincount(record.actions, minlength=3) / max(1, len(record.actions))
    print(
        f"{args.course} with {record.selector} ({args.preset} planner, seed {args.seed}): "
        f"{m['outcome']}, traversal {m['traversal_s']:.1f} s, mean cross-track "
        f"{m['cross_track_m']:.3f} m, error e {m['error_mean']:.3f} "
        f"(var {m['error_var']:.4f}), inference {m['inference_ms']:.1f} ms/cycle, "
        f"model share M1/M2/M3 {share.round(2).tolist()}, {len(record.switches)} switches"
    )
    if args.verbose:
        for sw in switch_points(record, course):
            print(
                f"  switch to {sw['model']} at {sw['progress_m']:.1f} m on "
                f"{CLASS_NAMES[sw['terrain']]}, {sw['to_change_m']:+.2f} m before the nearest "
                "easy-to-hard terrain change"
            )
        for esc in escalations(record, course):
            lead = "no escalation" if esc["lead_m"] is None else f"{esc['lead_m']:+.2f} m"
            print(f"  terrain change at {esc['change_m']:.1f} m: first move up from M1 {lead}")
    if args.out:
        save_rgb(args.out, drive_picture(course, [record]))
        print(f"wrote {args.out}")
    return 0


def _opts_drive_table(p):
    from ado_gym.eval.drive import drive_table
    from ado_gym.terrain.courses import COURSE_NAMES

    p.add_argument(
        "--courses", nargs="+", choices=COURSE_NAMES, default=default_of(drive_table, "courses")
    )
    p.add_argument("--selectors", nargs="+", default=default_of(drive_table, "selectors"))
    p.add_argument("--seeds", type=positive_int, default=default_of(drive_table, "seeds"))
    p.add_argument(
        "--first-seed", type=non_negative_int, default=default_of(drive_table, "first_seed")
    )
    _env_options(p)
    p.add_argument("--workers", type=positive_int, default=default_of(drive_table, "workers"))
    _backend_options(p)
    p.add_argument("--json", type=out_file(".json"), default=None, help="also write JSON here")


def _cmd_drive_table(args) -> int:
    from ado_gym.eval.drive import drive_table, format_drive_table
    from ado_gym.io import atomic_write_text

    rows = drive_table(
        args.courses,
        args.selectors,
        args.seeds,
        args.preset,
        args.perception,
        workers=args.workers,
        first_seed=args.first_seed,
        backend=args.backend,
        address=args.address,
    )
    print(format_drive_table(rows))
    if args.json:
        atomic_write_text(args.json, json.dumps(rows, indent=2) + "\n")
    return 0


def _opts_train_perception(p):
    from ado_gym.training.train_perception import DEFAULT_OUT, train_perception

    _install_options(p, DEFAULT_OUT, "parameters", out_file(".npz"))
    p.add_argument("--seed", type=non_negative_int, default=default_of(train_perception, "seed"))
    p.add_argument(
        "--k",
        type=_number(int, 1, 32),
        default=default_of(train_perception, "k"),
        help="number of terrain clusters K, in [1, 32]",
    )
    p.add_argument(
        "--frames-per-drive",
        type=positive_int,
        default=default_of(train_perception, "frames_per_drive"),
        help="frames captured per drive",
    )
    p.add_argument(
        "--max-chroma-spread",
        type=positive_float,
        default=default_of(train_perception, "max_chroma_spread"),
        help="fit only on patches with less colour spread, Lab units",
    )


def _cmd_train_perception(args) -> int:
    from ado_gym.perception.classifier import DEFAULT_PARAMS_PATH
    from ado_gym.training.train_perception import DEFAULT_OUT, format_table, train_perception

    out = args.out or (DEFAULT_PARAMS_PATH if args.install else DEFAULT_OUT)
    meta = train_perception(
        out,
        seed=args.seed,
        k=args.k,
        frames_per_drive=args.frames_per_drive,
        max_chroma_spread=args.max_chroma_spread,
        command=args.command_line,
    )
    print(format_table(meta["cluster_vs_class"]))
    timing = meta["timing"]
    print(
        f"features + classify: {timing['features_plus_classify_ms_per_frame']:.2f} ms/frame; "
        f"{out} ({meta['params_bytes']} bytes) written in {meta['train_seconds']} s"
    )
    return 0


def _backend_options(p) -> None:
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


def _episode_options(p, func: Callable, out: str) -> None:
    """--env, --episodes, --out, --workers, --env-kwargs, --backend, --address of the
    batch commands."""
    import ado_gym

    p.add_argument("--env", choices=ado_gym.ENV_IDS, default=ado_gym.ENV_IDS[0])
    p.add_argument(
        "--episodes", type=positive_int, default=default_of(func, "episodes"), help="seeds each"
    )
    p.add_argument("--out", type=out_dir, default=out, help="output folder (reruns resume)")
    p.add_argument("--workers", type=positive_int, default=default_of(func, "workers"))
    p.add_argument(
        "--env-kwargs", type=env_kwargs, default={}, help="JSON of extra gym.make kwargs"
    )
    _backend_options(p)


def _opts_compare(p):
    from ado_gym.eval.compare import DEFAULT_SELECTORS, compare

    p.add_argument(
        "--selectors",
        nargs="+",
        default=list(DEFAULT_SELECTORS),
        help="selector specs",
    )
    _episode_options(p, compare, "runs/compare")
    p.add_argument("--first-seed", type=non_negative_int, default=default_of(compare, "first_seed"))


def _cmd_compare(args) -> int:
    from ado_gym.eval.compare import compare
    from ado_gym.eval.metrics import format_table

    rows = compare(
        args.env,
        args.selectors,
        args.episodes,
        args.out,
        workers=args.workers,
        env_kwargs=args.env_kwargs,
        first_seed=args.first_seed,
        backend=args.backend,
        address=args.address,
    )
    print(
        f"Table I analogue on {args.env}, {args.episodes} episode(s) per selector "
        "(mean ± 95 % CI)\n"
    )
    print(format_table(rows))
    stats = os.path.join(args.out, "stats.json")
    if os.path.exists(stats):
        from ado_gym.eval.stats import format_stats

        with open(stats) as fh:
            print("\n" + format_stats(json.load(fh)))
    print(
        f"\nwrote {args.out}/compare.md, compare.csv, compare.json, bars.png, scatter.png, "
        "trajectories.jpg, stats.md, stats.json, performance_profile.png"
    )
    return 0


def _opts_adapt(p):
    from ado_gym.eval.adapt import adapt

    p.add_argument("--selectors", nargs="+", default=list(default_of(adapt, "selectors")))
    p.add_argument(
        "--prior-selectors",
        nargs="+",
        default=list(default_of(adapt, "prior_selectors")),
        help="selectors run from the previous run's competence map",
    )
    _episode_options(p, adapt, "runs/adapt")


def _cmd_adapt(args) -> int:
    from ado_gym.eval.adapt import adapt, format_adapt

    rows = adapt(
        args.env,
        args.out,
        episodes=args.episodes,
        selectors=args.selectors,
        prior_selectors=args.prior_selectors,
        workers=args.workers,
        env_kwargs=args.env_kwargs,
        backend=args.backend,
        address=args.address,
    )
    print(format_adapt(rows))
    print(f"\nwrote {args.out}/adapt.md and adapt.json")
    return 0


def _opts_sweep(p):
    from ado_gym.eval.sweep import MODES, run_sweep

    p.add_argument("logs", nargs="+", help="log files or folders (searched recursively)")
    p.add_argument("--out", type=out_dir, default="runs/sweep", help="output folder")
    p.add_argument("--mode", choices=("both", *MODES), default=default_of(run_sweep, "mode"))
    p.add_argument(
        "--max-inference-ms",
        type=positive_float,
        default=None,
        help="pick the lowest error within this budget instead of the knee",
    )
    p.add_argument(
        "--workers",
        type=positive_int,
        default=default_of(run_sweep, "workers"),
        help="CPUs of a new Ray instance (--backend ray without --address); the local "
        "sweep is one vectorised process",
    )
    _backend_options(p)


def _cmd_sweep(args) -> int:
    from ado_gym.eval.report import describe_sweep
    from ado_gym.eval.sweep import run_sweep

    written, n_logs = run_sweep(
        args.logs,
        args.out,
        args.mode,
        args.max_inference_ms,
        backend=args.backend,
        address=args.address,
        workers=args.workers,
    )
    with open(written["json"]) as fh:
        print(describe_sweep(json.load(fh)))
    print(
        f"\nwrote {written['json']}, {written['csv']}, {written['png']} "
        f"({n_logs} logs); use it as ado-proactive:from={written['json']}"
    )
    return 0


def _opts_dataset(p):
    p.add_argument("logs", nargs="+", help="log files or folders (searched recursively)")
    p.add_argument(
        "--out", type=out_dir, default="runs/datasets", help="Minari datasets root to write into"
    )
    p.add_argument(
        "--id",
        required=True,
        help="dataset id, namespace/name-vN (e.g. ado-gym/proving_ground/mixed-v1)",
    )
    p.add_argument("--description", default=None, help="the dataset's description")


def _cmd_dataset(args) -> int:
    import ado_gym
    from ado_gym.eval.dataset import check_dataset_id, write_dataset

    check_dataset_id(args.id)
    dest = write_dataset(
        args.logs, args.out, args.id, description=args.description, command=args.command_line
    )
    print(
        f"wrote {dest}; read it with minari.load_dataset({args.id!r}) under "
        f"MINARI_DATASETS_PATH={args.out}, replay it with "
        f"gym.make({ado_gym.REPLAY_ENV_IDS[0]!r}, dataset={dest!r})"
    )
    return 0


def _opts_ope(p):
    import ado_gym

    p.add_argument("logs", nargs="+", help="online logs: files or folders (compare's --out)")
    p.add_argument(
        "--dataset", default=None, help="dataset id or folder (default: the replay env's)"
    )
    p.add_argument("--selectors", nargs="+", default=None, help="default: every logged one")
    p.add_argument(
        "--env",
        choices=ado_gym.REPLAY_ENV_IDS,
        default=ado_gym.REPLAY_ENV_IDS[0],
        help="replay env",
    )
    p.add_argument("--out", type=out_dir, default="runs/ope", help="output folder")


def _cmd_ope(args) -> int:
    from ado_gym.eval.ope import format_ope, ope

    result = ope(args.logs, args.dataset, args.out, args.selectors, args.env)
    print(format_ope(result))
    print(f"\nwrote {args.out}/ope.md and ope.json")
    return 0


def _opts_stats(p):
    from ado_gym.eval.stats import REPS, write_stats

    p.add_argument("run", help="a compare output folder (its logs/ are read) or a folder of logs")
    p.add_argument("--out", type=out_dir, default=None, help="where to write (default: RUN)")
    p.add_argument(
        "--reference",
        default=None,
        help="selector the probabilities of improvement compare with (default: "
        "ado-reactive if it ran, else the first selector)",
    )
    p.add_argument("--reps", type=positive_int, default=REPS, help="bootstrap resamples")
    p.add_argument("--seed", type=non_negative_int, default=default_of(write_stats, "seed"))


def _cmd_stats(args) -> int:
    from ado_gym.eval.stats import format_stats, metas_of_run, write_stats

    if not os.path.isdir(args.run):
        raise AdoGymError(f"{args.run} is not a folder; pass the --out of compare")
    metas, env_id = metas_of_run(args.run)
    out = args.out or args.run
    doc = write_stats(metas, out, env_id, args.reference, args.reps, args.seed)
    print(format_stats(doc))
    print(f"\nwrote {out}/stats.md, stats.json, performance_profile.png")
    return 0


def _opts_report(p):
    p.add_argument("out", help="folder holding the outputs (searched recursively)")


def _cmd_report(args) -> int:
    from ado_gym.eval.report import build_report

    if not os.path.isdir(args.out):
        raise AdoGymError(f"{args.out} is not a folder; pass the --out of compare/adapt/sweep")
    build_report(args.out)
    print(f"wrote {args.out}/report.md")
    return 0


def _opts_switch_points(p):
    p.add_argument("logs", nargs="+", help="episode logs or folders of them (compare's --out)")
    p.add_argument("--selector", default=None, help="only this selector's episodes")
    p.add_argument("--out", default="runs/switches", help="output folder")


def _cmd_switch_points(args) -> int:
    from ado_gym.eval.switches import format_switch_points, switch_points, write_switch_points

    result = switch_points(args.logs, args.selector)
    write_switch_points(result, args.out)
    print(format_switch_points(result))
    print(f"\nwrote {args.out}/switches.md, switches.json and switches.png")
    return 0


def _opts_fit_prior(p):
    p.add_argument("logs", nargs="+", help="episode logs or folders of them (compare's --out)")
    p.add_argument("--out", required=True, help="competence map to write (.npz)")
    p.add_argument(
        "--held-out",
        action="store_true",
        help="also accept logs of validation, test or named courses (tunes on reported courses)",
    )


def _cmd_fit_prior(args) -> int:
    from ado_gym.eval.prior import cluster_names, fit_prior, format_prior

    prior, summary = fit_prior(args.logs, held_out=args.held_out)
    prior.save(args.out)
    print(format_prior(prior, cluster_names(prior.k)))
    print(
        f"\nfrom {json.dumps(summary['episodes'])} episodes; wrote {args.out}; use it with "
        f"competence_prior={args.out!r}"
    )
    return 0


def _opts_train_selector(p):
    import ado_gym
    from ado_gym.training.train_selector import ALGOS, TrainConfig

    def d(name):
        return default_of(TrainConfig, name)

    p.add_argument("--algo", choices=ALGOS, default=d("algo"))
    p.add_argument(
        "--env",
        choices=ado_gym.ENV_IDS + ado_gym.REPLAY_ENV_IDS,
        default=d("env_id"),
        help="env to train on (a replay env: offline, on a dataset)",
    )
    p.add_argument("--timesteps", type=positive_int, default=d("timesteps"), help="decisions")
    p.add_argument("--n-envs", type=positive_int, default=d("n_envs"), help="parallel envs")
    p.add_argument("--seed", type=non_negative_int, default=d("seed"))
    p.add_argument("--out", type=out_dir, default=None, help="run folder (runs/ALGO_ENV_sSEED)")
    p.add_argument("--env-kwargs", type=json_object, default=d("env_kwargs"), help="gym.make JSON")
    p.add_argument(
        "--hyperparams", type=json_object, default=d("hyperparams"), help="SB3 overrides, JSON"
    )
    p.add_argument("--eval-freq", type=non_negative_int, default=d("eval_freq"), help="0: none")
    p.add_argument(
        "--eval-episodes", type=non_negative_int, default=d("eval_episodes"), help=">= 1 with evals"
    )
    p.add_argument(
        "--checkpoint-freq", type=non_negative_int, default=d("checkpoint_freq"), help="0: none"
    )
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.add_argument(
        "--eval-env-kwargs",
        type=json_object,
        default=d("eval_env_kwargs"),
        help="gym.make JSON of the evaluation (validation) env; default: --env-kwargs",
    )
    p.add_argument(
        "--seeds",
        type=positive_int,
        default=None,
        help="train this many seeds from --seed (OUT/seed_<k>/), ship the best on validation",
    )
    p.add_argument("--workers", type=positive_int, default=1, help="seeds at once (local)")
    _backend_options(p)


def _cmd_train_selector(args) -> int:
    from ado_gym.training.train_selector import TrainConfig, train_selector

    cfg = TrainConfig(
        algo=args.algo,
        env_id=args.env,
        timesteps=args.timesteps,
        n_envs=args.n_envs,
        seed=args.seed,
        env_kwargs=args.env_kwargs,
        hyperparams=args.hyperparams,
        eval_freq=args.eval_freq,
        eval_episodes=args.eval_episodes,
        checkpoint_freq=args.checkpoint_freq,
        progress_bar=not args.no_progress,
        eval_env_kwargs=args.eval_env_kwargs,
    )
    if args.seeds is not None:
        return _train_seeds(args, cfg)
    out = args.out or f"runs/{args.algo}_{args.env}_s{args.seed}"
    meta = train_selector(cfg, out, command=args.command_line)
    print(
        f"{meta['algo']} on {meta['env_id']}: {meta['timesteps']} steps in "
        f"{meta['train_seconds']} s ({meta['steps_per_second']} steps/s, {cfg.n_envs} envs)"
    )
    for e in meta["evaluations"][-3:]:
        print(f"  eval at {e['timesteps']}: return {e['mean_return']:.2f} +- {e['std_return']:.2f}")
    print(f"wrote {out}/model.zip (use it as --selectors {meta['algo']}:{out}/model.zip)")
    return 0


def _train_seeds(args, cfg) -> int:
    """train-selector --seeds: the runs, the shipped seed and the IQM learning curve."""
    from ado_gym.eval.curves import format_curves, plot_curves, summarize_curves
    from ado_gym.training.seeds import train_seeds

    out = args.out or f"runs/{args.algo}_{args.env}_seeds"
    doc = train_seeds(
        cfg,
        args.seeds,
        out,
        workers=args.workers,
        backend=args.backend,
        address=args.address,
        command=args.command_line,
    )
    curves = summarize_curves([out])
    plot_curves(curves, os.path.join(out, "learning_curves.png"))
    print(format_curves(curves))
    print(
        f"shipped seed {doc['selected_seed']} ({doc['rule']}); wrote {out}/seeds.json, "
        f"learning_curves.png and model.zip (use it as --selectors {cfg.algo}:{out}/model.zip)"
    )
    return 0


def _opts_learning_curve(p):
    p.add_argument(
        "run",
        nargs="+",
        help="run folder of `ado-gym train-selector`, or folders of `train-selector --seeds` "
        "(one IQM band each, on one figure)",
    )
    p.add_argument("--out", type=out_file(".png"), default=None, help="RUN/learning_curve.png")


def _cmd_learning_curve(args) -> int:
    from ado_gym.training.train_selector import monitor_episodes, plot_learning_curve

    if any(os.path.exists(os.path.join(r, "seeds.json")) for r in args.run):
        from ado_gym.eval.curves import format_curves, plot_curves, summarize_curves

        curves = summarize_curves(args.run)
        out = args.out or os.path.join(args.run[0], "learning_curves.png")
        plot_curves(curves, out)
        print(format_curves(curves))
        print(f"wrote {out}")
        return 0
    if len(args.run) > 1:
        raise AdoGymError("several runs are plotted together only as `train-selector --seeds` runs")
    args.run = args.run[0]
    if not monitor_episodes(args.run):
        raise AdoGymError(
            f"{args.run} has no monitor/*.monitor.csv; pass a run folder of "
            "`ado-gym train-selector`"
        )
    out = args.out or os.path.join(args.run, "learning_curve.png")
    plot_learning_curve(args.run, out)
    print(f"wrote {out}")
    return 0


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


def _model_options(p, func: Callable) -> None:
    """--models of the commands that build a library (specs: names or entry points)."""
    p.add_argument(
        "--models",
        nargs="+",
        default=list(default_of(func, "models")),
        help="model specs: M1, M2, M3 or package.module:ModelClass[:key=value,...]",
    )


def _opts_models(p):
    from ado_gym.dynamics.library import load_library

    _model_options(p, load_library)
    p.add_argument("--json", action="store_true", help="print JSON")


def _cmd_models(args) -> int:
    from ado_gym.dynamics.library import load_library, reads_terrain
    from ado_gym.orchestration.latency import LatencyModel

    library = load_library(models=args.models)  # every model built, checked and probed
    try:
        latency = LatencyModel.for_library("jetson", library).nominal_s
    except AdoGymError:
        latency = [getattr(m, "latency_ms", None) for m in library]
        latency = [None if ms is None else ms / 1000 for ms in latency]
    rows = [
        {
            "index": i,
            "name": m.name,
            "spec": spec,
            "latency_ms": None if s is None else round(1000 * s, 3),
            "reads_terrain": reads_terrain(m),
            "description": getattr(m, "description", ""),
        }
        for i, (spec, m, s) in enumerate(zip(args.models, library, latency, strict=True))
    ]
    if args.json:
        print(json.dumps(rows, indent=2))
        return 0
    for r in rows:
        ms = "no latency_ms" if r["latency_ms"] is None else f"{r['latency_ms']:g} ms"
        terrain = "reads the terrain classes" if r["reads_terrain"] else "heights only"
        print(f"{r['index']}  {r['name']:<8} {r['spec']}  ({ms} nominal, {terrain})")
        if r["description"]:
            print(f"   {r['description']}")
    print(f"{len(rows)} models: each passed the rollout protocol probe")
    return 0


def _opts_profile(p):
    from ado_gym.orchestration.profile import profile_models
    from ado_gym.planning.config import PRESETS

    p.add_argument("--out", type=out_file(".json"), default="latency_profile.json")
    p.add_argument("--preset", choices=tuple(PRESETS), default=default_of(profile_models, "preset"))
    p.add_argument(
        "--repeats",
        type=_number(int, 1, 10_000),
        default=default_of(profile_models, "repeats"),
        help="plans timed per model, in [1, 10000]",
    )
    _model_options(p, profile_models)
    p.add_argument(
        "--budgets",
        nargs="+",
        type=budget_pair,
        default=None,
        help="also time these MPPI budgets, KxH (e.g. 250x15 2000x30) or 'default' (the "
        "joint action's eight)",
    )


def _cmd_profile(args) -> int:
    from ado_gym.orchestration.profile import write_profile

    budgets = args.budgets
    if budgets is not None and "default" in budgets:
        from ado_gym.planning.config import DEFAULT_BUDGETS

        budgets = [*DEFAULT_BUDGETS, *(b for b in budgets if b != "default")]
    result = write_profile(
        args.out, preset=args.preset, repeats=args.repeats, models=args.models, budgets=budgets
    )
    print(json.dumps(result["median_ms"]))
    if "budget_ms" in result:
        print(json.dumps(result["budget_ms"]))
        print(f"fixed share of a plan's time (budget_scale): {result['fixed_share']}")
    print(f"wrote {args.out}; use it with latency='profile:{args.out}'")
    return 0


#: name -> one-line help, in the order ``ado-gym --help`` lists them.
COMMANDS = {
    "courses": "list the named courses",
    "render-course": "draw a course top-down to a PNG",
    "terrain-physics": "drive-test every terrain class and print how it behaves",
    "collect": "drive exploratorily and record a dynamics dataset",
    "train-models": "train M2 and M3 from a collected dataset",
    "eval-models": "held-out accuracy of M1, M2, M3 per terrain class",
    "models": "list a model library and check plug-ins (protocol probe, latency, terrain use)",
    "drive": "drive a course start to goal with a model or selector",
    "drive-table": "closed-loop results of selectors over seeds",
    "train-perception": "fit the camera terrain classifier (PCA + GMM) on simulated images",
    "compare": "the Table I analogue: every selector on one env",
    "adapt": "the Table II analogue: the hard stretch, with and without a competence prior",
    "sweep": "offline (alpha, beta, gamma) sweep of recorded logs: Pareto front, operating point",
    "dataset": "recorded logs -> a Minari dataset for offline RL and the replay env",
    "ope": "off-policy evaluation: each selector's replay return against its online return",
    "stats": "rliable statistics of a compare run: IQM, probability of improvement, profiles",
    "report": "gather compare / adapt / sweep outputs (and statistics) into report.md",
    "switch-points": "where a selector switched model, against the hazards' onsets",
    "fit-prior": "a competence prior from recorded training episodes (ADO's starting map)",
    "train-selector": "train a PPO or DQN selector (stable-baselines3)",
    "learning-curve": "plot a train-selector run's returns, or the IQM band of --seeds runs",
    "profile": "measure each model's planning time on this machine",
}


def build_parser(command: str | None = None) -> argparse.ArgumentParser:
    """The parser; with ``command``, only that subcommand gets its options (the others
    stay empty, so building is cheap); without, every subcommand gets them."""
    from ado_gym import __version__

    parser = _Parser(
        prog="ado-gym",
        description="Model selection for MPPI on a simulated off-road crawler (ADO benchmark).",
    )
    parser.add_argument("--version", action="version", version=f"ado-gym {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=_Parser)
    sub.required = True
    for name, text in COMMANDS.items():
        p = sub.add_parser(
            name,
            help=text,
            description=text,
            formatter_class=argparse.ArgumentDefaultsHelpFormatter,
        )
        attr = name.replace("-", "_")
        if command in (None, name):
            globals()[f"_opts_{attr}"](p)
            for action in p._actions:  # every option shows its default in --help
                if action.help is None:
                    action.help = action.dest.replace("_", " ")
        p.set_defaults(func=globals()[f"_cmd_{attr}"], check=lambda a: None)
        if command in (None, name) and name == "train-selector":
            p.set_defaults(check=_check_train_selector)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point; returns the process exit code (2 for bad input)."""
    argv = list(sys.argv[1:] if argv is None else argv)
    command = next((a for a in argv if a in COMMANDS), None)
    parser = build_parser(command) if command else build_parser("")
    args = parser.parse_args(argv)
    problem = args.check(args)
    if problem:
        parser.exit(2, f"ado-gym {args.command}: error: {problem}\n")
    args.command_line = "ado-gym " + " ".join(shlex.quote(a) for a in argv)
    try:
        if getattr(args, "backend", None) is not None:  # refused before any work or output
            from ado_gym.backends import check_backend

            check_backend(args.backend, args.address)
        return int(args.func(args) or 0)
    except Interrupted as exc:  # SIGINT/SIGTERM in a worker pool: the workers are gone
        print(f"ado-gym {args.command}: {exc}", file=sys.stderr)
        return exc.exit_code
    except KeyboardInterrupt:  # Ctrl-C anywhere else
        print(f"ado-gym {args.command}: interrupted", file=sys.stderr)
        return 130
    except (AdoGymError, ValueError, FileNotFoundError) as exc:
        message = " ".join(str(exc).split())  # one line
        print(f"ado-gym {args.command}: error: {message}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
