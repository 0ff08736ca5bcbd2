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
        print(
            json.dumps([make_course(n, seed=args.seed).summary() for n in COURSE_NAMES], indent=2)
        )
        return 0
    width = max(len(n) for n in COURSE_NAMES)
    for name in COURSE_NAMES:
        s = make_course(name, seed=args.seed).summary()
        print(f"{name:<{width}}  {COURSE_DESCRIPTIONS[name]}")
        classes = ", ".join(f"{k} {v:.0%}" for k, v in s["classes"].items() if v > 0)
        print(
            f"{'':<{width}}  path {s['path_length_m']:.1f} m, elevation range "
            f"{s['elevation_range_m']:.2f} m, {classes}"
        )
    return 0


def _cmd_render_course(args: argparse.Namespace) -> int:
    from ado_gym.terrain.courses import make_course
    from ado_gym.terrain.render import TopDownView, save_rgb

    course = make_course(args.name, seed=args.seed)
    save_rgb(args.out, TopDownView(course, px_per_m=args.px_per_m).course_image())
    print(f"wrote {args.out} ({course.name}, path {course.path_length():.1f} m)")
    return 0


def _cmd_terrain_physics(args: argparse.Namespace) -> int:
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


def _cmd_collect(args: argparse.Namespace) -> int:
    from ado_gym.training.collect import collect, plan_episodes

    episodes = plan_episodes(
        args.train_courses, args.heldout_courses, args.seconds, args.seed, args.named_repeats
    )
    summary = collect(args.out, episodes, workers=args.workers, command=args.command_line)
    print(json.dumps(summary, indent=2))
    return 0


def _cmd_train_models(args: argparse.Namespace) -> int:
    from ado_gym.dynamics.weights import WEIGHTS_DIR
    from ado_gym.training.accuracy import format_accuracy
    from ado_gym.training.train_models import train_models

    meta = train_models(
        args.data,
        out_dir=args.out or WEIGHTS_DIR,
        seed=args.seed,
        iters=args.iters,
        ae_iters=args.ae_iters,
        m3_iters=args.m3_iters,
        command=args.command_line,
    )
    print(format_accuracy(meta["heldout_error"]))
    print(f"weights written to {args.out or WEIGHTS_DIR} in {meta['train_seconds']} s")
    return 0


def _cmd_eval_models(args: argparse.Namespace) -> int:
    import numpy as np

    from ado_gym.config import DynamicsConfig, ResidualConfig
    from ado_gym.dynamics.library import load_library
    from ado_gym.training.accuracy import accuracy_table, format_accuracy
    from ado_gym.training.train_models import split_courses
    from ado_gym.training.windows import course_maps, make_windows

    rcfg = ResidualConfig()
    with np.load(args.data, allow_pickle=False) as npz:
        data = {k: npz[k] for k in npz.files}
    _, held = split_courses(data)
    windows = make_windows(data, rcfg.window, DynamicsConfig().dt, stride=5, courses=held)
    table = accuracy_table(load_library(args.weights), windows, course_maps(data), rcfg.lam)
    print(format_accuracy(table))
    if args.json:
        from ado_gym.io import atomic_write_text

        atomic_write_text(args.json, json.dumps(table, indent=2) + "\n")
    return 0


