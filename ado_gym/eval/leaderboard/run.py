"""``ado-gym leaderboard``: the protocol's three phases, then the table.

Folder layout under OUT (every phase resumes: an episode whose log is there is reused,
a learned file that is there is kept):

- ``train/logs/<selector>/seed_<course>.npz``: the recorded training episodes (fixed
  M1, M2, M3 on every training course, without a prior);
- ``train/prior.npz``: ADO's competence prior fitted to them (``eval.prior.fit_prior``);
- ``train/supervised.npz``: the supervised selector fitted to them;
- ``train/carried/<bandit>.npz`` and ``.json``: each carried bandit's state after its
  online training episodes, and what those episodes cost; ``train/carried/<bandit>/
  after_<k>.npz``: its state after the first k (``eval.leaderboard.carried``);
- ``train/ppo-joint/``: PPO on the joint (model, MPPI budget) action, trained online on
  the training courses (``eval.leaderboard.sb3_runs``), when that row runs;
- ``tune/logs/...`` and ``tune/choices.json``: the candidates on the validation courses
  and the chosen hyperparameters (the supervised selector's threshold, the fixed arm's
  budget);
- ``learned/learned.*`` and ``learned.json``: the file and card the package ships as
  ``learned`` (``eval.leaderboard.ship``): the supervised selector with its tuned
  threshold, or with ``--curves`` the learned row that did best on validation;
- ``test/logs/<row>/seed_<course>.npz``: one episode per row and test course;
- ``leaderboard.md/csv/json`` and ``leaderboard.png`` (``eval.leaderboard.table``).
"""

from __future__ import annotations

import dataclasses
import json
import os

from ado_gym import SHIPPED_ADO
from ado_gym.backends import check_backend
from ado_gym.errors import ConfigError
from ado_gym.eval.batch import read_logs
from ado_gym.eval.leaderboard.carried import train_carried
from ado_gym.eval.leaderboard.jobs import cost, phase_jobs, row_labels, run_phase
from ado_gym.eval.leaderboard.protocol import (
    DATASET_ID,
    RECORDED,
    Protocol,
    Row,
    get_protocol,
)
from ado_gym.eval.leaderboard.sb3_runs import JOINT, JOINT_ENV, run_budget, train_joint
from ado_gym.eval.leaderboard.ship import chosen_on_curves, export_learned
from ado_gym.eval.leaderboard.table import best
from ado_gym.io import atomic_write_text, holds_out_lock
from ado_gym.orchestration.competence import prior_path
from ado_gym.planning.config import check_budgets
from ado_gym.policies.base import make_selector

#: The offline rows' labels (``train_offline``'s algorithms), for checks before training.
OFFLINE = {"ppo": "", "dqn": ""}
#: The reference row: proactive ADO with the prior fitted on the protocol's training
#: episodes (probabilities of improvement are against it).
REFERENCE = "ado-proactive"
#: Proactive ADO as the package ships it: the shipped prior (``SHIPPED_ADO``, fitted by the
#: same recipe to 24 fixed-model episodes on 8 other training courses) instead of the one
#: fitted to this board's recorded episodes.
SHIPPED = "ado-proactive-shipped"
#: One (model, MPPI budget) arm of the joint action in every decision, tuned: the constant
#: choice ``ppo-joint`` has to beat to have learned more than one arm (``tune_fixed_arm``).
FIXED_ARM = "fixed-arm"


# --- train -------------------------------------------------------------------------------


def recorded_rows() -> list[Row]:
    """The rows whose training-course episodes are the recorded training data."""
    return [Row(s, s, {"competence_prior": None}) for s in RECORDED]


def record_training(p: Protocol, out: str, **run) -> dict[str, list[dict]]:
    """Fixed M1, M2 and M3 on every training course, without a prior; returns
    {selector: metas}."""
    rows = recorded_rows()
    folder = os.path.join(out, "train")
    jobs = phase_jobs(p, folder, "train", p.train, rows)
    return run_phase(jobs, row_labels(jobs, rows), **run)


