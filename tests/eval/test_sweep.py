"""The offline (alpha, beta, gamma) sweep: grid, exactness against ADOSelector, fronts, files."""

import csv
import json

import numpy as np
import pytest

from ado_gym.eval.sweep import (
    MODES,
    TABLE3_GRID,
    Grid,
    as_configs,
    best_under,
    knee,
    operating_point,
    pareto_front,
    select_many,
    sweep,
    sweep_loop,
    write_sweep,
)
from ado_gym.policies.ado import ADOSelector
from ado_gym.policies.operating_point import load_operating_point

LATENCY_MS = np.array([6.0, 18.0, 35.0])
#: A small grid holding the knee of the known-answer log (alpha 1, gamma .1 ...).
COARSE = Grid(alpha=np.arange(11) / 10, beta=np.arange(4) / 1, gamma=np.arange(11) / 10)


def random_log(seed, T=80, n=3, K=5, latency=LATENCY_MS):
    """Random float32 observations with designed exact ties between models 1 and 2.

    Rows 10-14: models 1 and 2 identical in E, V, C and the map (tie for every config);
    rows 20-24: identical E, V but different C (tie when gamma = 0); rows 30-34: the
    same with model 2 the cheaper (a plain argmin would pick 1); rows 40-44: models 0
    and 1 differ but tie when alpha = beta and gamma = 0 (.5 a + 0 b = .25 a + .25 b),
    model 1 the cheaper.
    """
    rng = np.random.default_rng(seed)
    E = rng.uniform(0.0, 0.5, (T, n))
    V = rng.uniform(0.0, 0.05, (T, n))
    C = np.broadcast_to(latency / 20.0, (T, n)) * rng.uniform(0.95, 1.05, (T, n))
    E_k = rng.uniform(0.0, 0.6, (T, n, K))
    V_k = rng.uniform(0.0, 0.05, (T, n, K))
    for rows, with_cost in ((slice(10, 15), True), (slice(20, 25), False), (slice(30, 35), False)):
        E[rows, 2], V[rows, 2] = E[rows, 1], V[rows, 1]
        E_k[rows, 2], V_k[rows, 2] = E_k[rows, 1], V_k[rows, 1]
        if with_cost:
            C[rows, 2] = C[rows, 1]
    C[30:35, 1:] = C[30:35, 1:][:, ::-1]
    rows = slice(40, 45)
    E[rows, :2], V[rows, :2] = [0.5, 0.25], [0.0, 0.25]
    E_k[rows, :2], V_k[rows, :2] = [[0.5], [0.25]], [[0.0], [0.25]]
    C[rows, :2] = C[rows, :2][:, ::-1]
    p = rng.dirichlet(np.ones(K), T)
    errors = rng.uniform(0.0, 0.5, (T, n))
    errors[:3, 1:] = -1.0  # not scored yet
    return {
        "competence": np.concatenate([E, V, C], 1).astype(np.float32),
        "competence_map": np.concatenate([E_k.reshape(T, -1), V_k.reshape(T, -1)], 1).astype(
            np.float32
        ),
        "terrain_now": p.astype(np.float32),
        "terrain_ahead": np.roll(p, -2, axis=0).astype(np.float32),
        "action": np.zeros(T, np.int64),
        "errors": errors,
        "overhead_ms": rng.uniform(1.5, 3.0, T),
        "model_latency_ms": np.asarray(latency),
        "reward": np.zeros(T),
    }


def known_log(block=20, blocks=11):
    """Terrain alternates between cluster 0 and 1 every ``block`` steps (starts and ends
    on 0). M1: e = .02 on cluster 0, 1.0 on cluster 1; M2: .8 everywhere; M3: .01
    everywhere, but 6x M1's latency. Reactive E is the error of the previous step (one
    step late at each change); proactive has the exact map and sees the coming terrain.
    """
    n, K = 3, 2
    cluster = np.repeat(np.arange(blocks) % 2, block)
    T = cluster.size
    table = np.array([[0.02, 1.0], [0.8, 0.8], [0.01, 0.01]])  # (n, K)
    errors = table[:, cluster].T  # (T, n)
    previous = np.concatenate([errors[:1], errors[:-1]])
    onehot = np.eye(K)[cluster]
    comp = np.concatenate(
        [previous, np.zeros((T, n)), np.broadcast_to(LATENCY_MS / 20.0, (T, n))], 1
    )
    cmap = np.broadcast_to(np.concatenate([table.ravel(), np.zeros(n * K)]), (T, 2 * n * K))
    return {
        "competence": comp.astype(np.float32),
        "competence_map": cmap.astype(np.float32),
        "terrain_now": onehot.astype(np.float32),
        "terrain_ahead": onehot.astype(np.float32),
        "action": np.zeros(T, np.int64),
        "errors": errors,
        "overhead_ms": np.full(T, 2.0),
        "model_latency_ms": LATENCY_MS,
        "terrain_class": cluster,
    }


