"""The fused rollouts (``dynamics/fused.py``) against the eager ones, all in one process.

Run: ``python benchmarks/bench_fused.py [--repeats 20] [--burst 3] [--clock cpu]
[--skip-reference] [--skip-episode | --episode-only] [--episode-id ADOOffroad-v0]
[--seed 0]``. Four tables, each pairing
measurements taken in the same run (``numerics.FAST_ROLLOUTS`` switched at run time):

1. Rollouts at the paper size (K = 2000, H = 30): eager and fused warm medians, the fused
   speed-up (median of the per-round ratios), and for M2 and M3 a *GEMM chain*: the head's
   own layer products (``torch.mm`` of each layer's weight on (in, K) rows, ReLU in place)
   30 times, the arithmetic a rollout cannot avoid. "/ GEMMs" is the
   rollout over that chain (median of per-round ratios).
2. One MPPI call at the paper preset, fused and eager, against pytorch_mppi driving the
   same model one step per call (fused; ``bench_mppi`` has the method).
3. One episode of a fixed model (default M3, action 2) on ``--episode-id`` from
   ``--seed``, eager first, then fused: wall seconds, decisions, outcome and the end
   distance along the path. The env charges the robot the model's latency from its latency
   profile, not this CPU's, so only the rollouts' last bits can change the outcome.
4. The first fused rollout of the process per model (numba loads its cached compiled
   kernels, or compiles them after an install), against the warm median.

The variants alternate in bursts (``timing.py``), so the machine's drift hits them alike;
the milliseconds follow the machine's load, the ratios much less. ``--clock cpu`` times the
process's CPU time instead of wall time (for a machine whose cores other jobs share; with
one torch thread it is the work of the call, without the waits for a core).
"""

from __future__ import annotations

import argparse
import contextlib
import statistics
import time

import timing
import torch

from ado_gym import numerics
from ado_gym.dynamics import fused
from ado_gym.dynamics.library import load_library
from ado_gym.dynamics.sequential import linear_layers
from ado_gym.dynamics.terrain_map import TerrainMap
from ado_gym.planning.costs import PathCost
from ado_gym.planning.mppi import MPPI, PRESETS
from ado_gym.terrain.courses import make_course

K, H = 2000, 30


@contextlib.contextmanager
def fast_rollouts(on: bool):
    """The fused rollouts on (``on``) or off for the block, the switch restored after."""
    saved, numerics.FAST_ROLLOUTS = numerics.FAST_ROLLOUTS, on
    try:
        yield
    finally:
        numerics.FAST_ROLLOUTS = saved


def _switched(fast: bool, fn):
    """``fn`` run with the fused rollouts on (``fast``) or off."""

    def call():
        with fast_rollouts(fast):
            return fn()

    return call


def gemm_chain(model, k: int, h: int):
    """A function running the head's layer products h times: each layer's weight (out, in)
    times (in, k) rows, ReLU in place between them (the arithmetic a rollout cannot avoid),
    or None for a model without a head."""
    net = getattr(getattr(model, "head", None), "net", None)
    if net is None:
        net = getattr(getattr(model, "mlp", None), "net", None)
    if net is None:
        return None
    weights = [w.detach().contiguous() for w, _ in linear_layers(net)]
    rows = torch.rand(weights[0].shape[1], k, generator=torch.Generator().manual_seed(0))
    hidden = [torch.empty(w.shape[0], k) for w in weights]

    def run():
        for _ in range(h):
            x = torch.mm(weights[0], rows, out=hidden[0])
            for w, out in zip(weights[1:], hidden[1:], strict=True):
                x = torch.mm(w, x.relu_(), out=out)

    return run


def rollout_setting(clock_name: str):
    """(terrain, x0 (K, 12), controls (K, H, 2), clock) the rollout tables time, the testbed
    and a seeded control draw; prints the run's header (torch, threads, size, clock)."""
    terrain = TerrainMap.from_course(make_course("testbed"))
    x0 = torch.zeros(K, 12)
    x0[:, 0], x0[:, 1], x0[:, 6] = -3.0, -3.0, 1.0
    u = torch.rand(K, H, 2, generator=torch.Generator().manual_seed(0)) * 2 - 1
    clock = time.process_time if clock_name == "cpu" else time.perf_counter
    print(
        f"torch {torch.__version__}, {torch.get_num_threads()} threads, K x H = {K} x {H}, "
        f"{clock_name} clock\n"
    )
    return terrain, x0, u, clock


