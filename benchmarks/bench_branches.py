"""Counterfactual branches: cost per branch, and how far a fast restore drifts.

Run: ``OMP_NUM_THREADS=1 python benchmarks/bench_branches.py [--seed 0 --points 3]``.
On one training-split hazard course with the branch env (``eval.branches``: fast planner,
privileged perception, a decision every 0.2 s), M3 drives the main line and every
``--every`` decisions each model drives a ``--seconds`` branch. Printed: wall and CPU
time per branch and per simulated second of branch (the ratio of the two clocks is the
machine's share of a core), the outcomes, and the fast restore's drift: on a fresh line
of M3 to the main line's end, M3's continuation over ``--seconds`` against its continuation
after a fast restore (``restore(snap, exact=False)``), as the largest gap in position
and the gap at the end, whether an exact restore gives the continuation back bit for
bit, and the wall time of both restores.
"""

from __future__ import annotations

import argparse
import time

import numpy as np
import torch
from timing import cli_main

from ado_gym.cli.options import episode_seed, number, positive_int
from ado_gym.config import SimConfig
from ado_gym.envs.branch_data import OUTCOMES
from ado_gym.eval.branches import BranchSettings, branch_episode, make_env


def _drive(env, model: int, decisions: int) -> np.ndarray:
    """(cycles, 2) positions of ``decisions`` decisions of ``model``."""
    xy = []
    for _ in range(decisions):
        _, _, term, trunc, info = env.step(model)
        xy.append(info["cycle_states"][:, :2])
        if term or trunc:
            break
    return np.concatenate(xy) if xy else np.zeros((0, 2))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument(
        "--seed", type=episode_seed, default=0, help="reset seed (draws the course)"
    )
    parser.add_argument("--points", type=positive_int, default=3, help="decision points")
    parser.add_argument("--every", type=positive_int, default=10, help="decisions between points")
    parser.add_argument(
        "--seconds", type=number(float, 0, 60, low_open=True), default=2.0, help="branch length, s"
    )
    args = parser.parse_args()
    torch.set_num_threads(1)
    settings = BranchSettings(args.seconds, args.every, args.points * args.every)
    env = make_env()
    try:
        n, branch_decisions = env.n, settings.decisions(env)
        wall, cpu = time.perf_counter(), time.process_time()
        result = branch_episode(env, args.seed, settings, actions=[n - 1] * settings.max_decisions)
        wall, cpu = time.perf_counter() - wall, time.process_time() - cpu
        points = result["points"]
        walls = np.array([[b["wall_s"] for b in p["branches"]] for p in points])
        cpus = np.array([[b["cpu_s"] for b in p["branches"]] for p in points])
        sim_s = branch_decisions * env.config.decision_every * SimConfig().control_period
        print(f"course seed {env.course.seed}, {len(points)} points x {n} models of {sim_s} s")
        print("| point | t s | " + " | ".join(env.model_names) + " |")
        print("|---|---|" + "---|" * n)
        for p in points:
            cells = [
                f"{OUTCOMES[b['outcome']]} {b['branch_progress_m']:.2f} m {b['wall_s']:.1f} s"
                for b in p["branches"]
            ]
            print(f"| {p['step']} | {p['time_s']:.1f} | " + " | ".join(cells) + " |")
        print(
            f"per branch: wall {walls.mean():.2f} s (max {walls.max():.2f}), CPU "
            f"{cpus.mean():.2f} s (max {cpus.max():.2f}), {cpus.mean() / sim_s:.2f} CPU s per "
            f"simulated s; this run's share of a core {cpu / wall:.2f}"
        )
        # the drift of a fast restore, on an exact line: M3 from the reset to the main
        # line's end
        env.reset(seed=args.seed)
        _drive(env, n - 1, settings.max_decisions)
        snap = env.snapshot()
        line = _drive(env, n - 1, branch_decisions)
        t0 = time.perf_counter()
        env.restore(snap, exact=False)
        fast_s = time.perf_counter() - t0
        fast = _drive(env, n - 1, branch_decisions)
        t0 = time.perf_counter()
        env.restore(snap)
        exact_s = time.perf_counter() - t0
        again = _drive(env, n - 1, branch_decisions)
        m = min(len(line), len(fast))
        gap = np.linalg.norm(line[:m] - fast[:m], axis=1)
        print(
            f"fast restore drift over {sim_s} s from t = {snap.time_s:.1f} s: max "
            f"{gap.max() * 1000:.2f} mm, at the end {gap[-1] * 1000:.2f} mm; exact restore "
            f"identical: {np.array_equal(line, again)}; restore wall: exact "
            f"{exact_s:.2f} s (re-simulates {snap.time_s:.1f} s), fast {fast_s:.3f} s"
        )
    finally:
        env.close()


if __name__ == "__main__":
    cli_main(main)
