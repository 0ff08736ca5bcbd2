"""The metric table: what an episode reports and what the tables and statistics show.

Two tables, one place:

- ``EPISODE_METRICS``: the keys of ``info["episode_metrics"]`` (both envs, and the logs'
  ``meta.metrics``), each computed from an ``EpisodeRecord`` the env fills;
- ``METRICS``: the columns of the summaries (``eval.metrics``), the markdown tables and
  the statistics (``eval.stats``): summary key, the episode metric it reads (source),
  column title, decimals and direction.

Readers look the tables up when they run (``by_key``, ``stat_metrics``), so a metric is
added here and nowhere else: an ``EPISODE_METRICS`` entry if it needs a new per-episode value,
and a ``Metric`` row if the tables show it (``docs/architecture.md``, Where a new piece is
added).
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable, Sequence

import numpy as np

from ado_gym.envs.observation import UNSCORED


@dataclasses.dataclass(frozen=True)
class EpisodeRecord:
    """What an env knows of an episode when it reports its metrics.

    Attributes:
        time_s: simulated time driven, s.
        errors: the active model's residual errors e of the steps that scored one.
        inference_ms: (cycles,) planning latency + ADO's overhead per control cycle, ms;
            or ``inference_total_ms`` and ``cycles`` (the log replay, which has per-step
            sums).
        cross_track_m: |cross-track error| after each step, m.
        outcome: why the episode ended (None while it goes on).
        episode_return: sum of the step rewards. decisions: env steps.
    """

    time_s: float
    errors: Sequence[float]
    cross_track_m: Sequence[float]
    outcome: str | None
    episode_return: float
    decisions: int
    inference_ms: Sequence[float] = ()
    inference_total_ms: float | None = None
    cycles: int | None = None

    def metrics(self) -> dict:
        """``info["episode_metrics"]``: every ``EPISODE_METRICS`` key, in order."""
        return {key: compute(self) for key, compute in EPISODE_METRICS.items()}


def _mean_or(values: Sequence[float], empty: float) -> float:
    return float(np.mean(values)) if len(values) else empty


def _inference_ms(r: EpisodeRecord) -> float:
    """Mean inference time per control cycle, ms (0 without a cycle)."""
    if r.inference_total_ms is None:
        return _mean_or(r.inference_ms, 0.0)
    return float(r.inference_total_ms / r.cycles) if r.cycles else 0.0


#: ``info["episode_metrics"]``'s keys, in the order the envs report them, and how each
#: comes from the ``EpisodeRecord``; an unscored error is ``UNSCORED`` (-1).
EPISODE_METRICS: dict[str, Callable[[EpisodeRecord], object]] = {
    "traversal_s": lambda r: r.time_s,
    "error_mean": lambda r: _mean_or(r.errors, UNSCORED),
    "error_var": lambda r: float(np.var(r.errors)) if len(r.errors) else UNSCORED,
    "inference_ms": _inference_ms,
    "cross_track_m": lambda r: _mean_or(r.cross_track_m, 0.0),
    "success": lambda r: r.outcome == "success",
    "outcome": lambda r: r.outcome,
    "return": lambda r: r.episode_return,
    "decisions": lambda r: r.decisions,
}


@dataclasses.dataclass(frozen=True)
class Metric:
    """One column of the summaries, tables and statistics.

    Attributes:
        key: the summary row's key (``key_ci`` holds its 95 % half-width).
        source: the ``EPISODE_METRICS`` key it is read from.
        title: the column title. digits: decimals in the markdown tables.
        higher_is_better: the direction ("better" in the statistics).
        statistics: whether ``eval.stats`` covers it (IQM, improvement, profiles).
        scored: a negative value is an unscored episode (NaN), not a value.
        successes_only: only episodes that reached the goal count (NaN otherwise).
    """

    key: str
    source: str
    title: str
    digits: int
    higher_is_better: bool
    statistics: bool = True
    scored: bool = False
    successes_only: bool = False

    def value(self, metrics: dict) -> float:
        """This metric of one episode's ``episode_metrics`` (NaN where it does not count)."""
        v = float(metrics[self.source])
        if (self.scored and v < 0) or (self.successes_only and not metrics["success"]):
            return math.nan
        return v


#: The paper's Table I columns and the return, in table order. The traversal time counts
#: in the statistics for the episodes that reached the goal only (a stuck robot's
#: episode ends early, and "faster" would reward it); success is left to the table's mean
#: (the IQM of 0/1 outcomes is not a rate).
METRICS = (
    Metric("traversal_s", "traversal_s", "traversal s", 1, False, statistics=False),
    Metric(
        "success_traversal_s",
        "traversal_s",
        "traversal s (successes)",
        1,
        False,
        successes_only=True,
    ),
    Metric("error", "error_mean", "error e", 3, False, scored=True),
    Metric("error_var", "error_var", "variance", 4, False, scored=True),
    Metric("inference_ms", "inference_ms", "inference ms/cycle", 1, False),
    Metric("success", "success", "success", 2, True, statistics=False),
    Metric("return", "return", "return", 1, True),
)


def by_key() -> dict[str, Metric]:
    """``METRICS`` by summary key, in table order."""
    return {m.key: m for m in METRICS}


def stat_metrics() -> tuple[tuple[str, bool], ...]:
    """(summary key, higher is better) of the ``METRICS`` the statistics cover."""
    return tuple((m.key, m.higher_is_better) for m in METRICS if m.statistics)
