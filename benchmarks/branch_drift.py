"""How far a board's re-driven recorded episodes drift from their recordings.

The branch route (``eval.leaderboard.curves.board_branches``) drives each recorded
training episode again from its seed with its logged actions, continuing from a fast
restore at every branch point. This prints, per branch part, the gap between the
re-driven and the recorded progress: over the first stretch (before the second branch
point, after one restore: what ``check_branch_drift`` checks) and over the whole episode
(recorded, not checked), and the decision at which the gap first passed 1 mm, 1 cm, 5 cm
and 25 cm (-1: never).

    python benchmarks/branch_drift.py runs/leaderboard
"""

from __future__ import annotations

import argparse
import glob
import os

import numpy as np

from ado_gym.envs.branch_data import load_branches
from ado_gym.envs.replay_data import load_replay_data
from ado_gym.errors import AdoGymError
from ado_gym.eval.leaderboard.protocol import DATASET_ID

THRESHOLDS_M = (0.001, 0.01, 0.05, 0.25)


def drift_rows(out: str) -> list[dict]:
    """One row per branch part of the board at ``out``: dataset episode, selector,
    decisions, first-stretch and whole-episode drift (m), first decisions past
    ``THRESHOLDS_M``."""
    data = load_replay_data(os.path.join(out, "train", "dataset", DATASET_ID))
    rows = []
    for part in sorted(glob.glob(os.path.join(out, "curves", "branch_parts", "episode_*"))):
        branches = load_branches(part)
        ep = branches.meta["episodes"][0]
        e, every = ep["dataset_episode"], branches.meta["every"]
        lo = int(data.step_start[e])
        driven = np.asarray(ep["progress_m"])
        gap = np.abs(driven - data.progress_m[lo : lo + len(driven)])
        rows.append(
            {
                "episode": e,
                "selector": data.selectors[e],
                "decisions": len(driven),
                "first_m": float(gap[:every].max()),
                "whole_m": float(gap.max()),
                "past": [int(np.argmax(gap > x)) if (gap > x).any() else -1 for x in THRESHOLDS_M],
            }
        )
    return rows


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("out", help="the board's folder (ado-gym leaderboard --out)")
    out = parser.parse_args().out
    try:
        rows = drift_rows(out)
    except AdoGymError as exc:  # not a board folder, or its files are damaged
        raise SystemExit(f"branch_drift.py: {exc}") from None
    if not rows:
        raise SystemExit(f"branch_drift.py: {out} has no branch parts (run --curves first)")
    print(
        "| episode | selector | decisions | first stretch mm | whole episode m "
        "| past 1 mm / 1 cm / 5 cm / 25 cm |"
    )
    print("|---:|---|---:|---:|---:|---|")
    for r in rows:
        past = " / ".join(str(p) for p in r["past"])
        print(
            f"| {r['episode']} | {r['selector']} | {r['decisions']} | "
            f"{r['first_m'] * 1000:.1f} | {r['whole_m']:.3f} | {past} |"
        )
    first = max(r["first_m"] for r in rows)
    whole = [r["whole_m"] for r in rows]
    print(
        f"\n{len(rows)} parts: first stretch at most {first * 1000:.1f} mm; whole episode "
        f"{min(whole):.3f}-{max(whole):.3f} m"
    )


if __name__ == "__main__":
    main()
