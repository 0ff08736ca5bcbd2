"""The selector leaderboard: protocol checks, table statistics, and a tiny end-to-end run."""

from __future__ import annotations

import csv
import dataclasses
import hashlib
import json
import os
import pathlib
import shutil

import numpy as np
import pytest

from ado_gym.envs.branch_data import load_branches
from ado_gym.errors import AdoGymError, ConfigError
from ado_gym.eval.batch import read_logs
from ado_gym.eval.leaderboard import PROTOCOLS, TEST_COURSES, Protocol, Row, leaderboard
from ado_gym.eval.leaderboard.carried import carried_prefix
from ado_gym.eval.leaderboard.curves import check_curves, curve_episodes
from ado_gym.eval.leaderboard.curves_table import (
    best_learned,
    curves_doc,
    format_curves,
    last_points,
)
from ado_gym.eval.leaderboard.jobs import phase_jobs
from ado_gym.eval.leaderboard.report import report
from ado_gym.eval.leaderboard.run import (
    FIXED_ARM,
    OFFLINE,
    REFERENCE,
    SHIPPED,
    arm_candidates,
    board_rows,
    planned_episodes,
    recorded_rows,
    select_rows,
    training_budgets,
)
from ado_gym.eval.leaderboard.table import best, format_same, same_episodes, wilson
from ado_gym.terrain.hazard_courses import TEST_SEEDS, TRAIN_SEEDS, VALIDATION_SEEDS

ROOT = pathlib.Path(__file__).resolve().parents[2]


def test_test_list_is_forty_distinct_test_courses():
    assert len(TEST_COURSES) == 40 == len(set(TEST_COURSES))
    assert all(c in TEST_SEEDS for c in TEST_COURSES)
    standard = PROTOCOLS["standard"]
    assert standard.test == TEST_COURSES
    splits = [set(standard.train), set(standard.validation), set(standard.test)]
    assert sum(map(len, splits)) == len(set.union(*splits))  # no course in two phases


@pytest.mark.parametrize(
    "train, validation, test",
    [
        ((TEST_SEEDS[0],), (VALIDATION_SEEDS[0],), (TEST_SEEDS[1],)),  # test course in train
        ((TRAIN_SEEDS[0],), (TRAIN_SEEDS[1],), (TEST_SEEDS[1],)),  # train course in validation
        ((TRAIN_SEEDS[0],), (VALIDATION_SEEDS[0],), (VALIDATION_SEEDS[1],)),  # not test
        ((TRAIN_SEEDS[0],), (VALIDATION_SEEDS[0],), ()),  # no test course
    ],
)
def test_protocol_refuses_courses_of_the_wrong_split(train, validation, test):
    with pytest.raises(ConfigError, match="split"):
        Protocol("bad", "ADOOffroadProcedural-v0", {}, train, validation, test)


def test_course_kwargs_name_split_and_seed():
    p = PROTOCOLS["smoke"]
    kw = p.course_kwargs("test", p.test[0])
    assert kw["course_split"] == "test" and kw["course_seed"] == p.test[0]
    assert kw["planner"] == "lite"


def test_wilson_interval_matches_hand_values():
    # 0 of 10: (0, z^2 / (n + z^2)) = (0, 0.2775); 10 of 10 mirrors it
    low, high = wilson(0, 10)
    assert low == 0.0 and high == pytest.approx(0.27753, abs=1e-5)
    low, high = wilson(10, 10)
    assert high == pytest.approx(1.0) and low == pytest.approx(1 - 0.27753, abs=1e-5)
    # 5 of 10: centre 0.5, half-width z sqrt(0.025 + z^2/400) / (1 + z^2/10) = 0.26341
    low, high = wilson(5, 10)
    assert (low, high) == pytest.approx((0.5 - 0.26341, 0.5 + 0.26341), abs=1e-5)
    assert wilson(0, 0) == (0.0, 1.0)