def ado_choices(logs, mode, configs):
    """What ADOSelector picks, config by config and step by step (used steps only)."""
    out = []
    for a, b, g in configs:
        sel = ADOSelector(mode == "proactive", float(a), float(b), float(g))
        row = []
        for log in logs:
            for t in np.flatnonzero((log["errors"] >= 0).all(1)):
                obs = {k: log[k][t] for k in ("competence", "competence_map", "terrain_ahead")}
                row.append(sel.select(obs, {}))
        out.append(row)
    return np.array(out)


def subsample(count, seed=0):
    """Random Table III configurations plus the corners and a few gamma = 0 rows."""
    configs = as_configs(TABLE3_GRID)
    rng = np.random.default_rng(seed)
    special = [
        [0, 0, 0],
        [1, 0, 0],
        [0, 1, 0],
        [0, 0, 1],
        [0.5, 0, 0],
        [0, 3, 0],
        [1, 3, 1],
        [0.3, 0.2, 0],
        [0.5, 0.5, 0],
        [1, 1, 0],
        [0.3, 0.3, 0],
    ]
    return np.concatenate([special, configs[rng.choice(len(configs), count, False)]])


def test_table3_grid():
    assert len(TABLE3_GRID) == 316_231
    configs = TABLE3_GRID.configs()
    assert configs.shape == (316_231, 3)
    assert (configs[0] == 0).all() and (configs[-1] == [1, 3, 1]).all()
    # built from integers: each value is the double nearest its decimal
    assert TABLE3_GRID.alpha[7] == 0.07 and TABLE3_GRID.beta[3] == 0.3
    assert TABLE3_GRID.gamma[29] == 0.29
    assert len(np.unique(configs, axis=0)) == len(configs)


@pytest.mark.parametrize("mode", MODES)
def test_vectorised_equals_ado_selector_and_loop(mode):
    # two logs with different latencies (pooled; the latency gather path) and K = 5
    logs = [random_log(1), random_log(2, T=50, latency=np.array([5.0, 20.0, 30.0]))]
    configs = subsample(40)
    np.testing.assert_array_equal(
        select_many(logs, mode, configs), ado_choices(logs, mode, configs)
    )
    fast = sweep(logs, mode, configs)
    ref = sweep_loop(logs, mode, configs)
    assert fast.exact_checks > 0  # the designed ties went the exact way
    for key in ("error", "inference_ms", "switch_rate"):
        np.testing.assert_allclose(
            getattr(fast, key), getattr(ref, key), rtol=1e-12, atol=1e-12, err_msg=key
        )
    assert fast.steps == ref.steps == 77 + 47 and fast.logs == 2


def test_vectorised_equals_ado_selector_many_clusters():
    # K = 9 sums run numpy's pairwise summation: the exact path must still match
    log = random_log(3, T=40, K=9)
    configs = subsample(30, seed=1)
    for mode in MODES:
        np.testing.assert_array_equal(
            select_many(log, mode, configs), ado_choices([log], mode, configs)
        )


def test_chunking_does_not_change_results():
    log = random_log(4)
    whole = sweep(log, "proactive", COARSE)
    tiny = sweep(log, "proactive", COARSE, chunk_entries=1)  # one config per chunk
    np.testing.assert_array_equal(whole.error, tiny.error)
    np.testing.assert_array_equal(whole.inference_ms, tiny.inference_ms)


