"""``ado-gym`` commands on recorded logs: ``sweep``, ``dataset``, ``ope``, ``fit-prior``."""

from __future__ import annotations

import json

from ado_gym.cli.options import (
    backend_options,
    default_of,
    out_dir,
    out_file,
    positive_float,
    positive_int,
    renamed,
)


def sweep_options(p):
    from ado_gym.eval.sweep import MODES, run_sweep

    p.add_argument("logs", nargs="+", help="log files or folders (searched recursively)")
    p.add_argument(
        "--out",
        type=out_dir,
        default="runs/sweep",
        help="output folder (sweep.json, pareto_front.csv, pareto.png)",
    )
    p.add_argument(
        "--mode",
        choices=("both", *MODES),
        default=default_of(run_sweep, "mode"),
        help="which ADO score to sweep",
    )
    p.add_argument(
        "--max-inference-ms",
        type=positive_float,
        default=None,
        help="pick the lowest error within this budget; default: the knee of the front",
    )
    p.add_argument(
        "--workers",
        type=positive_int,
        default=default_of(run_sweep, "workers"),
        help="CPUs of a new Ray instance (--backend ray without --address); the local "
        "sweep is one vectorised process",
    )
    backend_options(p)


def sweep(args) -> int:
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


def dataset_options(p):
    p.add_argument("logs", nargs="+", help="log files or folders (searched recursively)")
    p.add_argument(
        "--out", type=out_dir, default="runs/datasets", help="Minari datasets root to write into"
    )
    p.add_argument(
        "--id",
        required=True,
        help="dataset id, namespace/name-vN (e.g. ado-gym/proving_ground/mixed-v1)",
    )
    p.add_argument(
        "--description", default=None, help="the dataset's description; default: generated"
    )


def dataset(args) -> int:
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


def ope_options(p):
    import ado_gym

    p.add_argument("logs", nargs="+", help="online logs: files or folders (compare's --out)")
    p.add_argument(
        "--dataset", default=None, help="dataset id or folder; default: the replay env's"
    )
    p.add_argument(
        "--selectors", nargs="+", default=None, help="selectors to score; default: every logged one"
    )
    p.add_argument(
        "--env",
        choices=ado_gym.REPLAY_ENV_IDS,
        default=ado_gym.REPLAY_ENV_IDS[0],
        help="replay env",
    )
    p.add_argument("--out", type=out_dir, default="runs/ope", help="output folder")


def ope(args) -> int:
    from ado_gym.eval.ope import format_ope, ope

    result = ope(args.logs, args.dataset, args.out, args.selectors, args.env)
    print(format_ope(result))
    print(f"\nwrote {args.out}/ope.md and ope.json")
    return 0


def fit_prior_options(p):
    p.add_argument("logs", nargs="+", help="episode logs or folders of them (compare's --out)")
    prior = p.add_argument(
        "--prior",
        type=out_file(".npz"),
        default=None,
        help="competence map file to write (required; use it as competence_prior=FILE.npz)",
    )
    renamed(p, prior, "--out")
    p.add_argument(
        "--held-out",
        action="store_true",
        help="also accept logs of validation, test or named courses (tunes on reported courses)",
    )


def check_fit_prior(args) -> str | None:
    """The missing --prior, or None. It is required under either spelling (--prior or the
    old --out), which argparse's ``required`` cannot express for two option strings."""
    return None if args.prior else "the following arguments are required: --prior"


def fit_prior(args) -> int:
    from ado_gym.eval.prior import cluster_names, fit_prior, format_prior

    prior, summary = fit_prior(args.logs, held_out=args.held_out)
    prior.save(args.prior)
    print(format_prior(prior, cluster_names(prior.k)))
    print(
        f"\nfrom {json.dumps(summary['episodes'])} episodes; wrote {args.prior}; use it with "
        f"competence_prior={args.prior!r}"
    )
    return 0
