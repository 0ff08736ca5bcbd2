"""The ``ado-gym`` command.

Subcommands import what they need inside their handlers, so ``ado-gym --help``
stays quick (no torch or pybullet import).
"""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Sequence


def _cmd_courses(args: argparse.Namespace) -> int:
    from ado_gym.terrain.courses import COURSE_DESCRIPTIONS, COURSE_NAMES, make_course

    if args.json:
        print(json.dumps([make_course(n, seed=args.seed).summary() for n in COURSE_NAMES],
                         indent=2))
        return 0
    width = max(len(n) for n in COURSE_NAMES)
    for name in COURSE_NAMES:
        s = make_course(name, seed=args.seed).summary()
        print(f"{name:<{width}}  {COURSE_DESCRIPTIONS[name]}")
        classes = ", ".join(f"{k} {v:.0%}" for k, v in s["classes"].items() if v > 0)
        print(f"{'':<{width}}  path {s['path_length_m']:.1f} m, elevation range "
              f"{s['elevation_range_m']:.2f} m, {classes}")
    return 0


def _cmd_render_course(args: argparse.Namespace) -> int:
    from ado_gym.terrain.courses import make_course
    from ado_gym.terrain.render import TopDownView, save_rgb

    course = make_course(args.name, seed=args.seed)
    save_rgb(args.out, TopDownView(course, px_per_m=args.px_per_m).course_image())
    print(f"wrote {args.out} ({course.name}, path {course.path_length():.1f} m)")
    return 0


def _cmd_terrain_physics(args: argparse.Namespace) -> int:
    from ado_gym.sim.calibration import format_table, terrain_table

    print(format_table(terrain_table(seconds=args.seconds)))
    return 0


def build_parser() -> argparse.ArgumentParser:
    from ado_gym import __version__

    parser = argparse.ArgumentParser(
        prog="ado-gym",
        description="Model selection for MPPI on a simulated off-road crawler (ADO benchmark).",
    )
    parser.add_argument("--version", action="version", version=f"ado-gym {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    sub.required = True

    p = sub.add_parser("courses", help="list the named courses")
    p.add_argument("--seed", type=int, default=None, help="seed for the procedural course")
    p.add_argument("--json", action="store_true", help="print JSON summaries")
    p.set_defaults(func=_cmd_courses)

    p = sub.add_parser("render-course", help="draw a course top-down to a PNG")
    p.add_argument("name", help="course name (see `ado-gym courses`)")
    p.add_argument("--out", default="course.png", help="output image (.png or .jpg)")
    p.add_argument("--seed", type=int, default=None, help="seed for the procedural course")
    p.add_argument("--px-per-m", type=float, default=60.0, help="image scale, pixels per metre")
    p.set_defaults(func=_cmd_render_course)

    p = sub.add_parser("terrain-physics",
                       help="drive-test every terrain class and print how it behaves")
    p.add_argument("--seconds", type=float, default=3.0, help="duration of each test drive, s")
    p.set_defaults(func=_cmd_terrain_physics)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point; returns the process exit code (2 for bad input)."""
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return int(args.func(args) or 0)
    except (ValueError, FileNotFoundError) as exc:
        print(f"ado-gym {args.command}: error: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
