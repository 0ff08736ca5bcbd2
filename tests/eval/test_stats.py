"""The rliable statistics: the fast estimators equal rliable's, direction, determinism."""

import json
import os

import numpy as np
import pytest
from rliable import library, metrics

from ado_gym.eval import stats


def _meta(seed, traversal, error, inference, ret, success=True):
    return {
        "seed": seed,
        "metrics": {
            "traversal_s": traversal,
            "error_mean": error,
            "error_var": error / 10,
            "inference_ms": inference,
            "success": success,
            "return": ret,
            "outcome": "success" if success else "stuck",
        },
    }


def _runs(rng):
    """Three selectors over 10 seeds: "good" has lower errors and a higher return than
    "ado-reactive"; "same" is drawn like the reference."""
    out = {}
    for name, shift in (("ado-reactive", 0.0), ("good", -0.3), ("same", 0.0)):
        out[name] = []
        for s in range(10):
            error = 0.5 + shift + 0.05 * rng.normal()
            out[name].append(_meta(s, 30 + rng.normal(), error, 10.0, -10 * shift + rng.normal()))
    return out


@pytest.mark.parametrize("n", [1, 4, 5, 10, 13])
def test_fast_estimators_equal_rliable(n):
    rng = np.random.default_rng(n)
    x, y = rng.normal(size=(n, 1)), rng.normal(size=(n + 2, 1))
    y[0] = x[0]  # a tie
    assert stats._iqm(x)[0] == pytest.approx(metrics.aggregate_iqm(x), rel=1e-12)
    assert stats._poi(x, y)[0] == pytest.approx(metrics.probability_of_improvement(x, y))
    tau = np.linspace(-2, 2, 7)
    np.testing.assert_allclose(stats._share_above(x, tau), library.score_distributions(x, tau))


def test_direction_reference_and_determinism():
    runs = _runs(np.random.default_rng(0))
    doc = stats.statistics(runs, reps=300)
    assert doc["reference"] == "ado-reactive"
    assert set(doc["improvement"]) == {"good", "same"}
    good = doc["improvement"]["good"]
    assert good["error"]["p"] == 1.0  # lower error is better: every pair
    assert good["return"]["p"] == 1.0  # higher return is better
    assert good["inference_ms"]["p"] == 0.5  # all tied
    same = doc["improvement"]["same"]["error"]
    assert 0.15 < same["p"] < 0.85 and same["low"] < same["p"] < same["high"]
    iqm = doc["iqm"]["good"]["error"]
    assert iqm["low"] <= iqm["iqm"] <= iqm["high"] and iqm["episodes"] == 10
    # the same episodes give the same numbers; another selector changes no one's interval
    assert json.dumps(stats.statistics(runs, reps=300)) == json.dumps(doc)
    two = stats.statistics({k: runs[k] for k in ("ado-reactive", "good")}, reps=300)
    assert two["iqm"]["good"] == doc["iqm"]["good"]
    assert two["improvement"]["good"] == doc["improvement"]["good"]
    # another seed, other resamples
    assert stats.statistics(runs, reps=300, seed=1)["iqm"]["good"] != doc["iqm"]["good"]


def test_the_global_generator_is_left_as_it_was():
    # rliable draws from NumPy's legacy global generator: that is what is checked here
    np.random.seed(123)  # noqa: NPY002
    expected = np.random.random()  # noqa: NPY002
    np.random.seed(123)  # noqa: NPY002
    stats.statistics(_runs(np.random.default_rng(1)), reps=50)
    assert np.random.random() == expected  # noqa: NPY002


def test_reference_fallback_unscored_episodes_and_bad_reference():
    runs = _runs(np.random.default_rng(2))
    runs.pop("ado-reactive")
    runs["good"][0]["metrics"]["error_mean"] = -1.0  # unscored: left out
    runs["good"][1]["metrics"]["success"] = False  # stuck: no traversal time
    doc = stats.statistics(runs, reps=50)
    assert doc["reference"] == "good"  # the first selector
    assert doc["iqm"]["good"]["error"]["episodes"] == 9
    assert doc["iqm"]["good"]["success_traversal_s"]["episodes"] == 9
    assert doc["iqm"]["good"]["return"]["episodes"] == 10
    with pytest.raises(ValueError, match="did not run"):
        stats.statistics(runs, reference="nope", reps=50)
    one = stats.statistics({"a": [_meta(0, 1.0, 0.1, 1.0, 1.0)]}, reps=50)
    assert one["iqm"]["a"]["error"]["low"] is None  # no interval from one episode
    stuck = {k: [_meta(s, 9.0, 0.2, 1.0, -1.0, success=False) for s in range(3)] for k in "ab"}
    none = stats.statistics(stuck, reps=50)  # no episode reached the goal
    assert none["iqm"]["a"]["success_traversal_s"] == {
        "iqm": None, "low": None, "high": None, "episodes": 0
    }  # fmt: skip
    assert none["improvement"]["b"]["success_traversal_s"]["p"] is None
    assert none["profiles"]["success_traversal_s"] == {"tau": []}


def test_curve_band_brackets_the_iqm():
    rng = np.random.default_rng(3)
    curves = np.cumsum(rng.normal(size=(5, 8)), axis=1)
    band = stats.curve_iqm(curves, reps=200)
    iqm = np.array(band["iqm"])
    np.testing.assert_allclose(iqm, [metrics.aggregate_iqm(curves[:, p]) for p in range(8)])
    assert np.all(np.array(band["low"]) <= iqm + 1e-12)
    assert np.all(iqm <= np.array(band["high"]) + 1e-12)


def test_write_stats_writes_its_files(tmp_path):
    runs = _runs(np.random.default_rng(4))
    doc = stats.write_stats(runs, str(tmp_path), "ADOOffroad-v0", reps=100)
    for name in stats.STATS_FILES:
        assert os.path.getsize(tmp_path / name) > 0, name
    text = (tmp_path / "stats.md").read_text()
    assert "| good | 10 |" in text and "over ado-reactive" in text
    assert json.loads((tmp_path / "stats.json").read_text()) == json.loads(json.dumps(doc))
