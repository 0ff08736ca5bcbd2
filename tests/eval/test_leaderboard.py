"""The selector leaderboard: protocol checks, table statistics, and a tiny end-to-end run."""

from __future__ import annotations

import json
import os

import pytest

from ado_gym.errors import AdoGymError, ConfigError
from ado_gym.eval.leaderboard import PROTOCOLS, TEST_COURSES, Protocol, Row, leaderboard
from ado_gym.eval.leaderboard.report import report
from ado_gym.eval.leaderboard.run import REFERENCE, best, board_rows, select_rows
from ado_gym.eval.leaderboard.table import wilson
from ado_gym.terrain.hazard_courses import TEST_SEEDS, TRAIN_SEEDS, VALIDATION_SEEDS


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


def _meta(success: bool, inference: float) -> dict:
    return {"metrics": {"success": success, "inference_ms": inference}}


def test_best_prefers_successes_then_cheaper_inference():
    candidates = {
        "a": [_meta(True, 20.0), _meta(False, 20.0)],
        "b": [_meta(True, 12.0), _meta(True, 12.0)],
        "c": [_meta(True, 5.0), _meta(True, 5.0)],
    }
    assert best(candidates) == "c"
    candidates["c"][1] = _meta(False, 5.0)
    assert best(candidates) == "b"


def test_board_rows_share_the_prior_except_zero_shot():
    p = PROTOCOLS["standard"]
    carried = {b: f"/p/{b}.npz" for b in p.carried}
    rows = board_rows(p, "/p/prior.npz", "supervised:path=/p/s.npz", carried)
    labels = [r.label for r in rows]
    assert len(labels) == len(set(labels)) >= 14
    for r in rows:
        want = None if r.label.endswith("zero-shot") else "/p/prior.npz"
        assert r.env_kwargs["competence_prior"] == want, r.label
    ref = next(r for r in rows if r.label == REFERENCE)
    assert ref.spec == "ado-proactive" and ref.training == "recorded"
    assert next(r for r in rows if r.label == "ucb1-carried").training == "online"


def test_select_rows_keeps_the_reference_and_adds_user_specs():
    rows = [Row(REFERENCE, "ado-proactive"), Row("fixed-m1", "fixed-m1")]
    chosen = select_rows(rows, ["fixed-m1", "egreedy:epsilon=0.2"], {"eta": 0.002})
    assert [r.label for r in chosen] == [REFERENCE, "fixed-m1", "egreedy:epsilon=0.2"]
    assert chosen[2].env_kwargs == {"eta": 0.002}
    with pytest.raises(AdoGymError):
        select_rows(rows, ["no-such-selector"], {})


def test_tiny_board_end_to_end(tmp_path):
    """Every phase on one course each, fast planner, 6 s episodes: the files, the
    budgets and a resume that runs nothing again."""
    tiny = Protocol(
        "tiny",
        "ADOOffroadProcedural-v0",
        {"planner": "lite", "perception": "privileged", "max_seconds": 6.0},
        TRAIN_SEEDS[:1],
        VALIDATION_SEEDS[:1],
        TEST_SEEDS[:1],
        carried=("ucb1",),
        thresholds=(0.3,),
        replay_timesteps=300,
    )
    out = str(tmp_path / "board")
    picks = ["fixed-m1", "supervised", "ucb1-carried", "ppo"]
    doc = leaderboard(tiny, selectors=picks, out=out, workers=1, progress=False)
    for name in ("leaderboard.md", "leaderboard.csv", "leaderboard.json", "leaderboard.png"):
        assert os.path.getsize(os.path.join(out, name)) > 0
    rows = {e["label"]: e for e in doc["rows"]}
    assert set(rows) == {REFERENCE, *picks}
    assert rows[REFERENCE]["budget"]["episodes"] == 3  # M1, M2, M3 on the one training course
    assert rows["ucb1-carried"]["budget"]["episodes"] == 1
    assert rows["fixed-m1"]["budget"]["episodes"] == 0
    assert [e["rank"] for e in doc["rows"]] == [1, 2, 3, 4, 5]
    assert rows["ppo"]["budget"]["replay_steps"] >= 300
    with open(os.path.join(out, "leaderboard.json")) as fh:
        assert json.load(fh)["rows"] == json.loads(json.dumps(doc["rows"], default=float))
    logs = sorted(os.path.join(d, f) for d, _, fs in os.walk(out) for f in fs if f.endswith(".npz"))
    stamps = {p: os.stat(p).st_mtime_ns for p in logs if "/logs/" in p}
    again = leaderboard(tiny, selectors=picks, out=out, workers=1, progress=False)
    assert {p: os.stat(p).st_mtime_ns for p in stamps} == stamps
    assert again["rows"] == doc["rows"]
    # the shipped-selector export: the supervised weights and a card with the tuned threshold
    with open(os.path.join(out, "learned", "learned.json")) as fh:
        assert json.load(fh)["threshold"] == 0.3
    # --report reads the same logs (its one course is finished) and runs nothing
    part = report(tiny, picks, out)
    assert part["planned_test_courses"] == 1 and part["rows"] == doc["rows"]
    with open(os.path.join(out, "partial", "leaderboard.md")) as fh:
        assert fh.read().startswith("PARTIAL (1 of 1 test courses)")
    assert {p: os.stat(p).st_mtime_ns for p in stamps} == stamps
    os.remove(os.path.join(out, "test", "logs", "ppo", f"seed_{TEST_SEEDS[0]:03d}.npz"))
    with pytest.raises(ConfigError, match="no test course .* has every row's episode"):
        report(tiny, picks, out)
    with pytest.raises(ConfigError, match="has not finished its training phase"):
        report(tiny, picks, str(tmp_path / "empty"))


def test_a_bad_spec_fails_before_any_episode(tmp_path):
    with pytest.raises(AdoGymError, match="unknown selector"):
        leaderboard("smoke", selectors=["no-such-selector"], out=str(tmp_path / "b"))
    assert not (tmp_path / "b" / "train").exists()
