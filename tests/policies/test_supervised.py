"""The supervised selector: stranding labels, the per-model fit, its file and its choices."""

import numpy as np
import pytest

from ado_gym.errors import ArtifactError, ConfigError
from ado_gym.eval.batch import read_logs
from ado_gym.eval.logs import STEP_KEYS, write_log
from ado_gym.policies.base import make_selector
from ado_gym.policies.supervised import (
    SupervisedSelector,
    fit_supervised,
    load_supervised,
    save_supervised,
    stranding_labels,
)

K, DT = 5, 0.25  # a binary fraction: decision times and horizons compare exactly
MODELS = np.array(["M1", "M2", "M3"])


def terrain(cluster, rng, size):
    """(size, K) responsibilities with most mass on ``cluster``."""
    alpha = np.ones(K)
    alpha[cluster] = 30.0
    return rng.dirichlet(alpha, size).astype(np.float32)


def fake_log(model, clusters, outcome, seed, stall=0):
    """(arrays, meta) of a fixed-model episode whose terrain ahead follows ``clusters``
    (one cluster per decision), every key a log has, at DT s per decision; the robot gains
    0.25 m per decision but none in the last ``stall`` ones."""
    rng = np.random.default_rng(seed)
    t = len(clusters)
    ahead = np.concatenate([terrain(c, rng, 1) for c in clusters])
    arrays = {key: np.zeros(t) for key in STEP_KEYS}
    vehicle = np.zeros((t, 8), np.float32)
    vehicle[:, 0] = rng.uniform(0.8, 1.2, t)
    arrays.update(
        competence=np.zeros((t, 9), np.float32),
        competence_map=np.zeros((t, 30), np.float32),
        terrain_now=terrain(0, rng, t),
        terrain_ahead=ahead,
        vehicle=vehicle,
        errors=np.zeros((t, 3)),
        action=np.full(t, model, np.int64),
        time_s=DT * np.arange(1, t + 1),
        progress_m=0.25 * np.minimum(np.arange(1, t + 1), t - stall),
        states=np.zeros((0, 12), np.float32),
        controls=np.zeros((0, 2), np.float32),
        cycle_model=np.zeros(0, np.int64),
        model_latency_ms=np.array([3.0, 8.0, 20.0]),
        model_names=MODELS,
        start_time_s=np.asarray(0.0),
    )
    meta = {"selector": f"fixed-m{model + 1}", "seed": seed, "metrics": {"outcome": outcome}}
    return arrays, meta


def training_logs():
    """M1 strands when cluster 2 lies ahead (stuck: it stalls there for 10 decisions), M2
    rolls over when cluster 3 does, M3 always gets through; M1 and M2 also drive
    episodes they get through."""
    logs = []
    for seed in range(4):
        logs.append(fake_log(0, [0] * 30 + [2] * 20, "stuck", seed, stall=10))
        logs.append(fake_log(0, [0] * 50, "success", 10 + seed))
        logs.append(fake_log(1, [0] * 30 + [3] * 20, "rollover", 20 + seed))
        logs.append(fake_log(1, [0] * 30 + [2] * 20, "success", 30 + seed))
        logs.append(fake_log(2, [0] * 25 + [2] * 25, "success", 40 + seed))
    return logs


@pytest.fixture(scope="module")
def params():
    return fit_supervised(training_logs(), horizon_s=3.0, seed=0)


@pytest.fixture(scope="module")
def path(params, tmp_path_factory):
    p = tmp_path_factory.mktemp("sup") / "supervised.npz"
    save_supervised(p, params)
    return str(p)


def observation(cluster, seed=99):
    rng = np.random.default_rng(seed)
    return {
        "active_model": np.eye(3, dtype=np.float32)[0],
        "terrain_ahead": terrain(cluster, rng, 1)[0],
        "terrain_now": terrain(0, rng, 1)[0],
        "vehicle": np.array([1.0, 0, 0, 0, 0, 0, 0.5, 1], np.float32),
    }


