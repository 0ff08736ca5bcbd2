"""Learning curves of the board's learners: validation success against training budget.

Each learner's budget has its own unit (``UNITS``):

- ``recorded episodes``: ADO's prior and the supervised selector are fitted to the first
  n recorded training episodes (course-major: M1, M2, M3 on the first training course,
  then the next course), for each n of ``Protocol.curve_sizes`` up to the number
  recorded, and drive with the prior of those n episodes in their observation. The
  supervised selector needs episodes of every model, so it skips the sizes that do not
  hold one of each.
- ``online episodes``: each carried bandit with its state after its first n online
  training episodes, n in ``Protocol.carried_curve_sizes`` (``carried.carried_prefix``:
  the training's files, or a re-training of the prefix).
- ``replay steps``: PPO and DQN trained on the log replay of the recorded episodes by a
  run of their own (seed 0, the board's hyperparameters) that keeps a checkpoint at each
  n of ``Protocol.replay_curve_steps``; and the branch route, ``ppo-branches`` and
  ``dqn-branches``: the same runs on the replay env that also charges each choice's
  counterfactual consequence (``board_branches``: every model driven from decision points
  of the recorded episodes; ``ADOOffroadReplay-v0(branches=...)``).
- ``online env steps``: ``ppo-joint`` at the checkpoints its training keeps, each n of
  ``Protocol.joint_curve_steps``, driving with the joint action.

Every point drives the validation courses; the carried bandits, the replay learners and
``ppo-joint`` with the board's prior in their observation, as they trained. Nothing here
looks at the test courses.

Written to ``OUT/curves/``: ``logs/``, the fitted files, the carried prefixes
(``carried/``), the branches (``branches/``, merged from ``branch_parts/``), the replay
runs (``<algo>/`` and ``<algo>-branches/``; ``ppo-joint``'s checkpoints are in its
row's run, ``OUT/train/ppo-joint/``), and ``curves.json``, ``curves.md`` and
``curves.png`` (``curves_table``).
"""

from __future__ import annotations

import dataclasses
import math
import os

from ado_gym.errors import ArtifactError, ConfigError
from ado_gym.eval.batch import read_logs
from ado_gym.eval.leaderboard.curves_table import last_points, write_curves
from ado_gym.eval.leaderboard.jobs import phase_jobs, row_labels, run_phase
from ado_gym.eval.leaderboard.protocol import DATASET_ID, RECORDED, Protocol, Row
from ado_gym.eval.leaderboard.sb3_runs import (
    JOINT,
    JOINT_ENV,
    checkpoint_path,
    export_checkpoints,
    train_joint,
    train_run,
)

#: Each learner kind's budget unit, in the order the table and the plot show them.
RECORDED_UNIT, ONLINE_UNIT, REPLAY_UNIT = "recorded episodes", "online episodes", "replay steps"
JOINT_UNIT = "online env steps"
UNITS = (RECORDED_UNIT, ONLINE_UNIT, REPLAY_UNIT, JOINT_UNIT)
#: The replay learners with a curve (``run.OFFLINE``'s algorithms).
REPLAY_ALGOS = ("ppo", "dqn")
#: What ``--curves`` drives: every point, or each learner's last (largest budget) only.
CURVE_POINTS = ("all", "last")


def check_curves(p: Protocol, points: str = "all") -> None:
    """The curve sizes fit the protocol and ``points`` is one of ``CURVE_POINTS`` (before
    any episode runs).

    Raises:
        ConfigError: a carried bandit's curve asks for more online episodes than the
            protocol has training courses (one episode per course), ``ppo-joint``'s for a
            checkpoint after its training's end, or ``points`` is unknown.
    """
    if points not in CURVE_POINTS:
        raise ConfigError(f"--curves takes {' or '.join(CURVE_POINTS)}, got {points!r}")
    if p.carried and max(p.carried_curve_sizes) > len(p.train):
        raise ConfigError(
            f"--curves: protocol {p.name!r} asks for carried-bandit states after "
            f"{max(p.carried_curve_sizes)} online episodes, but it has {len(p.train)} "
            f"training courses (one episode each); lower carried_curve_sizes"
        )
    if max(p.joint_curve_steps) > p.joint_timesteps:
        raise ConfigError(
            f"--curves: protocol {p.name!r} asks for a ppo-joint checkpoint at "
            f"{max(p.joint_curve_steps)} steps, but it trains for {p.joint_timesteps}; "
            "lower joint_curve_steps"
        )


