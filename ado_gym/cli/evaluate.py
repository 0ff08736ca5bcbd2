"""``ado-gym`` commands that drive and evaluate selectors online: ``drive``,
``drive-table``, ``compare``, ``adapt``, ``stats``, ``report``, ``switch-points``."""

from __future__ import annotations

import json
import os

from ado_gym.cli.options import (
    default_of,
    env_options,
    episode_options,
    episode_seed,
    json_options,
    non_negative_int,
    out_dir,
    out_file,
    positive_int,
    renamed,
    shortcut_kwargs,
    write_json,
)
from ado_gym.errors import AdoGymError


def _course_option(p, many: bool) -> None:
    from ado_gym.terrain.courses import COURSE_NAMES

    if many:
        from ado_gym.eval.drive import drive_table

        p.add_argument(
            "--courses",
            nargs="+",
            choices=COURSE_NAMES,
            default=list(default_of(drive_table, "courses")),
            help="courses to drive, each set as the env kwarg course (over --env-kwargs)",
        )
    else:
        from ado_gym.envs.config import EnvConfig

        p.add_argument(
            "--course",
            choices=COURSE_NAMES,
            default=None,
            help="course to drive (sets the env kwarg course); default: the course of "
            f"--env-kwargs, else of --env, else {default_of(EnvConfig, 'course')}",
        )


def _picture(text: str) -> str:
    """An argparse type: a picture file to write, or '' for none."""
    return text and out_file(".png", ".jpg", ".jpeg")(text)


_picture.__name__ = "file"


def drive_options(p):
    from ado_gym.dynamics.library import MODEL_NAMES

    env_options(p, by_course=True)
    _course_option(p, many=False)
    p.add_argument("--model", choices=MODEL_NAMES, default=MODEL_NAMES[0], help="fixed model")
    p.add_argument(
        "--selector", default=None, help="selector spec instead of --model, e.g. ado-proactive"
    )
    p.add_argument("--seed", type=episode_seed, default=0, help="episode seed")
    picture = p.add_argument(
        "--picture",
        type=_picture,
        default="drive.png",
        metavar="FILE.png",
        help="top-down picture of the drive to write ('' = none)",
    )
    renamed(p, picture, "--out")
    p.add_argument("-v", "--verbose", action="store_true", help="list the switch points")