def test_wilson_bounds_hold_their_point_exactly_at_all_or_no_successes(tmp_path):
    # in floats centre + half rounds to 0.9999999999999999 at 14 of 14 (and the figure's
    # error bar would then be negative, which matplotlib refuses)
    from ado_gym.eval.plots import success_inference

    for n in range(1, 60):
        assert wilson(n, n)[1] == 1.0 and wilson(0, n)[0] == 0.0
    points = []
    for label, k in (("all", 14), ("none", 0)):
        low, high = wilson(k, 14)
        points.append(
            {"label": label, "success": k / 14, "success_low": low, "success_high": high,
             "inference_ms": 7.5, "inference_ms_ci": 0.0}
        )  # fmt: skip
    success_inference(points, str(tmp_path / "board.png"))
    assert (tmp_path / "board.png").stat().st_size > 0


def _meta(success: bool, inference: float) -> dict:
    return {"metrics": {"success": success, "inference_ms": inference, "error_mean": 0.1}}


def test_rows_that_drove_the_same_episodes_are_named():
    a = [
        {"metrics": {"success": True, "return": 1.5, "outcome": "success"}},
        {"metrics": {"success": False, "return": -2.0, "outcome": "stuck"}},
    ]
    same = [{"metrics": dict(m["metrics"])} for m in a]
    other = [a[0], {"metrics": {**a[1]["metrics"], "return": -2.0000001}}]
    assert same_episodes({"x": a, "y": other, "z": same}) == [["x", "z"]]
    assert same_episodes({"x": a, "y": other}) == []
    line = format_same({"same_episodes": [["x", "z"]]})
    assert line == "Rows with the same episodes on every course (every metric equal): `x` = `z`."
    assert format_same({"same_episodes": []}) == ""


def test_best_prefers_successes_then_cheaper_inference():
    candidates = {
        "a": [_meta(True, 20.0), _meta(False, 20.0)],
        "b": [_meta(True, 12.0), _meta(True, 12.0)],
        "c": [_meta(True, 5.0), _meta(True, 5.0)],
    }
    assert best(candidates) == "c"
    candidates["c"][1] = _meta(False, 5.0)
    assert best(candidates) == "b"


def test_board_rows_share_the_prior_except_zero_shot_and_shipped_ado():
    p = PROTOCOLS["standard"]
    carried = {b: f"/p/{b}.npz" for b in p.carried}
    rows = board_rows(p, "/p/prior.npz", "supervised:path=/p/s.npz", carried)
    labels = [r.label for r in rows]
    assert len(labels) == len(set(labels)) >= 14
    for r in rows:
        want = None if r.label.endswith("zero-shot") else "/p/prior.npz"
        if r.label == SHIPPED:
            want = "hazards-train"  # the package's default ADO, as gym.make gives it
        assert r.env_kwargs["competence_prior"] == want, r.label
        assert r.env_kwargs["eta"] == p.eta == 0.002
    shipped = next(r for r in rows if r.label == SHIPPED)
    assert shipped.spec == "ado-proactive" and shipped.training == "shipped"
    assert training_budgets([shipped], "/p", [], {})[SHIPPED]["episodes"] == 24
    ref = next(r for r in rows if r.label == REFERENCE)
    assert ref.spec == "ado-proactive" and ref.training == "recorded"
    assert next(r for r in rows if r.label == "ucb1-carried").training == "online"


def _job_digest(jobs) -> str:
    data = [[j.env_id, j.env_kwargs_json, j.selector, j.seed, j.path] for j in jobs]
    return hashlib.sha256(json.dumps(data).encode()).hexdigest()


#: The standard board's jobs before the ppo-joint row existed (commit 36a340b, for OUT =
#: /fake/board): a resume must find the same env id, env kwargs, spec, seed and log path
#: for every episode already on disk.
TEST_JOBS_36A340B = "95037d8563ed1681c40952154b03855c2a77a64f6cf84eaa2345f9a7a4827d30"
TRAIN_TUNE_JOBS_36A340B = "c0cc989396dd1f4bc00d4552a861a10fd83f3335d878ff9d9b76fb81ae49204a"