def test_known_answer_front_knee_and_proactive_advantage():
    log = known_log()
    res = {mode: sweep(log, mode, COARSE) for mode in MODES}
    p, r = res["proactive"], res["reactive"]
    m1, m3 = p.endpoints["M1"], p.endpoints["M3"]
    assert m1.error == pytest.approx((120 * 0.02 + 100 * 1.0) / 220)
    assert m1.inference_ms == pytest.approx(8.0) and m3.inference_ms == pytest.approx(37.0)
    for result in res.values():
        front = result.front()
        assert (result.error[front[0]], result.inference_ms[front[0]]) == pytest.approx(
            (m1.error, m1.inference_ms)
        )  # cheapest end: M1 alone
        assert (result.error[front[-1]], result.inference_ms[front[-1]]) == pytest.approx(
            (m3.error, m3.inference_ms)
        )  # accurate end: M3 alone
    # proactive knee: M1 on cluster 0, M3 on cluster 1
    k = p.point(p.knee())
    assert k["error"] == pytest.approx((120 * 0.02 + 100 * 0.01) / 220)
    assert k["inference_ms"] == pytest.approx((120 * 8 + 100 * 37) / 220)
    chosen = select_many(log, "proactive", [[k["alpha"], k["beta"], k["gamma"]]])[0]
    np.testing.assert_array_equal(chosen, np.where(log["terrain_class"] == 0, 0, 2))
    assert p.front().size == 3  # M1 alone, the mix, M3 alone
    # reactive switches one step late: same compute, more error; proactive wins
    kr = r.point(r.knee())
    assert kr["inference_ms"] == pytest.approx(k["inference_ms"])
    assert kr["error"] > k["error"] + 0.01
    op = operating_point(res)
    assert op["mode"] == "proactive" and op["error"] == k["error"]
    # lowest error per step is M3 everywhere here (.01 < .02 on cluster 0)
    assert (p.oracle.error, p.oracle.inference_ms) == (m3.error, m3.inference_ms)


@pytest.mark.parametrize("log", [random_log(5), known_log()])
def test_oracle_bounds_every_fixed_model(log):
    res = sweep(log, "reactive", COARSE)
    for ep in res.endpoints.values():
        assert res.oracle.error <= ep.error + 1e-12
    assert res.oracle.error <= res.error.min() + 1e-12


def test_pareto_front_knee_and_budget_on_hand_made_points():
    #            0    1    2    3    4    5    6    7    8
    inference = [1.0, 2.0, 2.0, 3.0, 3.0, 5.0, 6.0, 0.5, np.nan]
    error = [3.0, 2.0, 2.0, 2.5, 1.0, 1.0, 0.5, 4.0, 0.0]
    # 2 duplicates 1 (lowest index kept), 3 and 5 are dominated, 8 is not finite
    np.testing.assert_array_equal(pareto_front(error, inference), [7, 0, 1, 4, 6])
    assert knee(error, inference) == 4  # largest 1 - x - y in normalised units
    assert best_under(error, inference, 3.5) == 4
    assert best_under(error, inference, 100.0) == 6
    with pytest.raises(ValueError, match="max_inference_ms"):
        best_under(error, inference, 0.1)
    assert knee([1.0, 2.0], [2.0, 1.0]) == 1  # two points: the cheaper one
    assert pareto_front([], []).size == 0


def test_write_sweep_and_load_operating_point(tmp_path):
    log = known_log()
    res = [sweep(log, mode, COARSE) for mode in MODES]
    paths = write_sweep(res, tmp_path / "out")
    doc = json.loads((tmp_path / "out" / "sweep.json").read_text())
    op = doc["operating_point"]
    assert set(op) == {"mode", "alpha", "beta", "gamma", "error", "inference_ms"}
    assert op["mode"] == "proactive"
    assert op["error"] == pytest.approx((120 * 0.02 + 100 * 0.01) / 220)
    for mode in MODES:
        summary = doc["modes"][mode]
        assert summary["configs"] == len(COARSE) and summary["steps"] == 220
        assert set(summary["endpoints"]) == {"M1", "M2", "M3"}
        assert summary["oracle"]["error"] <= summary["knee"]["error"]
        assert [pt["inference_ms"] for pt in summary["front"]] == sorted(
            pt["inference_ms"] for pt in summary["front"]
        )
    with open(paths["csv"]) as fh:
        rows = list(csv.DictReader(fh))
    assert len(rows) == sum(len(doc["modes"][m]["front"]) for m in MODES)
    assert sum(int(row["knee"]) for row in rows) == 2
    with open(paths["png"], "rb") as fh:
        assert fh.read(8) == b"\x89PNG\r\n\x1a\n"
    assert sorted(p.name for p in (tmp_path / "out").iterdir()) == [
        "pareto.png",
        "pareto_front.csv",
        "sweep.json",
    ]  # no temp files left
    loaded = load_operating_point(paths["json"])
    assert loaded == {k: op[k] for k in ("mode", "alpha", "beta", "gamma")}
    assert load_operating_point(tmp_path / "out") == loaded  # the folder works too
    ADOSelector(loaded["mode"] == "proactive", loaded["alpha"], loaded["beta"], loaded["gamma"])
    # a budget picks the lowest error within it: M1 alone here
    write_sweep(res, tmp_path / "cheap", max_inference_ms=10.0)
    cheap = json.loads((tmp_path / "cheap" / "sweep.json").read_text())["operating_point"]
    assert cheap["inference_ms"] == pytest.approx(8.0)
    with pytest.raises(ValueError, match="max_inference_ms"):
        write_sweep(res, tmp_path / "none", max_inference_ms=1.0)


