"""``ado-gym`` commands that train learned selectors: ``train-selector``, ``learning-curve``."""

from __future__ import annotations

import os

from ado_gym.cli.options import (
    backend_options,
    check_env_kwargs,
    default_of,
    json_object,
    non_negative_int,
    out_dir,
    out_file,
    positive_int,
    renamed,
)
from ado_gym.errors import AdoGymError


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


def check_train_selector(args) -> str | None:
    """Why train-selector's options do not fit together, or None."""
    if args.eval_freq and args.eval_episodes < 1:
        return "--eval-episodes must be >= 1 when --eval-freq > 0 (--eval-freq 0: no evaluations)"
    if args.seeds is not None and not args.eval_freq:
        return "--seeds chooses the shipped seed by its evaluations: give --eval-freq > 0"
    problem = check_env_kwargs(args.env, args.env_kwargs)
    if problem is None and args.eval_env_kwargs is not None:
        problem = check_env_kwargs(args.env, args.eval_env_kwargs)
        problem = problem and problem.replace("--env-kwargs", "--eval-env-kwargs")
    return problem or _check_hyperparams(args.algo, args.hyperparams)


def train_selector_options(p):
    import ado_gym
    from ado_gym.training.train_selector import ALGOS, TrainConfig

    def d(name):
        return default_of(TrainConfig, name)

    p.add_argument("--algo", choices=ALGOS, default=d("algo"), help="stable-baselines3 algorithm")
    p.add_argument(
        "--env",
        choices=ado_gym.ENV_IDS + ado_gym.REPLAY_ENV_IDS,
        default=d("env_id"),
        help="env to train on (a replay env: offline, on a dataset). The default is the fast "
        "planner's id, not compare's ADOOffroad-v0: the paper planner runs at about real "
        "time, so the default 20000 decisions (2000 s of driving) take over half an hour "
        "there; evaluate with compare --env on the id you trained on",
    )
    p.add_argument(
        "--timesteps", type=positive_int, default=d("timesteps"), help="decisions to train for"
    )
    p.add_argument("--n-envs", type=positive_int, default=d("n_envs"), help="parallel envs")
    p.add_argument(
        "--seed", type=non_negative_int, default=d("seed"), help="seed of the (first) run"
    )
    p.add_argument(
        "--out",
        type=out_dir,
        default=None,
        help="run folder; default: runs/ALGO_ENV_sSEED (with --seeds runs/ALGO_ENV_seeds)",
    )
    p.add_argument(
        "--env-kwargs",
        type=json_object,
        default=d("env_kwargs"),
        help="JSON of extra gym.make kwargs of the training env",
    )
    p.add_argument(
        "--hyperparams",
        type=json_object,
        default=d("hyperparams"),
        help="JSON of stable-baselines3 hyperparameter overrides",
    )
    p.add_argument(
        "--eval-freq",
        type=non_negative_int,
        default=d("eval_freq"),
        help="evaluate every this many decisions (0: no evaluations)",
    )
    p.add_argument(
        "--eval-episodes",
        type=non_negative_int,
        default=d("eval_episodes"),
        help="episodes per evaluation (>= 1 with evaluations)",
    )
    p.add_argument(
        "--checkpoint-freq",
        type=non_negative_int,
        default=d("checkpoint_freq"),
        help="save a checkpoint every this many decisions (0: none)",
    )
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.add_argument(
        "--eval-env-kwargs",
        type=json_object,
        default=d("eval_env_kwargs"),
        help="JSON of gym.make kwargs of the evaluation (validation) env; default: --env-kwargs",
    )
    p.add_argument(
        "--seeds",
        type=positive_int,
        default=None,
        help="train this many training seeds from --seed (OUT/seed_<k>/) and ship the best on "
        "validation; default: one run",
    )
    p.add_argument(
        "--workers", type=positive_int, default=1, help="training seeds run at once (--seeds)"
    )
    backend_options(p)


def train_selector(args) -> int:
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


def learning_curve_options(p):
    p.add_argument(
        "run",
        nargs="+",
        help="run folder of `ado-gym train-selector`, or folders of `train-selector --seeds` "
        "(one IQM band each, on one figure)",
    )
    picture = p.add_argument(
        "--picture",
        type=out_file(".png"),
        default=None,
        help="picture file to write; default: RUN/learning_curve.png "
        "(--seeds runs: RUN/learning_curves.png)",
    )
    renamed(p, picture, "--out")


def learning_curve(args) -> int:
    from ado_gym.training.train_selector import monitor_episodes, plot_learning_curve

    if any(os.path.exists(os.path.join(r, "seeds.json")) for r in args.run):
        from ado_gym.eval.curves import format_curves, plot_curves, summarize_curves

        curves = summarize_curves(args.run)
        out = args.picture or os.path.join(args.run[0], "learning_curves.png")
        plot_curves(curves, out)
        print(format_curves(curves))
        print(f"wrote {out}")
        return 0
    if len(args.run) > 1:
        raise AdoGymError("several runs are plotted together only as `train-selector --seeds` runs")
    run = args.run[0]
    if not monitor_episodes(run):
        raise AdoGymError(
            f"{run} has no monitor/*.monitor.csv; pass a run folder of `ado-gym train-selector`"
        )
    out = args.picture or os.path.join(run, "learning_curve.png")
    plot_learning_curve(run, out)
    print(f"wrote {out}")
    return 0