def fit_board_prior(out: str) -> str:
    """ADO's prior from the recorded training episodes (once: a prior on disk is kept);
    returns its path."""
    from ado_gym.eval.prior import fit_prior

    path = os.path.join(out, "train", "prior.npz")
    if os.path.exists(path):  # kept: its path and bytes are what the logs were run with
        return os.path.abspath(path)
    prior, _ = fit_prior([os.path.join(out, "train", "logs")])
    prior.save(path)
    return os.path.abspath(path)


def fit_board_supervised(out: str) -> str:
    """The supervised selector from the recorded training episodes (once, as the prior);
    returns its path."""
    from ado_gym.eval.sweep.files import log_paths
    from ado_gym.policies.supervised import fit_supervised, save_supervised

    path = os.path.join(out, "train", "supervised.npz")
    if os.path.exists(path):  # kept: test logs are reused only for the same file's hash
        return os.path.abspath(path)
    logs = read_logs(log_paths([os.path.join(out, "train", "logs")]))
    save_supervised(path, fit_supervised(logs))
    return os.path.abspath(path)


def train_offline(p: Protocol, out: str, algos=tuple(OFFLINE)) -> dict[str, str]:
    """``algos`` (PPO and DQN, stable-baselines3) trained on the log-replay env of the
    recorded training episodes (a Minari dataset made from them, ``eval.dataset``);
    returns {algo: model path}. A model on disk is kept."""
    from ado_gym.eval.dataset import write_dataset
    from ado_gym.training.train_selector import TrainConfig, train_selector

    root = os.path.join(out, "train", "dataset")
    dataset = os.path.join(root, DATASET_ID)
    if algos and not os.path.exists(dataset):
        write_dataset([os.path.join(out, "train", "logs")], root, DATASET_ID)
    paths = {}
    for algo in algos:
        folder = os.path.join(out, "train", algo)
        paths[algo] = os.path.abspath(os.path.join(folder, "model.zip"))
        if not os.path.exists(paths[algo]):
            cfg = TrainConfig(
                algo=algo,
                env_id="ADOOffroadReplay-v0",
                env_kwargs={"dataset": os.path.abspath(dataset)},
                timesteps=p.replay_timesteps,
                n_envs=1,
                seed=0,
                eval_freq=0,  # checkpoints are not chosen on the training data
                checkpoint_freq=0,
                progress_bar=False,
            )
            train_selector(cfg, folder)
    return paths


# --- tune --------------------------------------------------------------------------------


def successes(by_label: dict[str, list[dict]]) -> dict[str, int]:
    """{label: successes} of each candidate's episodes."""
    return {label: sum(bool(m["metrics"]["success"]) for m in ms) for label, ms in by_label.items()}


def read_choices(out: str) -> dict:
    """``tune/choices.json`` of the board at ``out`` ({} before any tuning)."""
    path = os.path.join(out, "tune", "choices.json")
    if not os.path.isfile(path):
        return {}
    with open(path) as fh:
        return json.load(fh)


def write_choice(out: str, key: str, choice: dict) -> None:
    """Set ``key`` of ``tune/choices.json``, keeping the other tuned rows' choices."""
    choices = {**read_choices(out), key: choice}
    atomic_write_text(os.path.join(out, "tune", "choices.json"), json.dumps(choices, indent=1))


def run_candidates(p: Protocol, out: str, rows: list[Row], **run) -> tuple[int, dict, dict]:
    """Every candidate row on the validation courses; returns the index of the ``best``
    row, {label: metas} and the candidates' cost (``jobs.cost``)."""
    jobs = phase_jobs(p, os.path.join(out, "tune"), "validation", p.validation, rows)
    by_label = run_phase(jobs, row_labels(jobs, rows), **run)
    chosen = [r.label for r in rows].index(best(by_label))
    return chosen, by_label, cost([m for ms in by_label.values() for m in ms])