def test_the_standard_boards_existing_rows_make_the_same_jobs():
    p = PROTOCOLS["standard"]
    out = "/fake/board"
    prior = f"{out}/train/prior.npz"
    carried = {b: f"{out}/train/carried/{b}.npz" for b in p.carried}
    offline = {a: f"{out}/train/{a}/model.zip" for a in OFFLINE}
    supervised = f"supervised:path={out}/train/supervised.npz,threshold=0.4"
    joint = f"{out}/train/ppo-joint/model.zip"
    rows = board_rows(p, prior, supervised, carried, offline, joint, "fixed-m3:budget=4")
    assert [r.label for r in rows][-3:] == ["ppo-joint", FIXED_ARM, SHIPPED]
    old = [r for r in rows if r.label not in ("ppo-joint", FIXED_ARM, SHIPPED)]
    assert len(old) == 17
    jobs = phase_jobs(p, os.path.join(out, "test"), "test", p.test, old)
    assert len(jobs) == 680 and _job_digest(jobs) == TEST_JOBS_36A340B
    assert jobs[0].env_kwargs_json == (
        '{"competence_prior": "/fake/board/train/prior.npz", "course_seed": 20000, '
        '"course_split": "test", "eta": 0.002}'
    )
    assert jobs[16].selector == "dqn:/fake/board/train/dqn/model.zip"
    env = {"competence_prior": prior, "eta": p.eta}
    path = f"{out}/train/supervised.npz"
    tune = [
        Row(f"supervised-t{t:g}", f"supervised:path={path},threshold={t:g}", env)
        for t in p.thresholds
    ]
    train = phase_jobs(p, os.path.join(out, "train"), "train", p.train, recorded_rows())
    train += phase_jobs(p, os.path.join(out, "tune"), "validation", p.validation, tune)
    assert _job_digest(train) == TRAIN_TUNE_JOBS_36A340B
    # the new rows: the joint action, the board's prior, their own log folders
    new = phase_jobs(p, os.path.join(out, "test"), "test", p.test, rows[-3:-1])
    for job in new[:2]:
        kwargs = json.loads(job.env_kwargs_json)
        assert kwargs["budgets"] == "default" and kwargs["competence_prior"] == prior
    assert new[0].selector == f"ppo:{joint}" and new[1].selector == "fixed-m3:budget=4"
    assert new[0].path == "/fake/board/test/logs/ppo-joint/seed_20000.npz"
    assert new[1].path == "/fake/board/test/logs/fixed-arm/seed_20000.npz"


def test_the_fixed_arms_candidates_are_the_models_budgets_on_the_joint_env():
    p = PROTOCOLS["standard"]
    rows = arm_candidates(p, "fixed-m3", "/p/prior.npz")
    assert [r.label for r in rows] == [
        f"fixed-m3-k{k}h{h}" for h in (15, 30) for k in (250, 500, 1000, 2000)
    ]
    assert rows[4].spec == "fixed-m3:budget=4"  # K = 250, H = 30
    assert all(r.env_kwargs["budgets"] == "default" for r in rows)
    assert all(r.env_kwargs["competence_prior"] == "/p/prior.npz" for r in rows)
    smoke = arm_candidates(PROTOCOLS["smoke"], "fixed-m1", "")
    assert [r.spec for r in smoke] == ["fixed-m1:budget=0", "fixed-m1:budget=4"]
    for bad in ((), (8,), (-1,), (True,), (1.0,), (4, 4)):
        with pytest.raises(ConfigError, match="arm_budgets must be distinct indices 0...7"):
            dataclasses.replace(p, arm_budgets=bad)


