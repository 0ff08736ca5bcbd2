"""The ``ado-gym`` command.

``COMMANDS`` is the explicit command table: name -> ``Command`` (one-line help, the
function that declares its options, the handler, an optional check of options that
belong together). The functions live in one module per command group (``world``,
``models``, ``evaluate``, ``offline``, ``selectors``; shared types and option groups in
``options``), referenced here by name, so a renamed handler fails at import.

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
import shlex
import sys
from collections.abc import Callable, Sequence
from dataclasses import dataclass

from ado_gym.cli import evaluate, leaderboard, models, offline, selectors, world
from ado_gym.cli.options import HelpFormatter, Parser
from ado_gym.errors import AdoGymError
from ado_gym.workers import Interrupted


@dataclass(frozen=True)
class Command:
    """One subcommand: ``help`` (one line), ``options(parser)`` declares its options,
    ``run(args)`` returns the exit code, ``check(args)`` says why options that belong
    together do not fit (or None)."""

    help: str
    options: Callable[[argparse.ArgumentParser], None]
    run: Callable[[argparse.Namespace], int]
    check: Callable[[argparse.Namespace], str | None] | None = None


#: name -> Command, in the order ``ado-gym --help`` lists them, grouped as the modules.
COMMANDS = {
    # the world (cli/world.py)
    "courses": Command("list the named courses", world.courses_options, world.courses),
    "render-course": Command(
        "draw a course top-down to a PNG", world.render_course_options, world.render_course
    ),
    "terrain-physics": Command(
        "drive-test every terrain class and print how it behaves",
        world.terrain_physics_options,
        world.terrain_physics,
    ),
    # the models and perception (cli/models.py)
    "collect": Command(
        "drive exploratorily and record a dynamics dataset", models.collect_options, models.collect
    ),
    "train-models": Command(
        "train M2 and M3 from a collected dataset",
        models.train_models_options,
        models.train_models,
    ),
    "eval-models": Command(
        "held-out accuracy of M1, M2, M3 per terrain class",
        models.eval_models_options,
        models.eval_models,
    ),
    "models": Command(
        "list a model library and check plug-ins (protocol probe, latency, terrain use)",
        models.models_options,
        models.models,
    ),
    "profile": Command(
        "measure each model's planning time on this machine",
        models.profile_options,
        models.profile,
    ),
    "train-perception": Command(
        "fit the camera terrain classifier (PCA + GMM) on simulated images",
        models.train_perception_options,
        models.train_perception,
    ),
    # driving and evaluating online (cli/evaluate.py)
    "drive": Command(
        "drive a course start to goal with a model or selector",
        evaluate.drive_options,
        evaluate.drive,
    ),
    "drive-table": Command(
        "closed-loop results of selectors over courses and seeds (no logs)",
        evaluate.drive_table_options,
        evaluate.drive_table,
    ),
    "compare": Command(
        "the Table I analogue: every selector on one env",
        evaluate.compare_options,
        evaluate.compare,
    ),
    "adapt": Command(
        "the Table II analogue: the hard stretch, with and without a competence prior",
        evaluate.adapt_options,
        evaluate.adapt,
    ),
    "stats": Command(
        "rliable statistics of a compare run: IQM, probability of improvement, profiles",
        evaluate.stats_options,
        evaluate.stats,
    ),
    "report": Command(
        "gather compare / adapt / sweep outputs (and statistics) into report.md",
        evaluate.report_options,
        evaluate.report,
    ),
    "switch-points": Command(
        "where a selector switched model, against the hazards' onsets",
        evaluate.switch_points_options,
        evaluate.switch_points,
    ),
    # the selector leaderboard (cli/leaderboard.py)
    "leaderboard": Command(
        "every selector trained on the training split, ranked on 40 held-out test courses",
        leaderboard.leaderboard_options,
        leaderboard.leaderboard,
    ),
    # recorded logs (cli/offline.py)
    "sweep": Command(
        "offline (alpha, beta, gamma) sweep of recorded logs: Pareto front, operating point",
        offline.sweep_options,
        offline.sweep,
    ),
    "dataset": Command(
        "recorded logs -> a Minari dataset for offline RL and the replay env",
        offline.dataset_options,
        offline.dataset,
    ),
    "ope": Command(
        "off-policy evaluation: each selector's replay return against its online return",
        offline.ope_options,
        offline.ope,
    ),
    "fit-prior": Command(
        "a competence prior from recorded training episodes (ADO's starting map)",
        offline.fit_prior_options,
        offline.fit_prior,
        offline.check_fit_prior,
    ),
    # learned selectors (cli/selectors.py)
    "train-selector": Command(
        "train a PPO or DQN selector (stable-baselines3)",
        selectors.train_selector_options,
        selectors.train_selector,
        selectors.check_train_selector,
    ),
    "learning-curve": Command(
        "plot a train-selector run's returns, or the IQM band of --seeds runs",
        selectors.learning_curve_options,
        selectors.learning_curve,
    ),
}


def _no_check(args) -> None:
    return None


def build_parser(command: str | None = None) -> argparse.ArgumentParser:
    """The parser; with ``command``, only that subcommand gets its options (the others
    stay empty, so building is cheap); without, every subcommand gets them."""
    from ado_gym import __version__

    parser = Parser(
        prog="ado-gym",
        description="Model selection for MPPI on a simulated off-road crawler (ADO benchmark).",
    )
    parser.add_argument("--version", action="version", version=f"ado-gym {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=Parser)
    sub.required = True
    for name, cmd in COMMANDS.items():
        p = sub.add_parser(name, help=cmd.help, description=cmd.help, formatter_class=HelpFormatter)
        if command in (None, name):
            cmd.options(p)
            for action in p._actions:  # FILE.png, DIR, JSON: what an output option takes
                if action.metavar is None and hasattr(action.type, "metavar"):
                    action.metavar = action.type.metavar
        p.set_defaults(func=cmd.run, check=cmd.check or _no_check)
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