def supervised_candidates(p: Protocol, path: str, prior: str) -> list[Row]:
    """The supervised selector at each of ``p.thresholds``, the board's prior in view."""
    env = {"competence_prior": prior, "eta": p.eta}
    return [
        Row(f"supervised-t{t:g}", f"supervised:path={path},threshold={t:g}", env)
        for t in p.thresholds
    ]


def tune_supervised(
    p: Protocol, out: str, path: str, prior: str, **run
) -> tuple[str, float, dict, dict]:
    """The supervised selector's threshold chosen on the validation courses; returns the
    chosen spec, its threshold, the candidates' tuning cost and the choice as written to
    ``tune/choices.json``."""
    rows = supervised_candidates(p, path, prior)
    i, by_label, tuning = run_candidates(p, out, rows, **run)
    spec, threshold = rows[i].spec, p.thresholds[i]
    choice = {"chosen": spec, "threshold": threshold, "validation_successes": successes(by_label)}
    write_choice(out, "supervised", choice)
    return spec, threshold, tuning, choice


def arm_candidates(p: Protocol, model: str, prior: str) -> list[Row]:
    """Fixed selector ``model`` (``fixed-mN``) at each of ``p.arm_budgets`` of the joint
    action, labelled by its budget (``fixed-m3-k250h30``)."""
    budgets = check_budgets(JOINT_ENV["budgets"])  # DEFAULT_BUDGETS, what arm_budgets index
    env = {"competence_prior": prior, "eta": p.eta, **JOINT_ENV}
    indices = range(len(budgets)) if p.arm_budgets is None else p.arm_budgets
    return [
        Row(f"{model}-k{budgets[b][0]}h{budgets[b][1]}", f"{model}:budget={b}", env)
        for b in indices
    ]


def tune_fixed_arm(
    p: Protocol, out: str, recorded: dict[str, list[dict]], prior: str, **run
) -> tuple[str, dict, dict]:
    """The fixed (model, MPPI budget) arm: the model with most successes in the
    recorded training episodes (then least inference, ``best``), its budget chosen on
    the validation courses among ``p.arm_budgets`` by the same rule. Returns the chosen
    spec, the candidates' tuning cost and the choice as written to ``tune/choices.json``."""
    model = best(recorded)
    rows = arm_candidates(p, model, prior)
    i, by_label, tuning = run_candidates(p, out, rows, **run)
    spec = rows[i].spec
    choice = {
        "chosen": spec,
        "model": model,
        "training_successes": successes(recorded),
        "validation_successes": successes(by_label),
    }
    write_choice(out, FIXED_ARM, choice)
    return spec, tuning, choice


# --- the board ---------------------------------------------------------------------------


def board_rows(
    p: Protocol,
    prior: str,
    supervised: str,
    carried: dict,
    offline: dict | None = None,
    joint: str | None = None,
    arm: str | None = None,
) -> list[Row]:
    """Every row of the board. All rows but zero-shot ADO see the board's prior in their
    observation (the competence ADO computes), so they differ in the selector only.

    Args:
        carried: {bandit: state path}. offline: {algo: model path} of the replay rows.
        joint: the ``ppo-joint`` policy (``eval.leaderboard.sb3_runs``); None: no row.
        arm: the fixed arm's spec (``tune_fixed_arm``); None: no row.
    """
    zero = {"competence_prior": None}
    rows = [Row(s, s) for s in ("fixed-m1", "fixed-m2", "fixed-m3", "random", "oracle")]
    rows += [
        Row("ado-reactive-zero-shot", "ado-reactive", zero),
        Row("ado-proactive-zero-shot", "ado-proactive", zero),
        Row("ado-reactive", "ado-reactive", training="recorded"),
        Row(REFERENCE, "ado-proactive", training="recorded"),
        Row("hedge", "hedge"),
    ]
    rows += [
        Row(f"{b}-carried", f"carried:inner={b},state={path}", training="online")
        for b, path in carried.items()
    ]
    rows.append(Row("supervised", supervised, training="recorded"))
    rows += [
        Row(algo, f"{algo}:{path}", training="replay") for algo, path in (offline or {}).items()
    ]
    if joint is not None:
        rows.append(Row(JOINT, f"ppo:{joint}", dict(JOINT_ENV), training="online"))
    if arm is not None:
        rows.append(Row(FIXED_ARM, arm, dict(JOINT_ENV), training="recorded"))
    rows.append(Row(SHIPPED, "ado-proactive", dict(SHIPPED_ADO), training="shipped"))
    env = {"competence_prior": prior, "eta": p.eta}
    return [Row(r.label, r.spec, {**env, **r.env_kwargs}, r.training) for r in rows]