def test_a_users_row_on_a_fresh_board_trains_only_what_the_reference_needs(tmp_path, monkeypatch):
    """``--selectors my-row`` runs the recorded episodes (the reference row's prior) and
    no other row's training or tuning; the full board trains every row."""
    import ado_gym.eval.leaderboard.run as run

    calls = []
    fake = {s: [_meta(s == "fixed-m3", 20.0)] for s in ("fixed-m1", "fixed-m2", "fixed-m3")}
    monkeypatch.setattr(run, "record_training", lambda p, out, **kw: fake)
    monkeypatch.setattr(run, "fit_board_prior", lambda out: "/p/prior.npz")
    monkeypatch.setattr(run, "fit_board_supervised", lambda out: "/p/s.npz")

    def carried(p, out, prior, *args):
        calls.append(("carried", p.carried))
        return {b: f"/p/{b}.npz" for b in p.carried}

    def offline(p, out, algos):
        calls.append(("offline", tuple(algos)))
        return {a: f"/p/{a}.zip" for a in algos}

    monkeypatch.setattr(run, "train_carried", carried)
    monkeypatch.setattr(run, "train_offline", offline)
    monkeypatch.setattr(run, "train_joint", lambda *a: calls.append(("joint",)) or "/p/j.zip")
    monkeypatch.setattr(
        run,
        "tune_supervised",
        lambda *a, **kw: calls.append(("supervised",)) or ("supervised:path=/p/s.npz", 0.4, {}, {}),
    )
    monkeypatch.setattr(
        run,
        "tune_fixed_arm",
        lambda *a, **kw: calls.append(("arm",)) or ("fixed-m3:budget=4", {}, {}),
    )
    monkeypatch.setattr(run, "export_learned", lambda *a: None)
    monkeypatch.setattr(run, "run_phase", lambda jobs, label_of, **kw: {})
    monkeypatch.setattr(run, "training_budgets", lambda *a: {})
    ran = {}
    table = "ado_gym.eval.leaderboard.table.write_board"
    monkeypatch.setattr(table, lambda p, rows, *a: ran.setdefault("rows", [r.label for r in rows]))
    leaderboard("standard", selectors=["egreedy:epsilon=0.2"], out=str(tmp_path), progress=False)
    assert calls == [("carried", ()), ("offline", ())]
    assert ran["rows"] == [REFERENCE, "egreedy:epsilon=0.2"]
    calls.clear(), ran.clear()
    leaderboard(
        "standard", selectors=["ucb1-carried", FIXED_ARM], out=str(tmp_path), progress=False
    )
    assert calls == [("carried", ("ucb1",)), ("offline", ()), ("arm",)]
    assert ran["rows"] == [REFERENCE, "ucb1-carried", FIXED_ARM]
    calls.clear(), ran.clear()
    leaderboard("standard", out=str(tmp_path), progress=False)
    p = PROTOCOLS["standard"]
    assert calls == [("carried", p.carried), ("offline", ("ppo", "dqn")), ("joint",),
                     ("supervised",), ("arm",)]  # fmt: skip
    assert len(ran["rows"]) == planned_episodes(p)["rows"]
    with pytest.raises(ConfigError, match="cannot play a budget; .* --selectors fixed-arm"):
        leaderboard("standard", selectors=["fixed-m3:budget=4"], out=str(tmp_path))


def test_the_docs_state_the_standard_boards_episode_counts():
    p = PROTOCOLS["standard"]
    n = planned_episodes(p)
    assert n == {"rows": 20, "recorded": 24, "carried": 32, "tuning": 88, "test": 800,
                 "total": 944}  # fmt: skip
    c = curve_episodes(p, prefixes_on_disk=False)
    units = ("recorded episodes", "online episodes", "replay steps", "online env steps")
    assert tuple(c[u] for u in units) == (56, 96, 96, 24)
    assert c["branch re-drives"] == 24 and c["total"] == 272 + 12
    assert c["prefix re-training"] == 12 and curve_episodes(p)["prefix re-training"] == 0
    last = curve_episodes(p, points="last")  # each learner's largest budget only
    assert tuple(last[u] for u in units) == (16, 32, 32, 8) and last["total"] == 88
    page = " ".join((ROOT / "docs" / "leaderboard.md").read_text().split())
    assert (
        f"drives {n['total']} episodes ({n['recorded']} recorded, {n['carried']} "
        f"carried-bandit training episodes, {n['tuning']} tuning episodes, {n['test']} test "
        f"episodes: {n['rows']} rows on {len(p.test)} courses) and `ppo-joint`'s "
        f"{p.joint_timesteps:,} online training steps" in page
    )
    total = c["total"] - c["prefix re-training"]
    assert (
        f"the curves drive {total} validation episodes ({c['recorded episodes']} for the "
        f"recorded episodes' fits, {c['online episodes']} for the carried bandits, "
        f"{c['replay steps']} for the replay checkpoints of both routes, "
        f"{c['online env steps']} for "
        "`ppo-joint`'s" in page
    )
    assert f"plus {c['prefix re-training']} re-trained prefix episodes" in page
    assert f"`--curves last` drives {last['total']} of them" in page


