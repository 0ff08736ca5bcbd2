"""``ado-gym leaderboard --report``: the table so far, from the logs a board has written.

A standard board runs for hours; its test phase is course-major (``jobs.phase_jobs``), so
an unfinished run has every row's episode on its first courses. ``report`` reads the
finished training phase and the test courses that every row has driven, runs nothing,
takes no lock (it may read a board that is still running) and writes the table under
``OUT/partial/``, its title saying how many of the protocol's test courses it covers.
"""

from __future__ import annotations

import dataclasses
import os

from ado_gym.errors import ConfigError
from ado_gym.eval.batch import read_logs
from ado_gym.eval.leaderboard.jobs import cost, phase_jobs, row_labels
from ado_gym.eval.leaderboard.protocol import Protocol, get_protocol
from ado_gym.eval.leaderboard.sb3_runs import JOINT


def _need(path: str, out: str) -> str:
    if not os.path.isfile(path):
        raise ConfigError(
            f"--report: {out} has not finished its training phase ({path} is missing); "
            "run `ado-gym leaderboard` without --report on it first"
        )
    return os.path.abspath(path)


def _metas(paths) -> list[dict]:
    return [meta for _, meta in read_logs(paths)]


def report(
    protocol: str | Protocol = "standard", selectors=None, out: str = "runs/leaderboard"
) -> dict:
    """Write ``OUT/partial/leaderboard.*`` from the test courses every row has driven (a
    row without any test episode yet is left out and named in the title); returns the
    table's JSON doc.

    Args:
        selectors: the rows the board runs (``leaderboard``'s argument of the same name).

    Raises:
        ConfigError: the training or tuning phase of a row has not finished, or no test
            course has every row's episode yet.
    """
    from ado_gym.eval.leaderboard.run import (
        FIXED_ARM,
        OFFLINE,
        REFERENCE,
        arm_candidates,
        board_rows,
        read_choices,
        recorded_rows,
        select_rows,
        supervised_candidates,
        training_budgets,
    )
    from ado_gym.eval.leaderboard.table import write_board

    p = protocol if isinstance(protocol, Protocol) else get_protocol(protocol)

    def wanted(label: str) -> bool:
        return not selectors or label in selectors

    train = os.path.join(out, "train")
    recorded = phase_jobs(p, train, "train", p.train, recorded_rows())
    for job in recorded:
        _need(job.path, out)
    prior = _need(os.path.join(train, "prior.npz"), out)
    carried = {
        b: _need(os.path.join(train, "carried", f"{b}.npz"), out)
        for b in p.carried
        if wanted(f"{b}-carried")
    }
    offline = {a: _need(os.path.join(train, a, "model.zip"), out) for a in OFFLINE if wanted(a)}
    # a board whose training predates the ppo-joint row is reported without it, unless
    # the row is asked for
    joint = os.path.join(train, JOINT, "model.zip")
    if JOINT in (selectors or ()) or (wanted(JOINT) and os.path.isfile(joint)):
        joint = _need(joint, out)
    else:
        joint = None
    choices = read_choices(out)
    tune = os.path.join(out, "tune")
    supervised, candidates = "", {}
    if wanted("supervised"):
        if "supervised" not in choices:
            raise ConfigError(
                f"--report: {out} has not finished its tuning phase (tune/choices.json has "
                "no supervised threshold); run `ado-gym leaderboard` without --report on it"
            )
        supervised = choices["supervised"]["chosen"]
        weights = _need(os.path.join(train, "supervised.npz"), out)
        candidates["supervised"] = supervised_candidates(p, weights, prior)
    # likewise the fixed arm: reported once its tuning has chosen a budget
    arm = None
    if FIXED_ARM in (selectors or ()) or (wanted(FIXED_ARM) and FIXED_ARM in choices):
        if FIXED_ARM not in choices:
            raise ConfigError(
                f"--report: {out} has not tuned the {FIXED_ARM} row yet (no "
                f"{FIXED_ARM!r} in tune/choices.json); run `ado-gym leaderboard` on it first"
            )
        arm = choices[FIXED_ARM]["chosen"]
        candidates[FIXED_ARM] = arm_candidates(p, choices[FIXED_ARM]["model"], prior)
    tunings = {
        label: cost(_metas(j.path for j in phase_jobs(p, tune, "validation", p.validation, rs)))
        for label, rs in candidates.items()
    }
    env = {"competence_prior": prior, "eta": p.eta}
    rows = board_rows(p, prior, supervised, carried, offline, joint, arm)
    rows = select_rows(rows, selectors, env)
    jobs = phase_jobs(p, os.path.join(out, "test"), "test", p.test, rows)
    label_of = row_labels(jobs, rows)
    # a row added to a running board has no test episode until the run reaches it: the
    # table leaves it out (its title names it) rather than waiting for it on every course
    driven = {label_of[j.path] for j in jobs if os.path.isfile(j.path)}
    absent = [r.label for r in rows if r.label != REFERENCE and r.label not in driven]
    rows = [r for r in rows if r.label not in absent]
    jobs = [j for j in jobs if label_of[j.path] not in absent]
    done = tuple(c for c in p.test if all(os.path.isfile(j.path) for j in jobs if j.seed == c))
    if not done:
        raise ConfigError(
            f"--report: no test course of {out} has every row's episode yet; "
            "wait for the test phase, or read the logs under OUT/test/logs"
        )
    part = dataclasses.replace(p, test=done)
    metas: dict[str, list[dict]] = {r.label: [] for r in rows}
    for job in jobs:
        if job.seed in done:
            metas[label_of[job.path]] += _metas([job.path])
    budgets = training_budgets(rows, out, _metas(j.path for j in recorded), tunings)
    folder = os.path.join(out, "partial")
    return write_board(part, rows, metas, budgets, folder, REFERENCE, len(p.test), absent)