def first_calls(library, terrain, x0, u) -> dict[str, float]:
    """ms of each model's first fused rollout in this process (run before anything else)."""
    out = {}
    with fast_rollouts(True), torch.inference_mode():
        for model in library:
            start = time.perf_counter()
            model.rollout(x0, u, terrain)
            out[model.name] = 1000 * (time.perf_counter() - start)
    return out


def rollouts(library, terrain, x0, u, repeats: int, burst: int, clock) -> dict[str, dict]:
    """Per model: eager and fused warm medians, speed-up, GEMM-chain ms and ratios."""
    out = {}
    for model in library:
        fns = {
            "eager": _switched(False, lambda m=model: m.rollout(x0, u, terrain)),
            "fused": _switched(True, lambda m=model: m.rollout(x0, u, terrain)),
        }
        chain = gemm_chain(model, K, H)
        if chain is not None:
            fns["gemms"] = chain
        _, warm = timing.first_and_warm(
            timing.interleaved_bursts_ms(fns, repeats, burst=burst, clock=clock)
        )
        row = {name: statistics.median(ms) for name, ms in warm.items()}
        row["speedup"] = timing.paired_ratio(warm["eager"], warm["fused"])
        if chain is not None:
            row["eager/gemms"] = timing.paired_ratio(warm["eager"], warm["gemms"])
            row["fused/gemms"] = timing.paired_ratio(warm["fused"], warm["gemms"])
        out[model.name] = row
    return out


def mppi_calls(library, repeats: int, burst: int, reference: bool, clock) -> dict[str, dict]:
    """Per model: one paper-preset MPPI call fused and eager, and pytorch_mppi's (fused)."""
    from bench_mppi import pytorch_mppi_planner

    course = make_course("testbed")
    terrain = TerrainMap.from_course(course)
    cost = PathCost.for_course(course, terrain)
    state = torch.zeros(12)
    state[0], state[1], state[6] = course.start[0], course.start[1], 0.5
    cfg = PRESETS["paper"]()
    out = {}
    for model in library:
        planners = {"eager": MPPI(cfg), "fused": MPPI(cfg)}
        fns = {
            name: _switched(name == "fused", lambda p=p, m=model: p.plan(state, m, terrain, cost))
            for name, p in planners.items()
        }
        if reference:
            theirs = pytorch_mppi_planner(model, terrain, cost, cfg)
            fns["pytorch_mppi"] = _switched(True, lambda t=theirs: t.command(state))
        _, warm = timing.first_and_warm(
            timing.interleaved_bursts_ms(fns, repeats, burst=burst, clock=clock)
        )
        row = {name: statistics.median(ms) for name, ms in warm.items()}
        row["speedup"] = timing.paired_ratio(warm["eager"], warm["fused"])
        if reference:
            row["vs pytorch_mppi"] = timing.paired_ratio(warm["pytorch_mppi"], warm["fused"])
            row["eager vs pytorch_mppi"] = timing.paired_ratio(warm["pytorch_mppi"], warm["eager"])
        out[model.name] = row
    return out


def drive(env, action: int, seed: int) -> tuple[int, dict, str]:
    """Reset ``env`` to ``seed`` and step the fixed ``action`` to the episode's end:
    (decisions, the last info, outcome: the info's, or ``truncated``)."""
    env.reset(seed=seed)
    decisions, info = 0, {}
    while True:
        _, _, term, trunc, info = env.step(action)
        decisions += 1
        if term or trunc:
            return decisions, info, info.get("outcome") or ("truncated" if trunc else "")