def test_a_carried_curve_longer_than_the_training_courses_is_refused(tmp_path):
    p = dataclasses.replace(PROTOCOLS["smoke"], carried_curve_sizes=(1, 2))
    with pytest.raises(ConfigError, match=r"after 2 online episodes, but it has 1 training"):
        check_curves(p)
    with pytest.raises(ConfigError, match="carried_curve_sizes"):
        leaderboard(p, out=str(tmp_path / "b"), curves=True, progress=False)
    assert not (tmp_path / "b" / "train").exists()
    with pytest.raises(ConfigError, match="replay_curve_steps must be positive integers"):
        dataclasses.replace(PROTOCOLS["smoke"], replay_curve_steps=(0, 100))
    with pytest.raises(ConfigError, match="joint_timesteps"):
        dataclasses.replace(PROTOCOLS["smoke"], joint_timesteps=0)
    late = dataclasses.replace(PROTOCOLS["smoke"], joint_curve_steps=(128, 512))
    with pytest.raises(ConfigError, match="checkpoint at 512 steps, but it trains for 256"):
        check_curves(late)


def test_last_curve_points_and_the_best_learned_selector_on_validation(tmp_path):
    p = PROTOCOLS["smoke"]
    points = [
        ("ado-proactive", "recorded episodes", n, Row(f"ado-proactive-{n}", "ado-proactive"))
        for n in (1, 3)
    ]
    points += [("ppo", "replay steps", n, Row(f"ppo-{n}", "ppo")) for n in (100, 500)]
    points += [("supervised", "recorded episodes", 3, Row("supervised-3", "supervised"))]
    points += [("ppo-joint", "online env steps", 64, Row("ppo-joint-64", "ppo"))]
    assert [r.label for *_, r in last_points(points)] == [
        "ado-proactive-3",
        "ppo-500",
        "supervised-3",
        "ppo-joint-64",
    ]
    metas = {
        "ado-proactive-1": [_meta(True, 9.0)] * 2,  # the reference: never the best
        "ado-proactive-3": [_meta(True, 9.0)] * 2,
        "ppo-100": [_meta(True, 1.0)] * 2,  # an early checkpoint: not a candidate
        "ppo-500": [_meta(True, 7.0), _meta(False, 5.0)],
        "supervised-3": [_meta(True, 8.0), _meta(False, 8.0)],
        "ppo-joint-64": [_meta(False, 2.0)] * 2,
    }
    doc = curves_doc(p, points, metas)
    # ppo and supervised tie at 1 of 2; ppo's 6.0 ms per cycle beats supervised's 8.0
    assert doc["best"] == {
        "learner": "ppo",
        "unit": "replay steps",
        "budget": 500,
        "successes": 1,
        "courses": 2,
        "inference_ms": 6.0,
        "spec": "ppo",
        "env_kwargs": {},
    }
    assert doc["curves"]["ppo"]["points"][1]["error"] == pytest.approx(0.1)
    assert "Best learned selector on validation" in format_curves(doc)
    assert "| ppo | 500 | replay steps | 1/2 | [0.09, 0.91] | 6.0 | 0.100 |" in format_curves(doc)
    assert best_learned(doc, points[:2], metas) is None  # ADO's prior only
    with pytest.raises(ConfigError, match="--curves takes all or last, got 'some'"):
        check_curves(p, "some")
    with pytest.raises(ConfigError, match="--curves takes all or last"):
        leaderboard(p, out=str(tmp_path / "b"), curves="some", progress=False)
    assert not (tmp_path / "b" / "train").exists()  # refused before any episode


def test_a_re_drive_whose_first_stretch_drifted_is_refused_and_later_drift_is_not():
    from ado_gym.errors import ArtifactError
    from ado_gym.eval.leaderboard.curves import MAX_BRANCH_DRIFT_M, check_branch_drift

    # later in an episode the restores' millimetres may grow (recorded, not refused)
    check_branch_drift(
        {"dataset_episode": 8, "progress_drift_first_m": 0.001, "progress_drift_m": 1.5}, 20
    )
    far = {"dataset_episode": 3, "progress_drift_first_m": MAX_BRANCH_DRIFT_M + 0.01}
    with pytest.raises(ArtifactError, match="episode 3 re-drove 3.0 cm .* first 20 decisions"):
        check_branch_drift(far, 20)


