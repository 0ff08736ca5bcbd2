"""``ado-gym leaderboard``: every selector through the protocol (``eval.leaderboard``)."""

from __future__ import annotations

import os

from ado_gym.cli.options import backend_options, default_of, out_dir, positive_int


def leaderboard_options(p):
    from ado_gym.eval.leaderboard import PROTOCOLS, leaderboard

    p.add_argument(
        "--protocol",
        choices=tuple(PROTOCOLS),
        default=default_of(leaderboard, "protocol"),
        help="the courses of each phase: standard (the published board) or smoke (minutes)",
    )
    p.add_argument(
        "--selectors",
        nargs="+",
        default=None,
        help="rows to run: board labels (fixed-m3, supervised, ...) or any selector spec, "
        "plug-ins included; the reference row always runs; default: every board row",
    )
    p.add_argument(
        "--out",
        type=out_dir,
        default=default_of(leaderboard, "out"),
        help="output folder (a rerun resumes every phase)",
    )
    p.add_argument(
        "--workers",
        type=positive_int,
        default=default_of(leaderboard, "workers"),
        help="episodes run at once (local processes, or Ray CPUs)",
    )
    p.add_argument(
        "--curves",
        nargs="?",
        const="all",
        default=None,
        choices=("all", "last"),
        help="also the learning curves of every learned selector: validation success "
        "against recorded episodes, online episodes or replay steps (OUT/curves/); "
        "'--curves last' drives each learner's largest budget only",
    )
    p.add_argument(
        "--report",
        action="store_true",
        help="run nothing: write the table of the test courses every row has driven so "
        "far to OUT/partial/ (it may read a board that is still running)",
    )
    backend_options(p)


def leaderboard(args) -> int:
    from ado_gym.eval.leaderboard import leaderboard
    from ado_gym.eval.leaderboard.table import format_board

    if args.report:
        from ado_gym.eval.leaderboard.report import report

        doc = report(args.protocol, args.selectors, args.out)
        n, planned = len(doc["courses"]["test"]), doc["planned_test_courses"]
        print(f"Selector leaderboard so far ({doc['protocol']}, {n} of {planned} test courses)\n")
        print(format_board(doc))
        print(f"\nwritten to {os.path.join(args.out, 'partial', 'leaderboard.md')}")
        return 0
    doc = leaderboard(
        args.protocol,
        args.selectors,
        args.out,
        workers=args.workers,
        backend=args.backend,
        address=args.address,
        curves=args.curves,
    )
    print(f"Selector leaderboard ({doc['protocol']}, {len(doc['courses']['test'])} test courses)\n")
    print(format_board(doc))
    print(f"\nwritten to {os.path.join(args.out, 'leaderboard.md')} (and .csv, .json, .png)")
    return 0
