"""Timing shared by the benchmarks: functions called in turn, so drift hits them alike.

This machine is a VM whose speed drifts by 10-20 % within a minute. Timing one
function for a while, then the next, folds that drift into their ratio;
calling them in turn, one call each per round, and taking the median of the
per-round ratios cancels it.

A call right after another function's runs on caches that function filled: M1's
2000 x 30 rollout is slower as the first call after an M3 rollout than as the third
of three in a row (``bench_models`` prints both), while M2's and M3's hardly change.
So the functions can be called in bursts: each turn calls one function ``burst``
times, the last call is the *warm* time (back to back: a lower bound on what the
function costs inside a larger loop) and the first the *first-call* time (after the
other functions).
"""

from __future__ import annotations

import argparse
import os
import statistics
import sys
import time
from collections.abc import Callable, Iterator

import torch


def interleaved_bursts_ms(
    fns: dict, repeats: int, *, burst: int = 3, warmup: int = 3, clock=time.perf_counter
) -> dict[str, list[list[float]]]:
    """ms per call of each function, in turns of ``burst`` calls each, ``repeats`` rounds:
    {name: [[ms of call 1, ..., call burst] for each round]}. ``clock``: seconds, e.g.
    ``time.process_time`` for the CPU time of the process (on a machine whose cores other
    jobs share, wall time also counts the waits for a core)."""
    if burst < 1:
        raise ValueError(f"burst must be >= 1, got {burst}")
    with torch.inference_mode():
        for fn in fns.values():
            for _ in range(warmup):
                fn()
        times: dict[str, list[list[float]]] = {name: [] for name in fns}
        for _ in range(repeats):
            for name, fn in fns.items():
                turn = []
                for _ in range(burst):
                    start = clock()
                    fn()
                    turn.append(1000 * (clock() - start))
                times[name].append(turn)
    return times


def interleaved_ms(fns: dict, repeats: int, *, warmup: int = 3) -> dict[str, list[float]]:
    """ms per call of each function, calling them in turn ``repeats`` times: {name: [ms]}."""
    bursts = interleaved_bursts_ms(fns, repeats, burst=1, warmup=warmup)
    return {name: [turn[0] for turn in turns] for name, turns in bursts.items()}


def first_and_warm(
    bursts: dict[str, list[list[float]]],
) -> tuple[dict[str, list[float]], dict[str, list[float]]]:
    """``interleaved_bursts_ms``'s result split into first-call and warm (last-call) ms."""
    return (
        {name: [turn[0] for turn in turns] for name, turns in bursts.items()},
        {name: [turn[-1] for turn in turns] for name, turns in bursts.items()},
    )


def paired_ratio(numerator: list[float], denominator: list[float]) -> float:
    """Median over rounds of ``numerator[i] / denominator[i]``."""
    return statistics.median(a / b for a, b in zip(numerator, denominator, strict=True))


def add_run_options(parser: argparse.ArgumentParser, repeats: int, calls: str) -> None:
    """The options of a benchmark that times ``calls`` in bursts and may repeat the whole
    measurement: --repeats, --burst, --runs, --interval (check with ``parse_run_options``)."""
    parser.add_argument("--repeats", type=int, default=repeats)
    parser.add_argument(
        "--burst", type=int, default=3, help=f"{calls} per round; the last one is timed warm"
    )
    parser.add_argument(
        "--runs",
        type=int,
        default=1,
        help="repeat the whole measurement; > 1 adds a table of the goals over the runs",
    )
    parser.add_argument("--interval", type=float, default=0.0, help="seconds to wait between runs")


def parse_run_options(parser: argparse.ArgumentParser) -> argparse.Namespace:
    """``parser.parse_args()``, exiting with a usage error on a bad run option."""
    args = parser.parse_args()
    if args.repeats < 1 or args.burst < 1 or args.runs < 1 or args.interval < 0:
        parser.error("--repeats, --burst and --runs must be >= 1 and --interval >= 0")
    return args


def spaced_runs(measure: Callable[[], object], runs: int, interval: float) -> Iterator:
    """``measure()`` ``runs`` times, ``interval`` seconds apart: yields each result."""
    for run in range(runs):
        if run:
            time.sleep(interval)
        yield measure()


def spread(values: list[float], digits: int = 2) -> str:
    """'min / median / max' of ``values``."""
    return " / ".join(
        f"{v:.{digits}f}" for v in (min(values), statistics.median(values), max(values))
    )


def cli_main(main: Callable[[], object]) -> None:
    """Run a benchmark's ``main`` so that a library error (an ``AdoGymError``: a bad file,
    setting or value the package refused) ends in one line, ``SCRIPT: error: ...``, with
    exit status 2 (128 + the signal for an interrupted run), as a bad option does."""
    from ado_gym.errors import AdoGymError

    try:
        main()
    except AdoGymError as exc:
        sys.stderr.write(f"{os.path.basename(sys.argv[0])}: error: {exc}\n")
        sys.exit(getattr(exc, "exit_code", 2))
