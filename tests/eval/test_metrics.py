"""Metrics and the hard-stretch reduction on hand-made logs."""

import math

import numpy as np
import pytest

from ado_gym.eval.adapt import hard_stretch, stretch_metrics
from ado_gym.eval.logs import LogError, read_log, write_log
from ado_gym.eval.metrics import format_table, mean_ci, summarize


def hand_log(T=6, n=3, K=5):
    """Six decisions: errors known, the robot goes from 0 to 5 m, one switch at step 3."""
    errors = np.tile([0.4, 0.2, 0.1], (T, 1))
    errors[0] = -1.0  # nothing scored yet
    action = np.array([0, 0, 0, 2, 2, 2])
    arrays = {
        "competence": np.zeros((T, 3 * n), np.float32),
        "competence_map": np.zeros((T, 2 * n * K), np.float32),
        "terrain_now": np.full((T, K), 0.2, np.float32),
        "terrain_ahead": np.full((T, K), 0.2, np.float32),
        "vehicle": np.zeros((T, 8), np.float32),
        "action": action,
        "errors": errors,
        "reward": np.ones(T),
        "latency_ms": np.where(action == 0, 2.7, 17.4),
        "overhead_ms": np.full(T, 3.0),
        "terrain_class": np.zeros(T, int),
        "progress_m": np.arange(T, dtype=float),
        "time_s": 0.5 * np.arange(T, dtype=float),
        "states": np.zeros((T * 2, 12), np.float32),
        "controls": np.zeros((T * 2, 2), np.float32),
        "cycle_model": np.repeat(action, 2),
        "model_latency_ms": np.array([2.7, 12.5, 17.4]),
        "model_names": np.array(["M1", "M2", "M3"]),
    }
    meta = {
        "selector": "x",
        "seed": 0,
        "course": "testbed",
        "metrics": {
            "traversal_s": 3.0,
            "error_mean": 0.25,
            "error_var": 0.0225,
            "inference_ms": 13.0,
            "success": True,
            "outcome": "success",
            "return": 6.0,
        },
    }
    return arrays, meta


def test_mean_ci_matches_the_t_interval():
    m, h = mean_ci([1.0, 2.0, 3.0])
    assert m == 2.0
    assert h == pytest.approx(4.302653 * 1.0 / math.sqrt(3), rel=1e-5)  # t(0.975, 2) * s / sqrt n
    assert math.isnan(mean_ci([5.0])[1])
    assert math.isnan(mean_ci([])[0])


def test_stretch_metrics_on_a_hand_made_log():
    arrays, meta = hand_log()
    m = stretch_metrics(arrays, meta, (2.0, 4.0))  # steps 2, 3, 4: M1, M3, M3
    assert m["error"] == pytest.approx((0.4 + 0.1 + 0.1) / 3)
    assert m["inference_ms"] == pytest.approx((2.7 + 17.4 + 17.4) / 3 + 3.0)
    assert m["stretch_s"] == pytest.approx(1.5)  # from the end of step 1 to the end of step 4
    assert m["switches"] == 1
    # the unscored first step never counts
    assert stretch_metrics(arrays, meta, (0.0, 1.0))["error"] == pytest.approx(0.4)


def test_summary_and_table():
    _, meta = hand_log()
    meta2 = {
        **meta,
        "metrics": {
            **meta["metrics"],
            "error_mean": 0.35,
            "success": False,
            "outcome": "rollover",
            "traversal_s": 1.0,
        },
    }
    row = summarize("x", [meta, meta2])
    assert row["error"] == pytest.approx(0.30)
    assert row["traversal_s"] == pytest.approx(2.0)  # every episode
    assert row["success_traversal_s"] == pytest.approx(3.0)  # only the one that got there
    assert row["success"] == pytest.approx(0.5)
    assert row["outcomes"] == {"success": 1, "rollover": 1}
    row["model_share"] = [0.5, 0.0, 0.5]
    table = format_table([row])
    assert "| x | 2 |" in table and "0.300 ±" in table and "50% / 0% / 50%" in table
    assert "| 1 rollover, 1 success |" in table


def test_log_round_trip_and_corruption(tmp_path):
    arrays, meta = hand_log()
    path = str(tmp_path / "a.npz")
    write_log(path, arrays, meta)
    back, meta_back = read_log(path)
    assert meta_back == meta
    np.testing.assert_array_equal(back["errors"], arrays["errors"])
    assert list(back["model_names"]) == ["M1", "M2", "M3"]
    with open(path, "r+b") as fh:  # tear the file
        fh.truncate(100)
    with pytest.raises(LogError, match="a.npz"):
        read_log(path)
    incomplete = {k: v for k, v in arrays.items() if k != "errors"}
    write_log(path, incomplete, meta)
    with pytest.raises(LogError, match="incomplete"):
        read_log(path)


def test_hard_stretch_of_the_testbed_is_the_rocky_hill():
    from ado_gym.terrain.courses import make_course

    s0, s1 = hard_stretch(make_course("testbed"))
    assert 9.0 < s0 < 10.5 and 12.8 < s1 < 14.0
    with pytest.raises(ValueError, match="no rock"):
        hard_stretch(make_course("flat"))
