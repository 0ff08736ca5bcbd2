"""``ado-gym`` commands about the world: ``courses``, ``render-course``, ``terrain-physics``."""

from __future__ import annotations

import json

from ado_gym.cli.options import (
    default_of,
    json_options,
    non_negative_int,
    number,
    out_file,
    px_per_m,
    renamed,
)


def courses_options(p):
    p.add_argument(
        "--seed",
        type=non_negative_int,
        default=None,
        help="seed of the procedural courses; default: each course's own",
    )
    json_options(p, "the course summaries", file=False)


def courses(args) -> int:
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


def render_course_options(p):
    from ado_gym.terrain.courses import COURSE_NAMES
    from ado_gym.terrain.render import TopDownView

    p.add_argument("name", choices=COURSE_NAMES, help="course name (ado-gym courses)")
    picture = p.add_argument(
        "--picture",
        type=out_file(".png", ".jpg", ".jpeg"),
        default="course.png",
        help="picture file to write",
    )
    renamed(p, picture, "--out")
    p.add_argument(
        "--seed",
        type=non_negative_int,
        default=None,
        help="seed of a procedural course; default: the course's own",
    )
    p.add_argument(
        "--px-per-m",
        type=px_per_m,
        default=default_of(TopDownView, "px_per_m"),
        help="image scale, pixels per metre, in (0, 200]",
    )


def render_course(args) -> int:
    from ado_gym.terrain.courses import make_course
    from ado_gym.terrain.render import TopDownView, save_rgb

    course = make_course(args.name, seed=args.seed)
    save_rgb(args.picture, TopDownView(course, px_per_m=args.px_per_m).course_image())
    print(f"wrote {args.picture} ({course.name}, path {course.path_length():.1f} m)")
    return 0


def terrain_physics_options(p):
    from ado_gym.sim.calibration import terrain_table

    p.add_argument(
        "--seconds",
        type=number(float, 0.5, 600),
        default=default_of(terrain_table, "seconds"),
        help="duration of each test drive, s, in [0.5, 600]",
    )


def terrain_physics(args) -> int:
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