def curve_episodes(p: Protocol, prefixes_on_disk: bool = True, points: str = "all") -> dict:
    """The episodes ``--curves`` drives for a board of ``p``: the curve rows' validation
    episodes by unit, the carried prefixes re-trained when the board's training did not
    keep them (``prefixes_on_disk`` False; the full prefix is the final state), and the
    recorded episodes driven again for the branch route (``branch re-drives``). ``total``
    counts the whole episodes, the validation ones and the prefixes, not the re-drives,
    whose cost is mostly their branches. ``points`` ``last``: each learner's largest
    budget only."""
    check_curves(p, points)
    if points == "last":
        p = dataclasses.replace(
            p,
            curve_sizes=(max(p.curve_sizes),),
            carried_curve_sizes=(max(p.carried_curve_sizes),),
            replay_curve_steps=(max(p.replay_curve_steps),),
            joint_curve_steps=(max(p.joint_curve_steps),),
        )
    recorded = len(RECORDED) * len(p.train)
    sizes = {min(n, recorded) for n in p.curve_sizes}
    fits = len(sizes) + sum(n >= len(RECORDED) for n in sizes)  # ADO's, supervised
    carried = len(p.carried) * len(set(p.carried_curve_sizes))
    shorter = [n for n in p.carried_curve_sizes if n < len(p.train)]
    counts = {
        RECORDED_UNIT: fits * len(p.validation),
        ONLINE_UNIT: carried * len(p.validation),
        # each replay algorithm twice: on the log replay and on the branch route
        REPLAY_UNIT: 2 * len(REPLAY_ALGOS) * len(set(p.replay_curve_steps)) * len(p.validation),
        JOINT_UNIT: len(set(p.joint_curve_steps)) * len(p.validation),
        "prefix re-training": 0 if prefixes_on_disk else len(p.carried) * max(shorter, default=0),
        # the recorded episodes driven again to take their branches (not counted in total:
        # each is a re-drive plus a few seconds per model at every point)
        "branch re-drives": recorded,
    }
    total = sum(v for k, v in counts.items() if k != "branch re-drives")
    return {**counts, "total": total}


def recorded_order(out: str) -> list[str]:
    """The recorded training logs, course-major (course seed, then model)."""
    root = os.path.join(out, "train", "logs")
    paths = []
    for model in sorted(os.listdir(root)):
        folder = os.path.join(root, model)
        paths += [os.path.join(folder, f) for f in os.listdir(folder) if f.endswith(".npz")]
    return sorted(paths, key=lambda p: (os.path.basename(p), p))


def recorded_points(p: Protocol, out: str, threshold: float, env: dict) -> list[tuple]:
    """(learner, unit, n, row) of ADO's prior and the supervised selector, fitting what is
    not on disk yet."""
    from ado_gym.eval.prior import fit_prior
    from ado_gym.policies.supervised import fit_supervised, save_supervised

    order = recorded_order(out)
    folder = os.path.join(out, "curves")
    os.makedirs(folder, exist_ok=True)
    points = []
    for n in sorted({min(n, len(order)) for n in p.curve_sizes}):
        first = order[:n]
        prior = os.path.abspath(os.path.join(folder, f"prior_{n}.npz"))
        if not os.path.exists(prior):
            fit_prior(first)[0].save(prior)
        fitted = {**env, "competence_prior": prior}
        row = Row(f"ado-proactive-{n}", "ado-proactive", fitted)
        points.append(("ado-proactive", RECORDED_UNIT, n, row))
        models = {os.path.basename(os.path.dirname(f)) for f in first}
        if len(models) < len(RECORDED):  # the supervised selector needs every model
            continue
        path = os.path.abspath(os.path.join(folder, f"supervised_{n}.npz"))
        if not os.path.exists(path):
            save_supervised(path, fit_supervised(read_logs(first)))
        spec = f"supervised:path={path},threshold={threshold:g}"
        points.append(("supervised", RECORDED_UNIT, n, Row(f"supervised-{n}", spec, fitted)))
    return points