def test_branches_on_disk_of_other_settings_are_refused():
    from ado_gym.eval.leaderboard.curves import _check_branch_settings

    p = PROTOCOLS["smoke"]
    _check_branch_settings(p, {"every": p.branch_every, "branch_seconds": p.branch_seconds}, "b")
    with pytest.raises(ConfigError, match="delete OUT/curves/branches"):
        _check_branch_settings(p, {"every": 5, "branch_seconds": p.branch_seconds}, "b")
    with pytest.raises(ConfigError, match="branch_seconds"):
        dataclasses.replace(p, branch_seconds=0.0)


def test_select_rows_keeps_the_reference_and_adds_user_specs():
    rows = [Row(REFERENCE, "ado-proactive"), Row("fixed-m1", "fixed-m1")]
    chosen = select_rows(rows, ["fixed-m1", "egreedy:epsilon=0.2"], {"eta": 0.002})
    assert [r.label for r in chosen] == [REFERENCE, "fixed-m1", "egreedy:epsilon=0.2"]
    assert chosen[2].env_kwargs == {"eta": 0.002}
    with pytest.raises(AdoGymError):
        select_rows(rows, ["no-such-selector"], {})


def test_tiny_board_end_to_end(tmp_path):
    """Every phase on one course each, fast planner, 2 s episodes: the files, the
    budgets, the learning curves of every learner kind, the ppo-joint row, a resume that
    runs nothing again and the carried prefix re-trained bit for bit."""
    tiny = Protocol(
        "tiny",
        "ADOOffroadProcedural-v0",
        {"planner": "lite", "perception": "privileged", "max_seconds": 2.0},
        TRAIN_SEEDS[:1],
        VALIDATION_SEEDS[:1],
        TEST_SEEDS[:1],
        carried=("ucb1",),
        thresholds=(0.3,),
        replay_timesteps=300,
        curve_sizes=(3,),
        carried_curve_sizes=(1,),
        replay_curve_steps=(100,),
        joint_timesteps=64,
        joint_curve_steps=(64,),
        arm_budgets=(0,),
        branch_every=5,
        branch_seconds=0.4,
    )
    out = str(tmp_path / "board")
    picks = ["fixed-m1", "supervised", "ucb1-carried", "ppo", "ppo-joint", FIXED_ARM]
    doc = leaderboard(tiny, selectors=picks, out=out, workers=1, progress=False, curves=True)
    for name in ("leaderboard.md", "leaderboard.csv", "leaderboard.json", "leaderboard.png"):
        assert os.path.getsize(os.path.join(out, name)) > 0
    rows = {e["label"]: e for e in doc["rows"]}
    assert set(rows) == {REFERENCE, *picks}
    assert rows[REFERENCE]["budget"]["episodes"] == 3  # M1, M2, M3 on the one training course
    assert rows["ucb1-carried"]["budget"]["episodes"] == 1
    assert rows["fixed-m1"]["budget"]["episodes"] == 0
    assert [e["rank"] for e in doc["rows"]] == [1, 2, 3, 4, 5, 6, 7]
    assert rows["ppo"]["budget"]["replay_steps"] >= 300
    # ppo-joint: trained online for its 64 steps (one rollout of that length) on the
    # training course only, tested with the joint action
    joint = rows["ppo-joint"]
    assert joint["training"] == "online" and joint["env_kwargs"]["budgets"] == "default"
    assert joint["budget"]["env_steps"] == 64 and joint["budget"]["episodes"] >= 1
    assert joint["budget"]["cpu_s"] > 0
    with open(os.path.join(out, "train", "ppo-joint", "config.json")) as fh:
        cfg = json.load(fh)
    assert cfg["courses"] == list(TRAIN_SEEDS[:1]) and cfg["env_kwargs"]["budgets"] == "default"
    assert cfg["env_kwargs"]["course_split"] == "train" and cfg["seed"] == 0
    test_log = os.path.join(out, "test", "logs", "ppo-joint", f"seed_{TEST_SEEDS[0]:03d}.npz")
    _, meta = read_logs([test_log])[0]
    assert meta["env_kwargs"]["budgets"] == "default"
    # the fixed arm: the recorded model that did best on training (none gets through in
    # 2 s, so the cheapest, M1) at the one candidate budget, tuned on validation
    arm = rows[FIXED_ARM]
    assert arm["spec"] == "fixed-m1:budget=0" and arm["env_kwargs"]["budgets"] == "default"
    assert arm["budget"]["tuning"]["episodes"] == 1 and arm["budget"]["episodes"] == 3
    with open(os.path.join(out, "tune", "choices.json")) as fh:
        choices = json.load(fh)
    assert set(choices) == {"supervised", FIXED_ARM}
    assert choices[FIXED_ARM]["model"] == "fixed-m1"
    assert choices[FIXED_ARM]["validation_successes"] == {"fixed-m1-k250h15": 0}
    arm_log = os.path.join(out, "test", "logs", FIXED_ARM, f"seed_{TEST_SEEDS[0]:03d}.npz")
    arrays, _ = read_logs([arm_log])[0]
    assert len(arrays["action"]) > 0 and not arrays["action"].any()  # M1 in every decision
    assert arrays["budgets"][0].tolist() == [250, 15] and not arrays["budget"].any()
    with open(os.path.join(out, "leaderboard.md")) as fh:
        assert "; tuned: 1 validation ep, 0.00 CPU-h |" in fh.read()
    with open(os.path.join(out, "leaderboard.csv")) as fh:
        arm_csv = next(r for r in csv.DictReader(fh) if r["label"] == FIXED_ARM)
    assert arm_csv["tune_episodes"] == "1" and float(arm_csv["tune_cpu_s"]) > 0
    with open(os.path.join(out, "leaderboard.json")) as fh:
        assert json.load(fh)["rows"] == json.loads(json.dumps(doc["rows"], default=float))
    # the curves: each learner with its unit and its budgets, one validation course each
    with open(os.path.join(out, "curves", "curves.json")) as fh:
        curves = json.load(fh)["curves"]
    want = {
        "ado-proactive": ("recorded episodes", [3]),
        "supervised": ("recorded episodes", [3]),
        "ucb1-carried": ("online episodes", [1]),
        "ppo": ("replay steps", [100]),
        "dqn": ("replay steps", [100]),
        "ppo-branches": ("replay steps", [100]),
        "dqn-branches": ("replay steps", [100]),
        "ppo-joint": ("online env steps", [64]),
    }
    assert {k: (c["unit"], [x["budget"] for x in c["points"]]) for k, c in curves.items()} == want
    assert all(x["courses"] == 1 for c in curves.values() for x in c["points"])
    with open(os.path.join(out, "curves", "curves.md")) as fh:
        assert "| ppo | 100 | replay steps |" in fh.read()
    assert os.path.getsize(os.path.join(out, "curves", "curves.png")) > 0
    # the branch route: every recorded episode driven again on its own course (the
    # dataset leaves the course seed out), close to its recording, with branches every
    # 5 decisions; its runs trained on the replay env that charges them
    branches = load_branches(os.path.join(out, "curves", "branches"))
    episodes = branches.meta["episodes"]
    assert sorted(e["dataset_episode"] for e in episodes) == [0, 1, 2]
    assert all(e["episode_env_kwargs"] == {"course_seed": TRAIN_SEEDS[0]} for e in episodes)
    assert all(e["progress_drift_first_m"] <= e["progress_drift_m"] < 0.05 for e in episodes)
    assert branches.meta["every"] == 5 and branches.arrays["obs"].shape[0] >= 3
    parts = sorted(os.listdir(os.path.join(out, "curves", "branch_parts")))
    assert parts == ["episode_000", "episode_001", "episode_002"]  # one task each
    with open(os.path.join(out, "curves", "ppo-branches", "config.json")) as fh:
        branch_cfg = json.load(fh)
    assert branch_cfg["env_kwargs"]["branches"] == os.path.join(
        os.path.abspath(out), "curves", "branches"
    )
    # the carried training kept the state after each episode, beside the final one
    after_1 = os.path.join(out, "train", "carried", "ucb1", "after_1.npz")
    assert _arrays(after_1) == _arrays(os.path.join(out, "train", "carried", "ucb1.npz"))
    logs = sorted(os.path.join(d, f) for d, _, fs in os.walk(out) for f in fs if f.endswith(".npz"))
    stamps = {p: os.stat(p).st_mtime_ns for p in logs if "/logs/" in p}
    again = leaderboard(tiny, selectors=picks, out=out, workers=1, progress=False, curves=True)
    assert {p: os.stat(p).st_mtime_ns for p in stamps} == stamps
    assert again["rows"] == doc["rows"]
    # the shipped-selector export: with the curves, the learned row best on validation
    with open(os.path.join(out, "curves", "curves.json")) as fh:
        best = json.load(fh)["best"]
    with open(os.path.join(out, "learned", "learned.json")) as fh:
        card = json.load(fh)
    assert card["learner"] == best["learner"] and card["command"].endswith("--curves all")
    assert card["kind"] == best["spec"].split(":")[0]
    if card["kind"] == "supervised":
        assert card["params"] == {"threshold": 0.3}
    # --report reads the same logs (its one course is finished) and runs nothing
    part = report(tiny, picks, out)
    assert part["planned_test_courses"] == 1 and part["rows"] == doc["rows"]
    with open(os.path.join(out, "partial", "leaderboard.md")) as fh:
        assert fh.read().startswith("PARTIAL (1 of 1 test courses)")
    assert {p: os.stat(p).st_mtime_ns for p in stamps} == stamps
    # a board whose training predates the ppo-joint row: reported without it
    shutil.move(os.path.join(out, "train", "ppo-joint"), str(tmp_path / "joint"))
    older = report(tiny, [s for s in picks if s != "ppo-joint"], out)
    assert "ppo-joint" not in {e["label"] for e in older["rows"]}
    with pytest.raises(ConfigError, match="ppo-joint"):
        report(tiny, picks, out)
    shutil.move(str(tmp_path / "joint"), os.path.join(out, "train", "ppo-joint"))
    # a row that has not driven any test course yet (one just added to a running board)
    # is left out of the partial table, which names it; a row not asked for needs no files
    arm_logs = os.path.join(out, "test", "logs", FIXED_ARM)
    shutil.move(arm_logs, str(tmp_path / "arm"))
    shutil.move(os.path.join(out, "train", "ppo"), str(tmp_path / "ppo"))
    behind = report(tiny, [s for s in picks if s != "ppo"], out)
    assert FIXED_ARM not in {e["label"] for e in behind["rows"]}
    assert behind["rows_not_run_yet"] == [FIXED_ARM]
    with open(os.path.join(out, "partial", "leaderboard.md")) as fh:
        assert fh.read().startswith("PARTIAL (1 of 1 test courses; not run yet: fixed-arm)")
    shutil.move(str(tmp_path / "arm"), arm_logs)
    shutil.move(str(tmp_path / "ppo"), os.path.join(out, "train", "ppo"))
    # a board with final carried states only: the curve re-trains the prefix to the same
    # state, bit for bit (a protocol of two training courses makes state 1 a prefix)
    two = dataclasses.replace(tiny, train=TRAIN_SEEDS[:2])
    saved = _arrays(after_1)
    shutil.rmtree(os.path.join(out, "train", "carried", "ucb1"))
    prior = os.path.join(out, "train", "prior.npz")
    paths = carried_prefix(two, out, prior, (1,), workers=1, backend="local", address=None)
    again_1 = os.path.join(out, "curves", "carried", "ucb1", "after_1.npz")
    assert paths == {("ucb1", 1): os.path.abspath(again_1)}
    assert _arrays(again_1) == saved
    stamp = os.stat(again_1).st_mtime_ns
    carried_prefix(two, out, prior, (1,), workers=1, backend="local", address=None)
    assert os.stat(again_1).st_mtime_ns == stamp  # resumed: nothing re-trained
    # the reference row is never left out: without its episode no course is finished
    os.remove(os.path.join(out, "test", "logs", REFERENCE, f"seed_{TEST_SEEDS[0]:03d}.npz"))
    with pytest.raises(ConfigError, match="no test course .* has every row's episode"):
        report(tiny, picks, out)
    with pytest.raises(ConfigError, match="has not finished its training phase"):
        report(tiny, picks, str(tmp_path / "empty"))


def _arrays(path: str) -> dict:
    """An npz file's arrays as (dtype, shape, bytes): equal only if equal bit for bit."""
    with np.load(path) as data:
        return {k: (data[k].dtype.str, data[k].shape, data[k].tobytes()) for k in data.files}


def test_a_bad_spec_fails_before_any_episode(tmp_path):
    with pytest.raises(AdoGymError, match="unknown selector"):
        leaderboard("smoke", selectors=["no-such-selector"], out=str(tmp_path / "b"))
    assert not (tmp_path / "b" / "train").exists()
