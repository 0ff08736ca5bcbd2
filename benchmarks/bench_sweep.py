"""Speed of the offline (alpha, beta, gamma) sweep: vectorised grid against a plain loop.

Run: ``python benchmarks/bench_sweep.py [--log PATH.npz] [--loop-configs 300]``.
Without ``--log`` it builds a seeded synthetic 60 s log (600 decisions at 10 Hz, 3
models, 5 terrain clusters; M1 poor on rough clusters, M3 good everywhere but
expensive). For each mode it times ``sweep`` over the paper's full Table III grid
(316,231 configurations) and ``sweep_loop`` (one ``ADOSelector`` per configuration,
one observation at a time) on a random subsample of the grid, checks that the two
agree there, and prints a markdown table with the speed ratio (goal >= 100x).
"""

from __future__ import annotations

import argparse
import time

import numpy as np
from timing import cli_main

from ado_gym.cli.options import existing_file, number
from ado_gym.eval.logs import read_log
from ado_gym.eval.sweep import TABLE3_GRID, as_configs, sweep, sweep_loop

LATENCY_MS = np.array([5.948, 17.77, 34.812])  # orchestration/profile.json medians
#: Mean error e per model (rows M1, M2, M3) and terrain cluster (columns).
ERROR_MEAN = np.array(
    [
        [0.04, 0.35, 0.08, 0.50, 0.06],
        [0.035, 0.18, 0.06, 0.25, 0.05],
        [0.03, 0.06, 0.04, 0.07, 0.035],
    ]
)


def synthetic_log(seed: int = 0, steps: int = 600, period_s: float = 0.1) -> dict:
    """A plausible episode log (the keys ``ado_gym.eval.sweep`` reads, float32 obs).

    Terrain changes every 3-10 s; ``terrain_ahead`` looks 0.3 s ahead. Competence is an
    exponential average of the errors seen so far (global, and per cluster weighted by
    ``terrain_now`` starting from a prior learnt on a previous run), as the env's
    competence map would estimate it.
    """
    rng = np.random.default_rng(seed)
    n, K = ERROR_MEAN.shape
    cluster = np.empty(steps, np.int64)
    t = 0
    while t < steps:
        run = int(rng.integers(30, 101))
        cluster[t : t + run] = rng.integers(K)
        t += run
    p_now = np.full((steps, K), 0.15 / (K - 1))
    p_now[np.arange(steps), cluster] = 0.85
    ahead = np.minimum(np.arange(steps) + int(round(0.3 / period_s)), steps - 1)
    p_ahead = p_now[ahead]
    errors = ERROR_MEAN[:, cluster].T * rng.lognormal(0.0, 0.25, (steps, n))
    errors[:5, 1:] = -1.0  # inactive models are scored later
    errors[0, 0] = -1.0
    E = np.full(n, 0.1)
    V = np.full(n, 0.001)
    E_k = ERROR_MEAN.copy()  # a prior learnt on a previous run
    V_k = np.full((n, K), 0.001)
    competence = np.empty((steps, 3 * n), np.float32)
    cmap = np.empty((steps, 2 * n * K), np.float32)
    for t in range(steps):
        C = LATENCY_MS / 20.0 * (1 + 0.02 * rng.standard_normal(n))
        competence[t] = np.concatenate([E, V, np.maximum(C, 0)])
        cmap[t] = np.concatenate([E_k.ravel(), V_k.ravel()])
        scored = errors[t] >= 0  # what was learnt after step t
        d = errors[t] - E
        E = np.where(scored, E + 0.3 * d, E)
        V = np.where(scored, 0.7 * (V + 0.3 * d * d), V)
        w = 0.3 * p_now[t][None, :] * scored[:, None]
        dk = errors[t][:, None] - E_k
        E_k = E_k + w * dk
        V_k = (1 - w) * (V_k + w * dk * dk)
    return {
        "competence": competence,
        "competence_map": cmap,
        "terrain_now": p_now.astype(np.float32),
        "terrain_ahead": p_ahead.astype(np.float32),
        "action": np.zeros(steps, np.int64),
        "errors": errors,
        "overhead_ms": 2.3 + 0.3 * rng.random(steps),
        "model_latency_ms": LATENCY_MS,
        "terrain_class": cluster,
        "time_s": np.arange(steps) * period_s,
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument(
        "--log", type=existing_file, help="a recorded episode log (.npz) instead of synthetic"
    )
    parser.add_argument(
        "--loop-configs",
        type=number(int, 1, len(as_configs(TABLE3_GRID))),
        default=300,
        help="configurations the plain loop runs (random subsample)",
    )
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()
    if args.log:
        log, _ = read_log(args.log)  # checked: a damaged or foreign file is one line
        source = args.log
    else:
        log = synthetic_log(args.seed)
        source = f"synthetic 60 s, seed {args.seed}"
    configs = as_configs(TABLE3_GRID)
    rng = np.random.default_rng(args.seed)
    subsample = np.sort(rng.choice(len(configs), args.loop_configs, replace=False))
    rows, results = [], {}
    for mode in ("reactive", "proactive"):
        start = time.perf_counter()
        res = sweep(log, mode)
        fast_s = time.perf_counter() - start
        start = time.perf_counter()
        ref = sweep_loop(log, mode, configs[subsample])
        loop_s = time.perf_counter() - start
        equal = all(
            np.allclose(getattr(res, k)[subsample], getattr(ref, k), rtol=1e-9, atol=1e-12)
            for k in ("error", "inference_ms", "switch_rate")
        )
        fast_rate, loop_rate = len(res) / fast_s, len(subsample) / loop_s
        rows.append(
            (
                mode,
                len(res),
                res.steps,
                fast_s,
                fast_rate,
                len(subsample),
                loop_s,
                loop_rate,
                fast_rate / loop_rate,
                res.exact_checks,
                equal,
            )
        )
        results[mode] = res
    print(f"log: {source}")
    print()
    print(
        "| mode | configs | steps | vectorised s | configs/s | loop configs | loop s | "
        "loop configs/s | speed ratio | exact re-checks | equal to loop |"
    )
    print("|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---|")
    for r in rows:
        print(
            f"| {r[0]} | {r[1]:,} | {r[2]} | {r[3]:.2f} | {r[4]:,.0f} | {r[5]} | "
            f"{r[6]:.2f} | {r[7]:,.1f} | {r[8]:,.0f}x | {r[9]:,} | "
            f"{'yes' if r[10] else 'NO'} |"
        )
    print()
    names = list(next(iter(results.values())).endpoints)
    print(
        "| mode | front points | knee (alpha, beta, gamma) | knee error / ms | "
        + " | ".join(f"{name} alone error / ms" for name in names)
        + " | oracle error / ms |"
    )
    print("|---|---:|---|---|" + "---|" * len(names) + "---|")
    for mode, res in results.items():
        k = res.point(res.knee())
        refs = [*res.endpoints.values(), res.oracle]
        print(
            f"| {mode} | {res.front().size} | ({k['alpha']:g}, {k['beta']:g}, "
            f"{k['gamma']:g}) | {k['error']:.4f} / {k['inference_ms']:.2f} | "
            + " | ".join(f"{e.error:.4f} / {e.inference_ms:.2f}" for e in refs)
            + " |"
        )


if __name__ == "__main__":
    cli_main(main)