def carried_points(p: Protocol, out: str, env: dict, **run) -> list[tuple]:
    """(learner, unit, n, row) of each carried bandit after n online training episodes."""
    from ado_gym.eval.leaderboard.carried import carried_prefix

    sizes = sorted(set(p.carried_curve_sizes))
    paths = carried_prefix(p, out, env["competence_prior"], sizes, **_tasks(run))
    return [
        (
            f"{b}-carried",
            ONLINE_UNIT,
            k,
            Row(f"{b}-carried-{k}", f"carried:inner={b},state={paths[b, k]}", env),
        )
        for b in p.carried
        for k in sizes
    ]


#: Largest gap (m) between a re-driven recorded episode's progress and its recording over
#: its first stretch (before the second branch point, after one fast restore) that the
#: branch route accepts. There the standard board's recorded episodes stayed within
#: 6.5 mm, and an env that is not the recording's is centimetres off within a second
#: (docs/offline.md); later in an episode the restores' millimetres can grow to metres
#: where contact is chaotic, so the whole episode's gap is recorded, not checked.
MAX_BRANCH_DRIFT_M = 0.02


def board_branches(p: Protocol, out: str, workers: int = 1, backend="local", address=None) -> str:
    """The counterfactual branches of the board's recorded training episodes, made if not
    on disk (``OUT/curves/branches/``); returns the folder.

    Each recorded episode is driven again from its seed with its logged actions, on its
    own training course (the dataset leaves the course seed out: it is read from the
    episode's log), and at every ``p.branch_every``-th decision each model drives
    ``p.branch_seconds`` from the restored state (``eval.branches.dataset_branches``).
    Each episode is one task (``backends.run_tasks`` on ``workers``); this process writes
    its part (``branch_parts/episode_<e>/``) as it arrives, so an interrupted run resumes
    at the episodes without one, and then merges the parts in episode order
    (``merge_branches``).

    Raises:
        ConfigError: branches on disk made with other settings than ``p``'s.
        ArtifactError: a recorded episode's log is missing or does not match its dataset
            episode, or its re-drive's first stretch drifted more than
            ``MAX_BRANCH_DRIFT_M`` (``check_branch_drift``).
    """
    from ado_gym.backends import run_tasks
    from ado_gym.envs.branch_data import JSON_NAME, load_branches, merge_branches, write_branches
    from ado_gym.envs.replay_data import load_replay_data

    folder = os.path.abspath(os.path.join(out, "curves", "branches"))
    root = os.path.abspath(os.path.join(out, "curves", "branch_parts"))  # a set of files is
    # one unit (io.install_folder), so the parts live beside the merged folder, not in it
    if os.path.exists(os.path.join(folder, JSON_NAME)):
        _check_branch_settings(p, load_branches(folder).meta, folder)
        return folder
    dataset = os.path.abspath(os.path.join(out, "train", "dataset", DATASET_ID))
    data = load_replay_data(dataset)
    parts = [os.path.join(root, f"episode_{e:03d}") for e in range(data.episodes)]
    tasks = []
    for e in range(data.episodes):
        if os.path.exists(os.path.join(parts[e], JSON_NAME)):
            _check_branch_settings(p, load_branches(parts[e]).meta, parts[e])
            continue
        own = _episode_kwargs(data, e, os.path.join(out, "train", "logs"), dataset)
        tasks.append((parts[e], dataset, e, own, p.branch_seconds, p.branch_every))

    def keep(i: int, result: tuple) -> None:
        meta, arrays = result
        check_branch_drift(meta["episodes"][0], p.branch_every)
        write_branches(tasks[i][0], meta, arrays)

    if tasks:
        run_tasks(
            _branch_part,
            tasks,
            workers,
            backend=backend,
            address=address,
            on_result=keep,
            what="branches",
        )
    merge_branches(folder, parts)
    return folder


