"""One metric table (``envs.episode_metrics``): a metric added there is reported by the env,
summarised, tabled and covered by the statistics, with nothing else changed."""

import gymnasium as gym
import numpy as np
import pytest

import ado_gym  # noqa: F401  (registers the env ids)
from ado_gym.envs import episode_metrics as table
from ado_gym.envs.episode_metrics import EpisodeRecord, Metric
from ado_gym.envs.observation import UNSCORED
from ado_gym.eval.metrics import episode_values, format_table, summarize
from ado_gym.eval.stats import format_stats, statistics

WORST = Metric("worst_cross_track_m", "worst_cross_track_m", "worst cross-track m", 3, False)


@pytest.fixture
def worst_cross_track(monkeypatch):
    """A new metric, added the way the table's docstring says: one episode metric and one
    table row."""
    monkeypatch.setitem(
        table.EPISODE_METRICS,
        "worst_cross_track_m",
        lambda r: float(np.max(r.cross_track_m)) if len(r.cross_track_m) else 0.0,
    )
    monkeypatch.setattr(table, "METRICS", (*table.METRICS, WORST))


def test_the_record_gives_every_episode_metric_in_order():
    record = EpisodeRecord(
        time_s=4.0,
        errors=[0.1, 0.3],
        cross_track_m=[0.2, 0.4],
        outcome="stuck",
        episode_return=-2.5,
        decisions=2,
        inference_ms=[3.0, 5.0, 7.0],
    )
    assert record.metrics() == {
        "traversal_s": 4.0,
        "error_mean": pytest.approx(0.2),
        "error_var": pytest.approx(0.01),
        "inference_ms": 5.0,
        "cross_track_m": pytest.approx(0.3),
        "success": False,
        "outcome": "stuck",
        "return": -2.5,
        "decisions": 2,
    }
    # the log replay's per-step sums, and an episode that scored nothing yet
    summed = EpisodeRecord(0.0, [], [], None, 0.0, 0, inference_total_ms=30.0, cycles=4)
    assert summed.metrics()["inference_ms"] == 7.5
    assert summed.metrics()["error_mean"] == summed.metrics()["error_var"] == UNSCORED
    values = episode_values({**record.metrics(), "error_mean": UNSCORED})
    assert np.isnan(values["error"]) and np.isnan(values["success_traversal_s"])
    assert values["traversal_s"] == 4.0 and values["error_var"] == pytest.approx(0.01)


def test_a_metric_added_to_the_table_reaches_the_env_the_tables_and_the_statistics(
    worst_cross_track,
):
    env = gym.make("ADOOffroadFast-v0", planner="lite", latency="zero", max_seconds=1.0)
    try:
        env.reset(seed=0)
        done = False
        while not done:
            _, _, terminated, truncated, info = env.step(0)
            done = terminated or truncated
    finally:
        env.close()
    metrics = info["episode_metrics"]
    assert list(metrics) == list(table.EPISODE_METRICS)
    assert metrics["worst_cross_track_m"] >= metrics["cross_track_m"] > 0
    metas = [
        {"seed": s, "metrics": {**metrics, "worst_cross_track_m": w, "return": r}}
        for s, (w, r) in enumerate([(0.1, 1.0), (0.3, 2.0), (0.2, 0.0), (0.4, 1.5)])
    ]
    row = summarize("x", metas)
    assert row["worst_cross_track_m"] == pytest.approx(0.25) and row["worst_cross_track_m_ci"] > 0
    head, _, line = format_table([row]).splitlines()
    assert head.split(" | ")[-3] == "worst cross-track m"
    assert " 0.250 ± " in line  # its three decimals
    doc = statistics({"x": metas, "y": metas[:2]}, reference="x", reps=50)
    assert ["worst_cross_track_m", False] in doc["metrics"]
    assert doc["iqm"]["y"]["worst_cross_track_m"]["episodes"] == 2
    assert "worst cross-track m ↓" in format_stats(doc)