def drive(args) -> int:
    import numpy as np

    from ado_gym.eval.drive import drive_episode, env_id_for, escalations, switch_points
    from ado_gym.eval.plots import drive_picture
    from ado_gym.terrain.classes import CLASS_NAMES
    from ado_gym.terrain.render import save_rgb

    kwargs = shortcut_kwargs(args, course=_course_to_drive(args))
    env_id = env_id_for(kwargs["course"], args.env)
    record, course = drive_episode(
        kwargs.pop("course"), args.selector or args.model, seed=args.seed, env_id=env_id, **kwargs
    )
    m = record.metrics
    share = np.bincount(record.actions, minlength=3) / max(1, len(record.actions))
    planner = kwargs.get("planner", _env_default(env_id, "planner"))
    print(
        f"{course.name} with {record.selector} ({planner} planner, seed {args.seed}): "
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
    if args.picture:
        save_rgb(args.picture, drive_picture(course, [record]))
        print(f"wrote {args.picture}")
    return 0


def _course_to_drive(args) -> str:
    """--course, else the course of --env-kwargs, else of --env, else EnvConfig's (testbed:
    ``drive`` without options drives the testbed, whatever the default id's course)."""
    from ado_gym.envs.config import EnvConfig

    if args.course is not None:
        return args.course
    if "course" in args.env_kwargs:
        return args.env_kwargs["course"]
    return _env_default(args.env, "course") if args.env else default_of(EnvConfig, "course")


def _env_default(env_id: str, name: str):
    """The value of EnvConfig field ``name`` that ``gym.make(env_id)`` gives."""
    import ado_gym
    from ado_gym.envs.config import EnvConfig

    return ado_gym.ENV_SPECS[env_id].get(name, default_of(EnvConfig, name))


def drive_table_options(p):
    from ado_gym.eval.drive import drive_table

    p.add_argument(
        "--selectors",
        nargs="+",
        default=list(default_of(drive_table, "selectors")),
        help="models (M1, M2, M3) or selector specs",
    )
    _course_option(p, many=True)
    episode_options(
        p, drive_table, None, first_seed=True, by_course=True, old_episodes=("--seeds",)
    )
    json_options(p, "the per-episode rows")


def drive_table(args) -> int:
    from ado_gym.eval.drive import drive_table, format_drive_table

    rows = drive_table(
        args.courses,
        args.selectors,
        args.episodes,
        args.planner,
        args.perception,
        workers=args.workers,
        first_seed=args.first_seed,
        backend=args.backend,
        address=args.address,
        env_id=args.env,
        env_kwargs=args.env_kwargs,
    )
    print(json.dumps(rows, indent=2) if args.json else format_drive_table(rows))
    write_json(args.json_file, rows)
    return 0


def compare_options(p):
    from ado_gym.eval.compare import DEFAULT_SELECTORS, compare

    p.add_argument(
        "--selectors",
        nargs="+",
        default=list(DEFAULT_SELECTORS),
        help="selector specs (names, name:key=value, or package.module:Class)",
    )
    episode_options(p, compare, "runs/compare", first_seed=True)


def compare(args) -> int:
    from ado_gym.eval.compare import compare
    from ado_gym.eval.metrics import format_table

    rows = compare(
        args.env,
        args.selectors,
        args.episodes,
        args.out,
        workers=args.workers,
        env_kwargs=shortcut_kwargs(args),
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
        "trajectories.jpg, stats.md, stats.json, performance_profile.png and logs/"
    )
    return 0


def adapt_options(p):
    from ado_gym.eval.adapt import adapt

    p.add_argument(
        "--selectors",
        nargs="+",
        default=list(default_of(adapt, "selectors")),
        help="selectors run from the env's competence prior",
    )
    p.add_argument(
        "--prior-selectors",
        nargs="+",
        default=list(default_of(adapt, "prior_selectors")),
        help="selectors run from the previous run's competence map",
    )
    episode_options(p, adapt, "runs/adapt")


def adapt(args) -> int:
    from ado_gym.eval.adapt import adapt, format_adapt

    rows = adapt(
        args.env,
        args.out,
        episodes=args.episodes,
        selectors=args.selectors,
        prior_selectors=args.prior_selectors,
        workers=args.workers,
        env_kwargs=shortcut_kwargs(args),
        backend=args.backend,
        address=args.address,
    )
    print(format_adapt(rows))
    print(f"\nwrote {args.out}/adapt.md and adapt.json")
    return 0


def stats_options(p):
    from ado_gym.eval.stats import REPS, write_stats

    p.add_argument("run", help="a compare output folder (its logs/ are read) or a folder of logs")
    p.add_argument("--out", type=out_dir, default=None, help="output folder; default: RUN itself")
    p.add_argument(
        "--reference",
        default=None,
        help="selector the probabilities of improvement compare with; default: "
        "ado-reactive if it ran, else the first selector",
    )
    p.add_argument("--reps", type=positive_int, default=REPS, help="bootstrap resamples")
    p.add_argument(
        "--seed",
        type=non_negative_int,
        default=default_of(write_stats, "seed"),
        help="seed of the bootstrap",
    )


def stats(args) -> int:
    from ado_gym.eval.logs import require_metrics
    from ado_gym.eval.stats import format_stats, metas_of_run, write_stats

    if not os.path.isdir(args.run):
        raise AdoGymError(f"{args.run} is not a folder; pass the --out of compare")
    metas, env_id = metas_of_run(args.run)
    require_metrics((m for group in metas.values() for m in group), args.run)
    out = args.out or args.run
    doc = write_stats(metas, out, env_id, args.reference, args.reps, args.seed)
    print(format_stats(doc))
    print(f"\nwrote {out}/stats.md, stats.json, performance_profile.png")
    return 0


def report_options(p):
    p.add_argument(
        "out",
        metavar="DIR",
        help="folder holding the outputs (searched recursively); report.md goes here",
    )


def report(args) -> int:
    from ado_gym.eval.report import build_report

    if not os.path.isdir(args.out):
        raise AdoGymError(f"{args.out} is not a folder; pass the --out of compare/adapt/sweep")
    build_report(args.out)
    print(f"wrote {args.out}/report.md")
    return 0


def switch_points_options(p):
    p.add_argument("logs", nargs="+", help="episode logs or folders of them (compare's --out)")
    p.add_argument(
        "--selector", default=None, help="only this selector's episodes; default: every one"
    )
    p.add_argument("--out", type=out_dir, default="runs/switches", help="output folder")


def switch_points(args) -> int:
    from ado_gym.eval.switches import format_switch_points, switch_points, write_switch_points

    result = switch_points(args.logs, args.selector)
    write_switch_points(result, args.out)
    print(format_switch_points(result))
    print(f"\nwrote {args.out}/switches.md, switches.json and switches.png")
    return 0