def check_branch_drift(episode: dict, every: int) -> None:
    """A re-driven episode's first stretch is within ``MAX_BRANCH_DRIFT_M`` of its
    recording (``episode``: a branch file's episode entry).

    Raises:
        ArtifactError: it is not: the re-drive env is not the one that recorded it.
    """
    drift = episode["progress_drift_first_m"]
    if drift > MAX_BRANCH_DRIFT_M:
        raise ArtifactError(
            f"recorded episode {episode['dataset_episode']} re-drove {drift * 100:.1f} cm "
            f"away from its recording within its first {every} decisions (at most "
            f"{MAX_BRANCH_DRIFT_M * 100:.0f} cm): the env is not the one that recorded it "
            "(ADO_GYM_FAST_ROLLOUTS and the package must be the board's)"
        )


def _episode_kwargs(data, e: int, logs: str, dataset: str) -> dict:
    """Dataset episode ``e``'s own env kwargs (its course seed), from its log under
    ``logs`` (``ReplayData.logs``), checked against the episode's seed."""
    from ado_gym.eval.dataset import PER_EPISODE_KWARGS
    from ado_gym.eval.logs import read_log

    name = data.logs[e]
    if not name:
        raise ArtifactError(
            f"dataset {dataset} episode {e} does not name its log; delete "
            f"{os.path.dirname(os.path.dirname(dataset))} to have the board write it again"
        )
    path = os.path.join(logs, name)
    _, meta = read_log(path)  # a LogError names the file
    if int(meta.get("seed", -1)) != int(data.seeds[e]):
        raise ArtifactError(
            f"log {path} has seed {meta.get('seed')}, dataset {dataset} episode {e} seed "
            f"{int(data.seeds[e])}: the dataset was made from other logs; delete it to have "
            "the board write it again"
        )
    kwargs = meta.get("env_kwargs", {})
    return {k: kwargs[k] for k in PER_EPISODE_KWARGS if k in kwargs}


def _check_branch_settings(p: Protocol, meta: dict, where: str) -> None:
    """Branches on disk were made with ``p``'s spacing and length.

    Raises:
        ConfigError: they were not (``p.branch_every`` or ``p.branch_seconds`` changed).
    """
    made = (meta.get("every"), meta.get("branch_seconds"))
    if made != (p.branch_every, p.branch_seconds):
        raise ConfigError(
            f"{where} holds branches every {made[0]} decisions of {made[1]} s, the protocol "
            f"asks for every {p.branch_every} of {p.branch_seconds} s: delete "
            "OUT/curves/branches and OUT/curves/branch_parts to make them again"
        )


def _branch_part(task: tuple) -> tuple[dict, dict]:
    """One dataset episode's branches (a ``board_branches`` task): (meta, arrays)."""
    from ado_gym.eval.branches import BranchSettings, dataset_branches

    _, dataset, episode, own, seconds, every = task
    return dataset_branches(
        dataset,
        episodes=[episode],
        settings=BranchSettings(branch_seconds=seconds, every=every),
        episode_env_kwargs=lambda e: own,
    )