def test_labels_mark_the_horizon_before_a_failure():
    # 10 decisions gaining progress, then a 4-decision stall; decisions at 0 .. 3.25 s
    arrays, _ = fake_log(0, [0] * 14, "stuck", 0, stall=4)
    stuck = {"metrics": {"outcome": "stuck"}}
    # the stall begins at the end of decision 9 (2.5 s): 0.5 s before it, decisions 8, 9
    np.testing.assert_array_equal(
        stranding_labels(arrays, stuck, 0.5), [0] * 8 + [1] * 2 + [-1] * 4
    )
    # from the episode's end (3.5 s): decisions 12, 13, the robot at rest
    at_end = [0] * 12 + [1, 1]
    np.testing.assert_array_equal(stranding_labels(arrays, stuck, 0.5, onset=False), at_end)
    for outcome in ("rollover", "off_map"):  # these end where they fail
        labels = stranding_labels(arrays, {"metrics": {"outcome": outcome}}, 0.5)
        np.testing.assert_array_equal(labels, at_end)
    for outcome in ("success", "timeout"):
        assert not stranding_labels(arrays, {"metrics": {"outcome": outcome}}, 0.5).any()
    assert (stranding_labels(arrays, {"metrics": {"outcome": "rollover"}}, 10.0) == 1).all()


def test_the_fit_separates_the_terrain_each_model_strands_on(params):
    assert params["coef"].shape == (3, 2 * K + 1) and params["intercept"].shape == (3,)
    assert list(params["models"]) == list(MODELS)
    assert params["features"][0] == "terrain_ahead[0]" and params["features"][-1] == "speed_mps"
    # 3 s / 0.25 s = 12 decisions before each failure (M1: before its stall, which is left
    # out), 4 failed episodes each of M1 and M2
    np.testing.assert_array_equal(params["positives"], [48, 48, 0])
    np.testing.assert_array_equal(params["negatives"], [4 * 28 + 200, 4 * 38 + 200, 200])
    np.testing.assert_array_equal(params["episodes"], [8, 8, 4])
    assert params["intercept"][2] == -np.inf and not params["coef"][2].any()
    assert bool(params["onset"])
    at_end = fit_supervised(training_logs(), horizon_s=3.0, onset=False)
    # from the end, M1's 12 positives are its stall and all its 50 decisions are rows
    np.testing.assert_array_equal(at_end["positives"], [48, 48, 0])
    np.testing.assert_array_equal(at_end["negatives"], [4 * 38 + 200, 4 * 38 + 200, 200])
    ahead = params["coef"][0, :K]
    assert ahead[2] == ahead.max() and ahead[2] > 1.0  # M1's risk rises with cluster 2 ahead


def test_the_selector_avoids_the_model_that_strands_there(path):
    sel = SupervisedSelector(path)
    hazard, clear = sel.predict(observation(2)), sel.predict(observation(0))
    assert hazard[0] > 0.5 and clear[0] < 0.1 and hazard[2] == 0.0 == clear[2]
    assert hazard[1] < 0.2  # M2 got through on cluster 2
    assert sel.select(observation(2), {}) == 1  # M1 strands there: the next cheapest safe
    assert sel.select(observation(0), {}) == 0  # all safe: the cheapest
    other = sel.predict(observation(3))
    assert other[1] > 0.5 and sel.select(observation(3), {}) != 1  # M2's hazard


def test_thresholds(path):
    hazard = observation(2)
    p = SupervisedSelector(path).predict(hazard)
    assert SupervisedSelector(path, threshold=0.0).select(hazard, {}) == 2  # lowest P (= 0)
    assert SupervisedSelector(path, threshold=1.0).select(hazard, {}) == 0  # P < 1 for M1
    assert SupervisedSelector(path, threshold=float(p[0]) + 1e-6).select(hazard, {}) == 0
    assert SupervisedSelector(path, threshold=float(p[0])).select(hazard, {}) == 1
    everywhere = {**hazard, "terrain_ahead": np.full(K, 0.5, np.float32)}
    both = SupervisedSelector(path, threshold=0.0)
    assert both.select(everywhere, {}) == int(np.argmin(both.predict(everywhere)))


def test_registry_spec_round_trip_and_determinism(params, path):
    sel = make_selector(f"supervised:{path}")
    assert isinstance(sel, SupervisedSelector) and sel.name == "supervised"
    assert make_selector(f"supervised:path={path},threshold=0.5").threshold == 0.5
    loaded = load_supervised(path)
    for key, value in params.items():
        np.testing.assert_array_equal(loaded[key], value, err_msg=key)
    again = fit_supervised(training_logs(), horizon_s=3.0, seed=0)
    for key, value in params.items():
        np.testing.assert_array_equal(again[key], value, err_msg=key)


