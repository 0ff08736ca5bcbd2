"""How much a board's counterfactual branches tell the models apart.

The branch route (``eval.leaderboard.curves.board_branches``) drives each model for
``branch_seconds`` from restored states of the recorded training episodes, and the
replay env with ``branches`` ends an episode where the chosen model's branch failed
(``envs.replay``). A learner sees a model's consequence only at a point whose branches
differ between the models. This prints, for the board at ``OUT``:

- the branch points by outcome pattern (one outcome per model: ``through``,
  ``stranded``, ``rolled``, ``none``: still driving when the branch ended), and each
  model's mean branch progress and error;
- the return of each constant choice on the replay env of the board's recorded
  episodes, without and with the branches (every recorded episode once, in order):
  what a replay learner maximises.

    python benchmarks/branch_separation.py runs/leaderboard
"""

from __future__ import annotations

import argparse
import collections
import os

import gymnasium as gym
import numpy as np

import ado_gym  # noqa: F401  (registers the env ids)
from ado_gym.envs.branch_data import load_branches
from ado_gym.errors import AdoGymError
from ado_gym.eval.leaderboard.protocol import DATASET_ID


def outcome_patterns(branches) -> list[tuple[tuple[str, ...], int]]:
    """(one outcome per model, number of branch points), most common first."""
    rows = (tuple(str(o) for o in r) for r in branches.outcome_names())
    return collections.Counter(rows).most_common()


def constant_returns(
    dataset: str | None, branches: str | None, model: int, episodes: int | None = None
) -> dict:
    """Mean return, steps and episodes ended by a branch of always choosing ``model`` on
    the replay env of ``dataset`` (None: the shipped one), with ``branches`` (None:
    without), over the first ``episodes`` recorded episodes (None: all) once each."""
    env = gym.make("ADOOffroadReplay-v0", dataset=dataset, branches=branches)
    n = len(env.unwrapped.data.terminated) if episodes is None else episodes
    returns, steps, ended = [], [], 0
    for e in range(n):
        env.reset(options={"episode": e})
        total, k, done, info = 0.0, 0, False, {}
        while not done:
            _, r, terminated, truncated, info = env.step(model)
            total, k, done = total + r, k + 1, terminated or truncated
        returns.append(total)
        steps.append(k)
        ended += info.get("branch_outcome") in ("stranded", "rolled")
    env.close()
    return {
        "return": float(np.mean(returns)),
        "steps": float(np.mean(steps)),
        "ended": ended,
        "n": n,
    }


def report(folder: str, dataset: str | None, episodes: int | None = None) -> str:
    """The markdown report of the branch dataset ``folder`` on the replay ``dataset``
    (None: the shipped one; ``episodes``: the first n recorded episodes, None: all)."""
    branches = load_branches(folder)
    names, a, meta = branches.model_names, branches.arrays, branches.meta
    rows = [
        (
            m,
            constant_returns(dataset, None, m, episodes),
            constant_returns(dataset, folder, m, episodes),
        )
        for m in range(len(names))
    ]
    every = f", every {meta['every']} decisions" if "every" in meta else ""
    seconds = f" of {meta['branch_seconds']} s" if "branch_seconds" in meta else ""
    lines = [f"{branches.points} branch points{seconds}{every}", ""]
    lines += [f"| {' | '.join(names)} | points |", "|" + "---|" * (len(names) + 1)]
    lines += [f"| {' | '.join(p)} | {count} |" for p, count in outcome_patterns(branches)]
    lines += [
        "",
        "| model | branch progress m | branch error | constant return, replay "
        "| with branches | ended by a branch |",
        "|---|---:|---:|---:|---:|---:|",
    ]
    for m, plain, consequence in rows:
        progress, error = a["branch_progress_m"][:, m].mean(), a["error"][:, m].mean()
        lines.append(
            f"| {names[m]} | {progress:.2f} | {error:.3f} | {plain['return']:.2f} | "
            f"{consequence['return']:.2f} | {consequence['ended']} of {consequence['n']} |"
        )
    return "\n".join(lines)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("out", help="the board's folder (ado-gym leaderboard --out)")
    out = parser.parse_args().out
    folder = os.path.join(out, "curves", "branches")
    dataset = os.path.join(out, "train", "dataset", DATASET_ID)
    try:
        print(report(folder, dataset))
    except AdoGymError as exc:  # not a board with branches, or its files are damaged
        raise SystemExit(f"branch_separation.py: {exc}") from None


if __name__ == "__main__":
    main()