def planned_episodes(p: Protocol) -> dict[str, int]:
    """The episodes a full board of ``p`` drives, by phase (the ``ppo-joint`` row's
    online training is counted in env steps, ``p.joint_timesteps``, not here)."""
    rows = board_rows(p, "", "", dict.fromkeys(p.carried, ""), OFFLINE, "", "")
    arms = len(arm_candidates(p, "fixed-m1", ""))
    counts = {
        "recorded": len(RECORDED) * len(p.train),
        "carried": len(p.carried) * len(p.train),
        "tuning": (len(p.thresholds) + arms) * len(p.validation),
        "test": len(rows) * len(p.test),
    }
    return {"rows": len(rows), **counts, "total": sum(counts.values())}


def select_rows(rows: list[Row], selectors, env: dict) -> list[Row]:
    """The board rows named in ``selectors`` (labels), and a row for every other spec
    (a user's selector: no training, the board's prior in its observation); the
    reference row always runs."""
    if not selectors:
        return rows
    by_label = {r.label: r for r in rows}
    chosen = [by_label[REFERENCE]]
    for s in dict.fromkeys(selectors):
        if s == REFERENCE:
            continue
        if s in by_label:
            chosen.append(by_label[s])
        else:
            make_selector(s)  # a bad spec fails here, before any episode
            chosen.append(Row(s, s, dict(env)))
    return chosen


