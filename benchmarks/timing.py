"""Timing shared by the benchmarks: functions called in turn, so drift hits them alike.

This machine is a VM whose speed drifts by 10-20 % within a minute. Timing one
function for a while, then the next, folds that drift into their ratio;
calling them in turn, one call each per round, and taking the median of the
per-round ratios cancels it.
"""

from __future__ import annotations

import statistics
import time

import torch


def interleaved_ms(fns: dict, repeats: int, warmup: int = 3) -> dict[str, list[float]]:
    """ms per call of each function, calling them in turn ``repeats`` times: {name: [ms]}."""
    with torch.inference_mode():
        for fn in fns.values():
            for _ in range(warmup):
                fn()
        times: dict[str, list[float]] = {name: [] for name in fns}
        for _ in range(repeats):
            for name, fn in fns.items():
                start = time.perf_counter()
                fn()
                times[name].append(1000 * (time.perf_counter() - start))
    return times


def paired_ratio(numerator: list[float], denominator: list[float]) -> float:
    """Median over rounds of ``numerator[i] / denominator[i]``."""
    return statistics.median(a / b for a, b in zip(numerator, denominator, strict=True))