def test_logs_read_from_files_fit_the_same(params, tmp_path):
    paths = []
    for i, (arrays, meta) in enumerate(training_logs()):
        paths.append(str(tmp_path / f"{i}.npz"))
        write_log(paths[-1], arrays, meta)
    from_files = fit_supervised(read_logs(paths), horizon_s=3.0)
    np.testing.assert_allclose(from_files["coef"], params["coef"], rtol=1e-6, atol=1e-9)


def test_bad_fits_are_refused():
    logs = training_logs()
    mixed = fake_log(0, [0] * 5, "stuck", 0)
    mixed[0]["action"][2] = 1
    with pytest.raises(ConfigError, match="used models \\[0, 1\\]; it learns from fixed-model"):
        fit_supervised(logs + [mixed])
    with pytest.raises(ConfigError, match="used model 5 of a library of 3"):
        fit_supervised(logs + [fake_log(5, [0] * 5, "success", 0)])
    with pytest.raises(ConfigError, match="no episodes of M3"):
        fit_supervised([log for log in logs if log[1]["selector"] != "fixed-m3"])
    other = fake_log(2, [0] * 5, "success", 0)
    other[0]["terrain_now"] = other[0]["terrain_now"][:, :4]
    with pytest.raises(ConfigError, match="K = 4, the first log"):
        fit_supervised(logs + [other])
    with pytest.raises(ConfigError, match="has no metrics.outcome"):
        fit_supervised(logs + [(fake_log(0, [0] * 5, "stuck", 0)[0], {"selector": "x"})])
    with pytest.raises(ConfigError, match="no logs"):
        fit_supervised([])
    with pytest.raises(ConfigError, match="horizon_s must be a finite number > 0"):
        fit_supervised(logs, horizon_s=0)


def test_a_model_that_always_strands_has_p_1(tmp_path):
    logs = [
        fake_log(0, [0] * 5, "off_map", 0),
        fake_log(1, [0] * 20, "success", 1),
        fake_log(2, [0] * 20, "success", 2),
    ]
    save_supervised(tmp_path / "s.npz", fit_supervised(logs, horizon_s=5.0))
    sel = SupervisedSelector(str(tmp_path / "s.npz"), threshold=1.0)
    np.testing.assert_array_equal(sel.predict(observation(0)), [1.0, 0.0, 0.0])
    assert sel.select(observation(0), {}) == 1


def _rewrite(src, dest, **changes):
    arrays = dict(np.load(src))
    arrays.update(changes)
    np.savez(dest, **{k: v for k, v in arrays.items() if v is not None})
    return str(dest)


def test_bad_files_and_observations_are_refused_in_one_line(path, tmp_path):
    (tmp_path / "junk.npz").write_bytes(b"PK\x03\x04 broken")
    files = {
        str(tmp_path / "missing.npz"): "is missing",
        str(tmp_path / "junk.npz"): "corrupt",
        _rewrite(path, tmp_path / "a.npz", coef=np.zeros((3, 4))): r"coef has shape \(3, 4\)",
        _rewrite(path, tmp_path / "b.npz", intercept=np.full(3, np.nan)): "intercept has NaN",
        _rewrite(path, tmp_path / "c.npz", models=None): "lacks models",
        _rewrite(path, tmp_path / "d.npz", __header__=np.asarray('{"format": 9}')): "format 1",
        _rewrite(path, tmp_path / "e.npz", positives=np.array([-1, 0, 0])): "below 0",
    }
    for bad, message in files.items():
        with pytest.raises(ArtifactError, match=message) as exc:
            SupervisedSelector(bad)
        assert "\n" not in str(exc.value)
    sel = SupervisedSelector(path)
    short = {**observation(2), "terrain_ahead": np.zeros(4, np.float32)}
    with pytest.raises(ConfigError, match="terrain_ahead has 4 values, .* fitted on 5"):
        sel.select(short, {})
    with pytest.raises(ConfigError, match="has no 'terrain_now'"):
        sel.predict({k: v for k, v in observation(2).items() if k != "terrain_now"})
    with pytest.raises(ConfigError, match="the env has 4 models"):
        sel.predict({**observation(2), "active_model": np.eye(4)[0]})
    with pytest.raises(ConfigError, match="supervised needs path=FILE.npz"):
        make_selector("supervised")
    with pytest.raises(ConfigError, match="threshold must be a finite number >= 0 and <= 1"):
        make_selector(f"supervised:path={path},threshold=2")