def episode(env_id: str, action: int, seed: int, fast: bool, clock) -> dict:
    """One episode of the fixed ``action`` from ``seed``: seconds on ``clock`` (from the
    reset), decisions, outcome."""
    import gymnasium as gym

    import ado_gym  # noqa: F401 - registers the ids

    with fast_rollouts(fast):
        env = gym.make(env_id)
        try:
            start = clock()
            decisions, info, outcome = drive(env, action, seed)
            seconds = clock() - start
        finally:
            env.close()
    metrics = info.get("episode_metrics", {})
    return {
        "seconds": seconds,
        "decisions": decisions,
        "outcome": outcome,
        "progress_m": info.get("progress_m", float("nan")),
        "traversal_s": metrics.get("traversal_s", float("nan")),
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    timing.add_run_options(parser, repeats=20, calls="calls per variant")
    parser.add_argument("--skip-reference", action="store_true", help="no pytorch_mppi")
    parser.add_argument("--clock", choices=("wall", "cpu"), default="wall")
    parser.add_argument("--skip-episode", action="store_true", help="no episode table")
    parser.add_argument("--episode-only", action="store_true", help="only the episode table")
    parser.add_argument(
        "--paths",
        choices=("both", "eager", "fused"),
        default="both",
        help="the episode's paths (one each: for two processes side by side, with --clock cpu)",
    )
    parser.add_argument("--episode-id", default="ADOOffroad-v0")
    parser.add_argument("--action", type=int, default=2, help="fixed model index (2 = M3)")
    parser.add_argument("--seed", type=int, default=0)
    args = timing.parse_run_options(parser)
    if not fused.HAVE_NUMBA:
        parser.error("numba is not installed: there are no fused rollouts to measure")
    library = load_library()
    terrain, x0, u, clock = rollout_setting(args.clock)
    if not args.episode_only:
        firsts = first_calls(library, terrain, x0, u)
        tables(library, terrain, x0, u, firsts, args, clock)
    if not args.skip_episode:
        episodes(args, clock)


def tables(library, terrain, x0, u, firsts, args, clock) -> None:
    """Tables 1, 2 and 4."""

    rows = rollouts(library, terrain, x0, u, args.repeats, args.burst, clock)
    print(
        "| model | eager ms | fused ms | speed-up | GEMM chain ms | eager / GEMMs | fused / GEMMs |"
    )
    print("|---|---:|---:|---:|---:|---:|---:|")
    for name, r in rows.items():
        gem = [f"{r[c]:.2f}" if c in r else "-" for c in ("gemms", "eager/gemms", "fused/gemms")]
        print(
            f"| {name} | {r['eager']:.2f} | {r['fused']:.2f} | {r['speedup']:.2f}x | "
            f"{gem[0]} | {gem[1]} | {gem[2]} |"
        )

    calls = mppi_calls(library, args.repeats, args.burst, not args.skip_reference, clock)
    print("\n| model | MPPI eager ms | MPPI fused ms | speed-up | pytorch_mppi ms | "
          "fused vs pytorch_mppi | eager vs pytorch_mppi |")  # fmt: skip
    print("|---|---:|---:|---:|---:|---:|---:|")
    for name, r in calls.items():
        ref = [
            f"{r[c]:.2f}" if c in r else "-"
            for c in ("pytorch_mppi", "vs pytorch_mppi", "eager vs pytorch_mppi")
        ]
        print(
            f"| {name} | {r['eager']:.1f} | {r['fused']:.1f} | {r['speedup']:.2f}x | "
            f"{ref[0]} | {ref[1]} | {ref[2]} |"
        )

    print("\n| model | first fused rollout of the process, ms | warm fused ms |")
    print("|---|---:|---:|")
    for name, ms in firsts.items():
        print(f"| {name} | {ms:.1f} | {rows[name]['fused']:.2f} |")


def episodes(args, clock) -> None:
    """Table 3: the episode, eager then fused."""
    print(
        f"\n| {args.episode_id}, action {args.action}, seed {args.seed} | {args.clock} s | "
        "decisions | outcome | progress m | traversal s |"
    )
    print("|---|---:|---:|---|---:|---:|")
    results = {}
    for fast in {"both": (False, True), "eager": (False,), "fused": (True,)}[args.paths]:
        e = results[fast] = episode(args.episode_id, args.action, args.seed, fast, clock)
        print(
            f"| {'fused' if fast else 'eager'} | {e['seconds']:.1f} | {e['decisions']} | "
            f"{e['outcome']} | {e['progress_m']:.2f} | {e['traversal_s']:.2f} |"
        )
    if len(results) == 2:
        ratio = results[False]["seconds"] / results[True]["seconds"]
        print(f"\nEpisode {args.clock} seconds, eager / fused: {ratio:.2f}x")


if __name__ == "__main__":
    main()