@pytest.mark.parametrize(
    "content",
    [
        None,
        "{not json",
        "[]",
        json.dumps({"modes": {}}),
        json.dumps({"operating_point": {"mode": "proactive", "alpha": 1, "beta": 0}}),
        json.dumps({"operating_point": {"mode": "proactive", "alpha": -1, "beta": 0, "gamma": 0}}),
        json.dumps({"operating_point": {"mode": "psychic", "alpha": 1, "beta": 0, "gamma": 0}}),
        json.dumps({"operating_point": {"mode": "reactive", "alpha": "1", "beta": 0, "gamma": 0}}),
    ],
)
def test_load_operating_point_rejects_missing_or_corrupt(tmp_path, content):
    path = tmp_path / "sweep.json"
    if content is not None:
        path.write_text(content)
    with pytest.raises(ValueError, match="sweep.json") as exc:
        load_operating_point(path)
    assert "ado-gym sweep" in str(exc.value)


def test_bad_inputs():
    log = random_log(6)
    with pytest.raises(ValueError, match="mode"):
        sweep(log, "psychic", COARSE)
    with pytest.raises(ValueError, match="errors"):
        sweep({k: v for k, v in log.items() if k != "errors"}, "reactive", COARSE)
    unscored = dict(log, errors=np.full_like(log["errors"], -1.0))
    with pytest.raises(ValueError, match="scored"):
        sweep(unscored, "reactive", COARSE)
    with pytest.raises(ValueError, match=">= 0"):
        sweep(log, "reactive", [[-0.1, 0, 0]])
    with pytest.raises(ValueError, match="competence_map"):
        sweep(dict(log, competence_map=log["competence_map"][:, :-1]), "reactive", COARSE)


def test_operating_point_comes_from_the_dominating_mode():
    """With a misleading terrain forecast (clusters swapped) proactive picks M3 on easy and
    M1 on hard terrain; the pooled front is then reactive's, and so is the operating point."""
    log = known_log()
    log["terrain_ahead"] = log["terrain_ahead"][:, ::-1].copy()
    res = {mode: sweep(log, mode, COARSE) for mode in MODES}
    op = operating_point(res)
    assert op["mode"] == "reactive"
    kr = res["reactive"].point(res["reactive"].knee())
    assert op["error"] == pytest.approx(kr["error"])


def test_each_choice_is_charged_its_own_replay_overhead():
    """A log driven by M1: choosing M3 instead costs M3's latency plus the difference of the
    active-model replay, (1 - 1/5) (replay_M3 - replay_M1), on top of the logged overhead."""
    log = known_log()
    log["replay_ms"] = np.array([0.8, 2.0, 2.3])
    log["inactive_every"] = np.asarray(5)
    res = sweep(log, "reactive", COARSE)
    m1, m3 = res.endpoints["M1"], res.endpoints["M3"]
    assert m1.inference_ms == pytest.approx(LATENCY_MS[0] + 2.0)
    assert m3.inference_ms == pytest.approx(LATENCY_MS[2] + 2.0 + 0.8 * (2.3 - 0.8))
    sub = as_configs(COARSE)[::7]
    loop = sweep_loop(log, "reactive", sub)
    np.testing.assert_allclose(
        sweep(log, "reactive", sub).inference_ms, loop.inference_ms, rtol=1e-12
    )