@holds_out_lock("ado-gym leaderboard")
def leaderboard(
    protocol: str = "standard",
    selectors=None,
    out: str = "runs/leaderboard",
    workers: int = 2,
    backend: str = "local",
    address: str | None = None,
    progress: bool = True,
    curves: bool | str = False,
) -> dict:
    """Run (or resume) the protocol's phases and write the table; returns its JSON doc.

    Args:
        protocol: a name of ``PROTOCOLS`` (or a ``Protocol``).
        selectors: the rows to run: board labels (``board_rows``) or any selector spec,
            plug-ins included; None runs every board row.
        backend, address: where the episodes run (``backends.run_tasks``).
        curves: also the learning curves on the validation courses
            (``eval.leaderboard.curves``, written to ``OUT/curves/``): True or ``all``
            for every point, ``last`` for each learner's largest budget only.
    """
    from ado_gym.eval.leaderboard.table import write_board

    p = protocol if isinstance(protocol, Protocol) else get_protocol(protocol)
    check_backend(backend, address)
    if selectors is not None and not list(selectors):
        raise ConfigError("--selectors needs at least one selector (or leave it out)")
    # a bad spec fails here, before the training phase's episodes
    labels = {r.label for r in board_rows(p, "", "", dict.fromkeys(p.carried, ""), OFFLINE, "", "")}
    for s in selectors or ():
        if s not in labels and getattr(make_selector(s), "budget", None) is not None:
            raise ConfigError(
                f"--selectors {s}: a row of your own runs with the model-only action, so "
                f"it cannot play a budget; the board's tuned arm is --selectors {FIXED_ARM}"
            )

    def needed(label: str) -> bool:
        """Whether a row's training runs: every row's for a full board or the curves,
        else the named rows' only (the recorded episodes and the prior always: the
        reference row drives with that prior)."""
        return bool(curves) or not selectors or label in selectors

    curves = "all" if curves is True else curves or ""
    if curves:
        from ado_gym.eval.leaderboard.curves import check_curves

        check_curves(p, curves)
    run = {"workers": workers, "backend": backend, "address": address, "progress": progress}
    recorded = record_training(p, out, **run)
    prior = fit_board_prior(out)
    env = {"competence_prior": prior, "eta": p.eta}
    bandits = tuple(b for b in p.carried if needed(f"{b}-carried"))
    carried = train_carried(
        dataclasses.replace(p, carried=bandits), out, prior, workers, backend, address
    )
    offline = train_offline(p, out, [a for a in OFFLINE if needed(a)])
    joint = train_joint(p, out, prior) if needed(JOINT) else None
    supervised, threshold, tunings = "", None, {}
    if needed("supervised"):
        supervised_path = fit_board_supervised(out)
        supervised, threshold, tunings["supervised"], choice = tune_supervised(
            p, out, supervised_path, prior, **run
        )
        if not chosen_on_curves(out):  # the curves' choice, once made, is kept
            export_learned(p, out, supervised_path, threshold, choice)
    arm = None
    if needed(FIXED_ARM):
        arm, tunings[FIXED_ARM], _ = tune_fixed_arm(p, out, recorded, prior, **run)
    if curves:
        from ado_gym.eval.leaderboard.curves import learning_curves
        from ado_gym.eval.leaderboard.ship import export_best

        learned = learning_curves(p, out, threshold, prior, curves, **run)
        if learned["best"]:
            export_best(p, out, learned, curves)
    rows = board_rows(p, prior, supervised, carried, offline, joint, arm)
    rows = select_rows(rows, selectors, env)
    jobs = phase_jobs(p, os.path.join(out, "test"), "test", p.test, rows)
    metas = run_phase(jobs, row_labels(jobs, rows), **run)
    recorded_metas = [m for ms in recorded.values() for m in ms]
    budgets = training_budgets(rows, out, recorded_metas, tunings)
    return write_board(p, rows, metas, budgets, out, REFERENCE)


def shipped_prior_episodes() -> int:
    """The recorded episodes the shipped prior was fitted to (``priors/metadata.json``)."""
    prior = prior_path(SHIPPED_ADO["competence_prior"])
    with open(os.path.join(os.path.dirname(prior), "metadata.json")) as fh:
        meta = json.load(fh)[os.path.basename(prior)]
    return int(sum(meta["episodes"].values()))


def replay_steps(out: str, algo: str) -> int:
    """Log-replay env steps an offline selector trained for (its ``config.json``)."""
    with open(os.path.join(out, "train", algo, "config.json")) as fh:
        return int(json.load(fh)["timesteps"])


def training_budgets(
    rows, out: str, recorded: list[dict], tunings: dict[str, dict]
) -> dict[str, dict]:
    """Per row: what its training cost (episodes, env steps, CPU seconds), by source.

    Args:
        recorded: the recorded training episodes' metas. tunings: {row label: cost of its
            candidates' validation episodes} for the tuned rows.
    """
    shared = cost(recorded)
    budgets = {}
    for r in rows:
        if r.training in ("recorded", "replay"):
            b = dict(shared)
            if r.training == "replay":
                b["replay_steps"] = replay_steps(out, r.label)
            if r.label in tunings:
                b["tuning"] = tunings[r.label]
        elif r.label == JOINT:
            run = run_budget(os.path.join(out, "train", JOINT))
            b = {k: run[k] for k in ("episodes", "env_steps", "cpu_s")}
        elif r.training == "shipped":  # fitted outside the board: its episodes, no times
            b = {
                "episodes": shipped_prior_episodes(),
                "env_steps": 0,
                "cpu_s": 0.0,
                "shipped": True,
            }
        elif r.training == "online":
            bandit = r.label.removesuffix("-carried")
            path = os.path.join(out, "train", "carried", f"{bandit}.json")
            with open(path) as fh:
                b = cost(json.load(fh))
        else:
            b = cost([])
        budgets[r.label] = b
    return budgets
