"""PPO training throughput on the fast variant with 1 and 2 envs.

Run: ``python benchmarks/bench_train_selector.py [--timesteps 1024]``. Trains
PPO (the ``ado-gym train-selector`` defaults, no evaluation or checkpoints, so
only rollouts and updates are timed) for the same number of env steps with 1
env (in process) and 2 envs (subprocesses), and prints env steps per second and
the speed-up of 2 envs over 1. Process start-up (spawn, imports) is included:
it is part of what a user waits for.
"""

from __future__ import annotations

import argparse
import tempfile

from timing import cli_main

import ado_gym
from ado_gym.cli.options import positive_int
from ado_gym.training.train_selector import TrainConfig, train_selector


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--timesteps", type=positive_int, default=1024)
    parser.add_argument("--env", choices=ado_gym.ENV_IDS, default="ADOOffroadFast-v0")
    args = parser.parse_args()
    rows = []
    for n_envs in (1, 2):
        cfg = TrainConfig(
            algo="ppo",
            env_id=args.env,
            timesteps=args.timesteps,
            n_envs=n_envs,
            eval_freq=0,
            checkpoint_freq=0,
            progress_bar=False,
            hyperparams={"n_steps": 256 // n_envs},
        )
        with tempfile.TemporaryDirectory() as out:
            meta = train_selector(cfg, out)
        rows.append((n_envs, meta["timesteps"], meta["train_seconds"], meta["steps_per_second"]))
    base = rows[0][3]
    # SB3 collects whole rollouts (256 env steps here), so a run takes at least one
    print(
        f"PPO on {args.env}, {rows[0][1]} env steps per run (same process; "
        f"--timesteps {args.timesteps}, in whole rollouts of 256)\n"
    )
    print("| envs | env steps | seconds | env steps/s | speed-up vs 1 env |")
    print("|---:|---:|---:|---:|---:|")
    for n, steps, secs, sps in rows:
        print(f"| {n} | {steps} | {secs:.1f} | {sps:.2f} | {sps / base:.2f}x |")


if __name__ == "__main__":
    cli_main(main)
