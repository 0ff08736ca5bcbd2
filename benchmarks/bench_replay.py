"""Log-replay env throughput: steps per second on one core, and against the online env.

Run: ``OMP_NUM_THREADS=1 python benchmarks/bench_replay.py [--rounds 10]``. Each round
times ``--replay-steps`` random-action steps of the replay env (``gym.make`` with its
default wrappers, resets included) and ``--online-steps`` steps of the online env that
recorded its dataset (the dataset's ``env_id``), one after the other in this process;
the ratio of their steps per second is taken per round and the median printed, so the
machine's drift cancels (``timing.py``). Also printed: the replay env's median steps/s
(goal: >= 10,000 on one core) and the unwrapped env's.
"""

from __future__ import annotations

import argparse
import statistics
import time

import gymnasium as gym
import numpy as np
import torch
from timing import cli_main

import ado_gym
from ado_gym.cli.options import existing_file, positive_int


def steps_per_second(env, steps: int, rng: np.random.Generator, n: int) -> float:
    """Steps/s of ``steps`` random-action steps of ``env`` (resetting at episode ends)."""
    actions = [int(a) for a in rng.integers(n, size=steps)]
    start = time.perf_counter()
    for a in actions:
        _, _, term, trunc, _ = env.step(a)
        if term or trunc:
            env.reset()
    return steps / (time.perf_counter() - start)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument(
        "--env",
        choices=ado_gym.REPLAY_ENV_IDS,
        default=ado_gym.REPLAY_ENV_IDS[0],
        help="replay env id",
    )
    parser.add_argument(
        "--dataset", type=existing_file, default=None, help="dataset (default: the env's)"
    )
    parser.add_argument("--rounds", type=positive_int, default=10)
    parser.add_argument("--replay-steps", type=positive_int, default=5000)
    parser.add_argument("--online-steps", type=positive_int, default=3)
    args = parser.parse_args()
    torch.set_num_threads(1)
    kwargs = {} if args.dataset is None else {"dataset": args.dataset}
    replay = gym.make(args.env, **kwargs)
    online_id = replay.unwrapped.data.block["env_id"]
    online = gym.make(online_id, **replay.unwrapped.data.block["env_kwargs"])
    n = replay.unwrapped.n
    rng = np.random.default_rng(0)
    for env in (replay, replay.unwrapped, online):
        env.reset(seed=0)
        steps_per_second(env, 2, rng, n)  # warm-up
    rep, raw, onl = [], [], []
    for _ in range(args.rounds):
        rep.append(steps_per_second(replay, args.replay_steps, rng, n))
        raw.append(steps_per_second(replay.unwrapped, args.replay_steps, rng, n))
        onl.append(steps_per_second(online, args.online_steps, rng, n))
    ratios = [r / o for r, o in zip(rep, onl, strict=True)]
    print(f"| env | steps/s (median of {args.rounds} rounds) |")
    print("|---|---:|")
    print(f"| {args.env} (gym.make) | {statistics.median(rep):,.0f} |")
    print(f"| {args.env} (unwrapped) | {statistics.median(raw):,.0f} |")
    print(f"| {online_id} | {statistics.median(onl):.1f} |")
    print(f"\nreplay / online: {statistics.median(ratios):,.0f}x (median of per-round ratios)")


if __name__ == "__main__":
    cli_main(main)