def _cmd_drive(args: argparse.Namespace) -> int:
    import numpy as np

    from ado_gym.eval.drive import drive_episode, escalations, switch_points
    from ado_gym.eval.pictures import drive_picture
    from ado_gym.terrain.render import save_rgb

    spec = args.selector or args.model
    record, course = drive_episode(
        args.course,
        spec,
        seed=args.seed,
        planner=args.preset,
        perception=args.perception,
        course_seed=None,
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
        from ado_gym.terrain.classes import CLASS_NAMES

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


def _cmd_drive_table(args: argparse.Namespace) -> int:
    from ado_gym.eval.drive import drive_table, format_drive_table

    rows = drive_table(
        args.courses,
        args.selectors,
        args.seeds,
        args.preset,
        args.perception,
        workers=args.workers,
        first_seed=args.first_seed,
    )
    print(format_drive_table(rows))
    if args.json:
        from ado_gym.io import atomic_write_text

        atomic_write_text(args.json, json.dumps(rows, indent=2) + "\n")
    return 0


def _json_object(text: str, what: str) -> dict:
    """Parse a JSON-object command-line value, with an error that shows the form."""
    try:
        value = json.loads(text)
    except json.JSONDecodeError as exc:
        raise ValueError(
            f"{what} must be a JSON object, e.g. '{{\"max_seconds\": 30}}' ({exc})"
        ) from exc
    if not isinstance(value, dict):
        raise ValueError(f"{what} must be a JSON object, got {text!r}")
    return value


def _cmd_compare(args: argparse.Namespace) -> int:
    from ado_gym.eval.compare import DEFAULT_SELECTORS, compare
    from ado_gym.eval.metrics import format_table

    rows = compare(
        args.env,
        args.selectors or DEFAULT_SELECTORS,
        args.episodes,
        args.out,
        workers=args.workers,
        env_kwargs=_json_object(args.env_kwargs, "--env-kwargs"),
        first_seed=args.first_seed,
    )
    print(
        f"Table I analogue on {args.env}, {args.episodes} episode(s) per selector "
        "(mean ± 95 % CI)\n"
    )
    print(format_table(rows))
    print(
        f"\nwrote {args.out}/compare.md, compare.csv, compare.json, bars.png, scatter.png, "
        "trajectories.jpg"
    )
    return 0


def _cmd_adapt(args: argparse.Namespace) -> int:
    from ado_gym.eval.adapt import adapt, format_adapt

    rows = adapt(
        args.env,
        args.out,
        episodes=args.episodes,
        selectors=args.selectors,
        prior_selectors=args.prior_selectors,
        workers=args.workers,
        env_kwargs=_json_object(args.env_kwargs, "--env-kwargs"),
    )
    print(format_adapt(rows))
    print(f"\nwrote {args.out}/adapt.md and adapt.json")
    return 0


def _cmd_sweep(args: argparse.Namespace) -> int:
    import glob
    import os

    import numpy as np

    from ado_gym.eval.batch import read_logs
    from ado_gym.eval.logs import with_replay_costs
    from ado_gym.eval.report import describe_sweep
    from ado_gym.eval.sweep import MODES, sweep, write_sweep

    paths = []
    for item in args.logs:
        if os.path.isdir(item):
            paths += sorted(glob.glob(os.path.join(item, "**", "*.npz"), recursive=True))
        elif os.path.exists(item):
            paths.append(item)
        else:
            raise ValueError(f"{item} is neither a log file nor a folder of logs")
    read = read_logs(paths)
    if not read:
        raise ValueError(
            f"no readable logs in {' '.join(args.logs)}; record some with `ado-gym compare`"
        )
    groups = sorted(
        {
            json.dumps([m["env_id"], m.get("env_kwargs", {}), m.get("options", {})], sort_keys=True)
            for _, m in read
        }
    )
    if len(groups) > 1:
        raise ValueError(
            "the logs come from different env settings (env id, kwargs, reset "
            f"options): {'; '.join(groups)}; sweep one setting at a time"
        )
    logs = [with_replay_costs(arrays, meta) for arrays, meta in read]
    if any(not np.any(a["model_latency_ms"]) for a in logs):
        raise ValueError(
            "these logs record no model latencies (latency=measured or zero); "
            "record with latency=jetson or profile:PATH to sweep them"
        )
    modes = MODES if args.mode == "both" else (args.mode,)
    results = [sweep(logs, m) for m in modes]
    written = write_sweep(results, args.out, max_inference_ms=args.max_inference_ms)
    with open(written["json"]) as fh:
        print(describe_sweep(json.load(fh)))
    print(
        f"\nwrote {written['json']}, {written['csv']}, {written['png']} "
        f"({len(logs)} logs); use it as ado-proactive:from={written['json']}"
    )
    return 0


def _cmd_report(args: argparse.Namespace) -> int:
    from ado_gym.eval.report import build_report

    build_report(args.out)
    print(f"wrote {args.out}/report.md")
    return 0


def _cmd_train_selector(args: argparse.Namespace) -> int:
    from ado_gym.training.train_selector import TrainConfig, train_selector

    cfg = TrainConfig(
        algo=args.algo,
        env_id=args.env,
        timesteps=args.timesteps,
        n_envs=args.n_envs,
        seed=args.seed,
        env_kwargs=_json_object(args.env_kwargs, "--env-kwargs"),
        hyperparams=_json_object(args.hyperparams, "--hyperparams"),
        eval_freq=args.eval_freq,
        eval_episodes=args.eval_episodes,
        checkpoint_freq=args.checkpoint_freq,
        progress_bar=not args.no_progress,
    )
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


def _cmd_learning_curve(args: argparse.Namespace) -> int:
    import os

    from ado_gym.training.train_selector import monitor_episodes, plot_learning_curve

    if not monitor_episodes(args.run):
        raise ValueError(
            f"{args.run} has no monitor/*.monitor.csv; pass a run directory of "
            "`ado-gym train-selector`"
        )
    out = args.out or os.path.join(args.run, "learning_curve.png")
    plot_learning_curve(args.run, out)
    print(f"wrote {out}")
    return 0


def _cmd_train_perception(args: argparse.Namespace) -> int:
    from ado_gym.training.train_perception import run_train

    return run_train(args)


def _cmd_profile(args: argparse.Namespace) -> int:
    from ado_gym.orchestration.profile import write_profile

    result = write_profile(args.out, preset=args.preset, repeats=args.repeats)
    print(json.dumps(result["median_ms"]))
    print(f"wrote {args.out}; use it with latency='profile:{args.out}'")
    return 0


def _episode_args(p: argparse.ArgumentParser, episodes: int, out: str) -> None:
    """Options shared by the commands that run episodes through ``eval.batch``."""
    p.add_argument("--episodes", type=int, default=episodes, help="seeds per selector")
    p.add_argument("--out", default=out, help="output folder (reruns resume)")
    p.add_argument("--workers", type=int, default=2, help="parallel processes")
    p.add_argument("--env-kwargs", default="{}", help="JSON of extra gym.make kwargs")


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

    p = sub.add_parser(
        "terrain-physics", help="drive-test every terrain class and print how it behaves"
    )
    p.add_argument("--seconds", type=float, default=3.0, help="duration of each test drive, s")
    p.set_defaults(func=_cmd_terrain_physics)

    p = sub.add_parser("collect", help="drive exploratorily and record a dynamics dataset")
    p.add_argument("--out", default="data/dynamics.npz", help="output .npz (resumable)")
    p.add_argument("--train-courses", type=int, default=48, help="procedural training courses")
    p.add_argument("--heldout-courses", type=int, default=8, help="procedural held-out courses")
    p.add_argument(
        "--named-repeats",
        type=int,
        default=3,
        help="episodes on each of flat, rocky (train) and testbed (held out)",
    )
    p.add_argument("--seconds", type=float, default=45.0, help="length of each episode, s")
    p.add_argument("--seed", type=int, default=0, help="seed of the exploration commands")
    p.add_argument("--workers", type=int, default=2, help="parallel simulator processes")
    p.set_defaults(func=_cmd_collect)

    p = sub.add_parser("train-models", help="train M2 and M3 from a collected dataset")
    p.add_argument("--data", default="data/dynamics.npz", help="dataset from `ado-gym collect`")
    p.add_argument("--out", default=None, help="weights folder (default: the package's)")
    p.add_argument("--seed", type=int, default=0, help="torch seed")
    p.add_argument("--iters", type=int, default=2500, help="optimiser steps for M2")
    p.add_argument("--m3-iters", type=int, default=4000, help="optimiser steps for M3")
    p.add_argument("--ae-iters", type=int, default=800, help="autoencoder pretraining steps")
    p.set_defaults(func=_cmd_train_models)

    p = sub.add_parser("eval-models", help="held-out accuracy of M1, M2, M3 per terrain class")
    p.add_argument("--data", default="data/dynamics.npz", help="dataset from `ado-gym collect`")
    p.add_argument("--weights", default=None, help="weights folder (default: the package's)")
    p.add_argument("--json", default=None, help="also write the table as JSON here")
    p.set_defaults(func=_cmd_eval_models)

    p = sub.add_parser("drive", help="drive a course start to goal with a model or selector")
    p.add_argument("--course", default="testbed", help="course name (see `ado-gym courses`)")
    p.add_argument("--model", default="M1", help="fixed model M1, M2 or M3")
    p.add_argument(
        "--selector",
        default=None,
        help="selector spec instead of --model, e.g. ado-proactive:gamma=0.3",
    )
    p.add_argument("--preset", default="paper", help="planner preset: paper or fast")
    p.add_argument("--perception", default="camera", help="camera or privileged")
    p.add_argument("--seed", type=int, default=0, help="episode seed")
    p.add_argument("--out", default="drive.png", help="top-down picture of the drive ('' = none)")
    p.add_argument("-v", "--verbose", action="store_true", help="list the switch points")
    p.set_defaults(func=_cmd_drive)

    p = sub.add_parser("drive-table", help="closed-loop results of selectors over seeds")
    p.add_argument("--courses", nargs="+", default=["flat", "testbed", "rocky"])
    p.add_argument("--selectors", nargs="+", default=["M1", "M2", "M3"])
    p.add_argument("--seeds", type=int, default=5, help="episode seeds per course and selector")
    p.add_argument("--first-seed", type=int, default=0, help="first episode seed")
    p.add_argument("--preset", default="paper", help="planner preset: paper or fast")
    p.add_argument("--perception", default="camera", help="camera or privileged")
    p.add_argument("--workers", type=int, default=2, help="parallel processes")
    p.add_argument("--json", default=None, help="also write the rows as JSON here")
    p.set_defaults(func=_cmd_drive_table)

    p = sub.add_parser(
        "train-perception", help="fit the camera terrain classifier (PCA + GMM) on simulated images"
    )
    p.add_argument(
        "--out", default=None, help="parameter file (default: the package's params/terrain_gmm.npz)"
    )
    p.add_argument("--seed", type=int, default=0, help="seed of the capture plan and the mixture")
    p.add_argument("--k", type=int, default=5, help="number of terrain clusters K")
    p.add_argument(
        "--frames-per-drive", type=int, default=12, help="frames captured per drive (28 drives)"
    )
    p.add_argument(
        "--max-chroma-spread",
        type=float,
        default=3.0,
        help="fit only on patches with less colour spread (Lab units)",
    )
    p.set_defaults(func=_cmd_train_perception)

    p = sub.add_parser("compare", help="the Table I analogue: every selector on one env")
    p.add_argument("--env", default="ADOOffroad-v0", help="env id (default: the testbed)")
    p.add_argument(
        "--selectors",
        nargs="+",
        default=None,
        help="selector specs (default: fixed-m1 fixed-m2 fixed-m3 ado-reactive ado-proactive)",
    )
    _episode_args(p, episodes=2, out="runs/compare")
    p.add_argument("--first-seed", type=int, default=0)
    p.set_defaults(func=_cmd_compare)

    p = sub.add_parser(
        "adapt", help="the Table II analogue: the hard stretch, with and without a competence prior"
    )
    p.add_argument("--env", default="ADOOffroad-v0", help="env id (default: the testbed)")
    p.add_argument(
        "--selectors",
        nargs="+",
        default=["ado-reactive", "ado-proactive"],
        help="selectors run without prior",
    )
    p.add_argument(
        "--prior-selectors",
        nargs="+",
        default=["ado-proactive"],
        help="selectors run from the previous run's competence map",
    )
    _episode_args(p, episodes=3, out="runs/adapt")
    p.set_defaults(func=_cmd_adapt)

    p = sub.add_parser(
        "sweep",
        help="offline (alpha, beta, gamma) sweep of recorded logs: "
        "Pareto front and operating point",
    )
    p.add_argument("logs", nargs="+", help="log files or folders (searched recursively)")
    p.add_argument("--out", default="runs/sweep", help="output folder")
    p.add_argument("--mode", default="both", choices=["both", "reactive", "proactive"])
    p.add_argument(
        "--max-inference-ms",
        type=float,
        default=None,
        help="pick the lowest error within this budget instead of the knee",
    )
    p.set_defaults(func=_cmd_sweep)

    p = sub.add_parser("report", help="gather compare / adapt / sweep outputs into report.md")
    p.add_argument("out", help="folder holding the outputs (searched recursively)")
    p.set_defaults(func=_cmd_report)

    p = sub.add_parser("train-selector", help="train a PPO or DQN selector (stable-baselines3)")
    p.add_argument("--algo", default="ppo", help="ppo or dqn")
    p.add_argument("--env", default="ADOOffroadFast-v0", help="env id to train on")
    p.add_argument("--timesteps", type=int, default=20_000, help="env steps (decisions)")
    p.add_argument("--n-envs", type=int, default=2, help="parallel training envs (processes)")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--out", default=None, help="run directory (default runs/ALGO_ENV_sSEED)")
    p.add_argument("--env-kwargs", default="{}", help="JSON of extra gym.make kwargs")
    p.add_argument("--hyperparams", default="{}", help="JSON overriding the SB3 defaults")
    p.add_argument("--eval-freq", type=int, default=2000, help="env steps between evaluations")
    p.add_argument("--eval-episodes", type=int, default=2, help="episodes per evaluation")
    p.add_argument(
        "--checkpoint-freq", type=int, default=5000, help="env steps between checkpoints"
    )
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.set_defaults(func=_cmd_train_selector)

    p = sub.add_parser("learning-curve", help="plot a train-selector run's episode returns")
    p.add_argument("run", help="run directory of `ado-gym train-selector`")
    p.add_argument("--out", default=None, help="PNG (default RUN/learning_curve.png)")
    p.set_defaults(func=_cmd_learning_curve)

    p = sub.add_parser("profile", help="measure each model's planning time on this machine")
    p.add_argument("--out", default="latency_profile.json", help="JSON for latency=profile:PATH")
    p.add_argument("--preset", default="paper", help="planner preset: paper or fast")
    p.add_argument("--repeats", type=int, default=20)
    p.set_defaults(func=_cmd_profile)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point; returns the process exit code (2 for bad input)."""
    import shlex

    parser = build_parser()
    argv = list(sys.argv[1:] if argv is None else argv)
    args = parser.parse_args(argv)
    args.command_line = "ado-gym " + " ".join(shlex.quote(a) for a in argv)
    try:
        return int(args.func(args) or 0)
    except (ValueError, FileNotFoundError) as exc:
        print(f"ado-gym {args.command}: error: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
