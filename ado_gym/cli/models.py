"""``ado-gym`` commands about the models and perception: ``collect``, ``train-models``,
``eval-models``, ``models``, ``profile``, ``train-perception``."""

from __future__ import annotations

import json

from ado_gym.cli.options import (
    budget_pair,
    default_of,
    existing_file,
    install_options,
    json_options,
    model_options,
    non_negative_int,
    number,
    out_dir,
    out_file,
    positive_float,
    positive_int,
    renamed,
    write_json,
)
from ado_gym.errors import AdoGymError


def collect_options(p):
    from ado_gym.training.collect import collect, plan_episodes

    data = p.add_argument(
        "--data",
        type=out_file(".npz"),
        default="data/dynamics.npz",
        help="dataset file to write (a rerun resumes from its shards, FILE.parts/); "
        "train-models and eval-models read it with --data",
    )
    renamed(p, data, "--out")
    for flag, name, kind, text in (
        ("--train-courses", "train_procedural", non_negative_int, "hazards courses, train split"),
        ("--heldout-courses", "heldout_procedural", non_negative_int, "held-out hazards courses"),
        ("--named-repeats", "named_repeats", non_negative_int, "episodes on the proving ground"),
        ("--seconds", "seconds", positive_float, "length of each episode, s"),
        ("--seed", "seed", non_negative_int, "seed of the exploration commands"),
    ):
        default = default_of(plan_episodes, name)
        p.add_argument(flag, type=kind, default=default, help=text)
    p.add_argument(
        "--workers",
        type=positive_int,
        default=default_of(collect, "workers"),
        help="episodes driven at once (processes)",
    )


def collect(args) -> int:
    from ado_gym.training.collect import collect, plan_episodes

    episodes = plan_episodes(
        args.train_courses, args.heldout_courses, args.seconds, args.seed, args.named_repeats
    )
    summary = collect(args.data, episodes, workers=args.workers, command=args.command_line)
    print(json.dumps(summary, indent=2))
    return 0


def train_models_options(p):
    from ado_gym.training.train_models import DEFAULT_OUT, train_models

    p.add_argument(
        "--data",
        type=existing_file,
        default="data/dynamics.npz",
        help="dataset of ado-gym collect",
    )
    install_options(p, "--out", DEFAULT_OUT, "weights", out_dir)
    p.add_argument(
        "--seed",
        type=non_negative_int,
        default=default_of(train_models, "seed"),
        help="seed of initialisation and batches",
    )
    for flag, name, text in (
        ("--iters", "iters", "optimiser steps for M2"),
        ("--m3-iters", "m3_iters", "optimiser steps for M3"),
        ("--ae-iters", "ae_iters", "autoencoder pretraining steps"),
    ):
        default = default_of(train_models, name)
        p.add_argument(flag, type=positive_int, default=default, help=text)


def train_models(args) -> int:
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


def eval_models_options(p):
    p.add_argument(
        "--data",
        type=existing_file,
        default="data/dynamics.npz",
        help="dataset of ado-gym collect (its held-out courses are read)",
    )
    p.add_argument(
        "--weights",
        default=None,
        help="weights folder of train-models --out; default: the package's shipped weights",
    )
    json_options(p, "the accuracy table", old_file=("--out",))


def eval_models(args) -> int:
    from ado_gym.training.accuracy import format_accuracy, format_foresight
    from ado_gym.training.train_models import heldout_accuracy

    table = heldout_accuracy(args.data, args.weights)
    if args.json:
        print(json.dumps(table, indent=2))
    else:
        print(format_accuracy(table))
        print()
        print(format_foresight(table["stall_foresight"]))
    write_json(args.json_file, table)
    return 0


def train_perception_options(p):
    from ado_gym.training.train_perception import DEFAULT_OUT, train_perception

    install_options(p, "--params", DEFAULT_OUT, "parameters", out_file(".npz"))
    p.add_argument(
        "--seed",
        type=non_negative_int,
        default=default_of(train_perception, "seed"),
        help="seed of the drives and the fit",
    )
    p.add_argument(
        "--k",
        type=number(int, 1, 32),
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


def train_perception(args) -> int:
    from ado_gym.perception.classifier import DEFAULT_PARAMS_PATH
    from ado_gym.training.perception_quality import format_table
    from ado_gym.training.train_perception import DEFAULT_OUT, train_perception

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


def models_options(p):
    from ado_gym.dynamics.library import load_library

    model_options(p, load_library)
    json_options(p, "the library", file=False)


def models(args) -> int:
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


def profile_options(p):
    from ado_gym.orchestration.profile import profile_models
    from ado_gym.planning.config import PRESETS

    json_file = p.add_argument(
        "--json-file",
        type=out_file(".json"),
        default="latency_profile.json",
        help="profile file to write (use it with the env kwarg latency='profile:FILE.json')",
    )
    renamed(p, json_file, "--out")
    planner = p.add_argument(
        "--planner",
        choices=tuple(PRESETS),
        default=default_of(profile_models, "preset"),
        help="MPPI preset to time (as the env kwarg planner)",
    )
    renamed(p, planner, "--preset")
    p.add_argument(
        "--repeats",
        type=number(int, 1, 10_000),
        default=default_of(profile_models, "repeats"),
        help="plans timed per model, in [1, 10000]",
    )
    model_options(p, profile_models)
    p.add_argument(
        "--budgets",
        nargs="+",
        type=budget_pair,
        default=None,
        help="also time these MPPI budgets, KxH (e.g. 250x15 2000x30) or 'default' (the "
        "joint action's eight); default: the preset's budget only",
    )


def profile(args) -> int:
    from ado_gym.orchestration.profile import write_profile

    budgets = args.budgets
    if budgets is not None and "default" in budgets:
        from ado_gym.planning.config import DEFAULT_BUDGETS

        budgets = [*DEFAULT_BUDGETS, *(b for b in budgets if b != "default")]
    result = write_profile(
        args.json_file,
        preset=args.planner,
        repeats=args.repeats,
        models=args.models,
        budgets=budgets,
    )
    print(json.dumps(result["median_ms"]))
    if "budget_ms" in result:
        print(json.dumps(result["budget_ms"]))
        print(f"fixed share of a plan's time (budget_scale): {result['fixed_share']}")
    print(f"wrote {args.json_file}; use it with latency='profile:{args.json_file}'")
    return 0