def replay_config(p: Protocol, out: str, algo: str, branches: str | None = None):
    """The ``TrainConfig`` of ``algo``'s curve run: the board's replay training (seed 0,
    one env) to the largest of ``p.replay_curve_steps``, a checkpoint every gcd of them;
    with ``branches`` (a branch folder of the board's dataset), on the replay env that
    charges their consequences."""
    from ado_gym.training.train_selector import TrainConfig

    dataset = os.path.abspath(os.path.join(out, "train", "dataset", DATASET_ID))
    return TrainConfig(
        algo=algo,
        env_id="ADOOffroadReplay-v0",
        env_kwargs={"dataset": dataset, **({"branches": branches} if branches else {})},
        timesteps=max(p.replay_curve_steps),
        n_envs=1,
        seed=0,
        eval_freq=0,
        checkpoint_freq=math.gcd(*p.replay_curve_steps),
        progress_bar=False,
    )


def replay_points(p: Protocol, out: str, env: dict, branches: str | None = None) -> list[tuple]:
    """(learner, unit, n, row) of PPO and DQN at each checkpoint of their curve runs,
    training a run that is not on disk yet; with ``branches``, the branch route's runs
    (learners ``<algo>-branches``)."""
    steps = sorted(set(p.replay_curve_steps))
    points = []
    for algo in REPLAY_ALGOS:
        learner = f"{algo}-branches" if branches else algo
        run = os.path.join(out, "curves", learner)
        train_run(replay_config(p, out, algo, branches), run, export_checkpoints(algo, steps))
        points += [
            (
                learner,
                REPLAY_UNIT,
                n,
                Row(f"{learner}-{n}", f"{algo}:{checkpoint_path(run, algo, n)}", env),
            )
            for n in steps
        ]
    return points


def joint_points(p: Protocol, out: str, env: dict) -> list[tuple]:
    """(learner, unit, n, row) of ``ppo-joint`` at each checkpoint its training keeps,
    with the joint action (training the row's run if it is not on disk yet)."""
    model = train_joint(p, out, env["competence_prior"])
    run = os.path.dirname(model)
    points = []
    for n in sorted(set(p.joint_curve_steps)):
        path = checkpoint_path(run, "ppo", n)
        if not os.path.isfile(path):
            raise ConfigError(
                f"--curves: {run} has no checkpoint at {n} steps (it was trained with "
                f"other joint_curve_steps); delete {run} to train it again"
            )
        row = Row(f"{JOINT}-{n}", f"ppo:{path}", {**env, **JOINT_ENV})
        points.append((JOINT, JOINT_UNIT, n, row))
    return points


def _tasks(run: dict) -> dict:
    """The episode-running settings ``carried_prefix`` takes (no progress bar)."""
    return {k: run[k] for k in ("workers", "backend", "address")}


def learning_curves(
    p: Protocol, out: str, threshold: float, prior: str, points: str = "all", **run
) -> dict:
    """Run the curve points on the validation courses; returns and writes the curves.

    Args:
        threshold: the supervised selector's tuned threshold. prior: the board's prior.
        points: ``all``, or ``last``: each learner's largest budget only, the learners
            the board trains (about a third of the episodes on the standard protocol; a
            later ``all`` run keeps their episodes).
        run: ``workers``, ``backend``, ``address``, ``progress`` (``jobs.run_phase``).
    """
    check_curves(p, points)
    last = points == "last"
    if last:  # the carried bandits' largest prefix only (the final state when it is all)
        p = dataclasses.replace(p, carried_curve_sizes=(max(p.carried_curve_sizes),))
    env = {"competence_prior": prior, "eta": p.eta}
    points = recorded_points(p, out, threshold, env)
    points += carried_points(p, out, env, **run)
    points += replay_points(p, out, env)
    points += replay_points(p, out, env, board_branches(p, out, **_tasks(run)))
    points += joint_points(p, out, env)
    if last:
        points = last_points(points)
    rows = [row for *_, row in points]
    jobs = phase_jobs(p, os.path.join(out, "curves"), "validation", p.validation, rows)
    metas = run_phase(jobs, row_labels(jobs, rows), **run)
    return write_curves(p, points, metas, os.path.join(out, "curves"))
