"""``compare`` end to end on short episodes, resuming and corrupt logs."""

import json
import os

import pytest

from ado_gym.eval import batch
from ado_gym.eval.compare import compare

ENV = "ADOOffroadFast-v0"
#: Short episodes on the small flat course (cheap resets); adapt needs the proving ground.
SHORT = {"max_seconds": 2.0, "course": "flat"}


@pytest.fixture(scope="module")
def first_run(tmp_path_factory):
    out = str(tmp_path_factory.mktemp("cmp"))
    rows = compare(
        ENV, ["fixed-m1", "ado-proactive"], 1, out, workers=1, env_kwargs=SHORT, progress=False
    )
    return out, rows


def test_compare_writes_the_table_and_figures(first_run):
    out, rows = first_run
    assert [r["selector"] for r in rows] == ["fixed-m1", "ado-proactive"]
    for name in (
        "compare.md",
        "compare.csv",
        "compare.json",
        "bars.png",
        "scatter.png",
        "trajectories.jpg",
        "stats.md",
        "stats.json",
        "performance_profile.png",
    ):
        assert os.path.getsize(os.path.join(out, name)) > 0, name
    data = json.load(open(os.path.join(out, "compare.json")))
    assert data["rows"][0]["model_share"] == [1.0, 0.0, 0.0]
    assert data["rows"][0]["traversal_s"] == pytest.approx(2.0, abs=0.05)
    assert data["rows"][0]["inference_ms"] > 2.7  # M1's latency plus overheads
    assert "| fixed-m1 | 1 |" in open(os.path.join(out, "compare.md")).read()


def test_rerun_reuses_finished_episodes_and_redoes_corrupt_ones(first_run, monkeypatch, capsys):
    out, rows = first_run
    ran = []
    real = batch.run_job
    monkeypatch.setattr(batch, "run_job", lambda job: ran.append(job.selector) or real(job))
    again = compare(
        ENV, ["fixed-m1", "ado-proactive"], 1, out, workers=1, env_kwargs=SHORT, progress=False
    )
    assert ran == []  # everything was there
    assert again[0]["error"] == rows[0]["error"]
    # tear one log: it is reported by name and recorded again, the other is reused
    path = batch.log_path(out, "ado-proactive", 0)
    with open(path, "r+b") as fh:
        fh.truncate(50)
    again = compare(
        ENV, ["fixed-m1", "ado-proactive"], 1, out, workers=1, env_kwargs=SHORT, progress=False
    )
    assert ran == ["ado-proactive"]
    assert "seed_000.npz is corrupt" in capsys.readouterr().err
    assert again[1]["error"] == pytest.approx(rows[1]["error"])  # same seed, same episode


def test_corrupt_logs_are_skipped_by_readers(tmp_path, capsys):
    bad = tmp_path / "bad.npz"
    bad.write_bytes(b"not a zip")
    assert batch.read_logs([str(bad)]) == []
    assert "bad.npz" in capsys.readouterr().err


def test_bad_selector_fails_before_any_episode(tmp_path):
    with pytest.raises(ValueError, match="valid selectors"):
        compare(ENV, ["fixed-m1", "nope"], 1, str(tmp_path), workers=1, env_kwargs=SHORT)
    assert not os.path.exists(tmp_path / "logs")
    with pytest.raises(ValueError, match="unknown env"):
        compare("Nope-v0", ["fixed-m1"], 1, str(tmp_path))


def test_sweep_report_and_from_sweep_selector(first_run, capsys):
    from ado_gym.cli import main
    from ado_gym.eval.report import build_report
    from ado_gym.policies.base import make_selector

    out, _ = first_run
    sweep_dir = os.path.join(out, "sweep")
    assert main(["sweep", os.path.join(out, "logs"), "--out", sweep_dir]) == 0
    assert "oracle (hindsight)" in capsys.readouterr().out
    doc = json.load(open(os.path.join(sweep_dir, "sweep.json")))
    op = doc["operating_point"]
    sel = make_selector(f"ado-{op['mode']}:from={sweep_dir}/sweep.json")
    assert (sel.alpha, sel.beta, sel.gamma) == (op["alpha"], op["beta"], op["gamma"])
    text = build_report(out)
    assert "Table I analogue" in text and "offline parameter sweep" in text
    assert "### Statistics (rliable)" in text and "![performance profiles]" in text
    assert main(["stats", out, "--reps", "50", "--out", os.path.join(out, "st")]) == 0
    assert "Probability of improvement over fixed-m1" in capsys.readouterr().out
    assert os.path.exists(os.path.join(out, "st", "performance_profile.png"))
    assert "![pareto.png](sweep/pareto.png)" in text
    assert os.path.exists(os.path.join(out, "report.md"))
    assert main(["sweep", os.path.join(out, "nothing-here.npz")]) == 2
    assert main(["report", os.path.join(out, "logs", "fixed-m1")]) == 2


def test_adapt_runs_the_three_conditions(tmp_path):
    import numpy as np

    from ado_gym.eval.adapt import adapt
    from ado_gym.eval.logs import read_log

    out = str(tmp_path)
    # the fast id has no prior of its own: name one, for the "shipped" condition
    kwargs = {"max_seconds": 2.0, "competence_prior": "hazards-train"}
    rows = adapt(ENV, out, episodes=1, workers=1, env_kwargs=kwargs, progress=False)
    assert [(r["selector"], r["prior"]) for r in rows] == [
        ("ado-reactive", "none"),
        ("ado-proactive", "none"),
        ("ado-proactive", "previous run"),
        ("ado-proactive", "shipped"),
    ]
    assert os.path.exists(os.path.join(out, "prior_competence.npz"))
    assert "hard stretch" in open(os.path.join(out, "adapt.md")).read()
    assert all(0.0 <= r["reached"] <= 1.0 for r in rows)
    assert "got through the stretch" in open(os.path.join(out, "adapt.md")).read()
    fresh, _ = read_log(batch.log_path(os.path.join(out, "no_prior"), "ado-proactive", 0))
    primed, _ = read_log(batch.log_path(os.path.join(out, "prior"), "ado-proactive", 0))
    shipped, _ = read_log(batch.log_path(os.path.join(out, "shipped_prior"), "ado-proactive", 0))
    # the primed runs start from the previous run's map and from the shipped prior, not
    # from the empty one, nor from each other's
    assert not np.array_equal(fresh["competence_map"][0], primed["competence_map"][0])
    assert not np.array_equal(fresh["competence_map"][0], shipped["competence_map"][0])
    assert not np.array_equal(primed["competence_map"][0], shipped["competence_map"][0])


@pytest.mark.slow
def test_two_worker_processes_give_the_same_episodes(first_run, tmp_path):
    """The spawn pool path: same logs as the in-process run (seed 0 of both selectors)."""
    out, rows = first_run
    par = compare(
        ENV,
        ["fixed-m1", "ado-proactive"],
        1,
        str(tmp_path),
        workers=2,
        env_kwargs=SHORT,
        progress=False,
    )
    assert [r["error"] for r in par] == [r["error"] for r in rows]


def test_logs_of_another_env_setting_are_not_reused(first_run):
    out, _ = first_run
    with pytest.raises(ValueError, match="recorded for another run"):
        compare(
            ENV, ["fixed-m1"], 1, out, workers=1, env_kwargs={"max_seconds": 3.0}, progress=False
        )


def test_bad_inputs_of_adapt_and_compare(tmp_path):
    from ado_gym.eval.adapt import adapt

    with pytest.raises(ValueError, match="--episodes"):
        adapt(ENV, str(tmp_path), episodes=0)
    with pytest.raises(ValueError, match="unknown env"):
        adapt("Foo-v0", str(tmp_path))
    with pytest.raises(ValueError, match="named course"):
        adapt("ADOOffroadProcedural-v0", str(tmp_path))
    with pytest.raises(ValueError, match="first-seed"):
        compare(ENV, ["fixed-m1"], 1, str(tmp_path), first_seed=-1)
    with pytest.raises(ValueError, match="share the log folder"):
        batch.plan_jobs(ENV, ["ppo:runs/a/m.zip", "ppo:runs_a/m.zip"], [0], str(tmp_path))


def test_changed_selector_weights_invalidate_its_logs(first_run, tmp_path, capsys):
    """A from=sweep.json selector whose sweep file changed is recorded again."""
    out, _ = first_run
    sweep_file = tmp_path / "sweep.json"
    point = {"mode": "proactive", "alpha": 1.0, "beta": 0.0, "gamma": 0.1}
    sweep_file.write_text(json.dumps({"operating_point": point}))
    spec = f"ado-proactive:from={sweep_file}"
    compare(ENV, [spec], 1, out, workers=1, env_kwargs=SHORT, progress=False)
    sweep_file.write_text(json.dumps({"operating_point": {**point, "gamma": 0.9}}))
    compare(ENV, [spec], 1, out, workers=1, env_kwargs=SHORT, progress=False)
    assert "recording it again" in capsys.readouterr().err


#: Short episodes on the procedural id: each seed drives its own hazards course.
PROCEDURAL = "ADOOffroadProcedural-v0"
PROCEDURAL_SHORT = {"planner": "lite", "perception": "privileged", "max_seconds": 0.5}


def test_compare_on_the_procedural_id_draws_each_path_on_the_course_it_drove(tmp_path, monkeypatch):
    """The logs name the course each seed drew (``course_seed``) and ``trajectories.jpg``
    draws every path on that course, also when the selectors' first seeds differ."""
    import gymnasium as gym
    import numpy as np

    from ado_gym.eval import compare as compare_module
    from ado_gym.eval import plots

    drawn = []
    real = plots.trajectories
    monkeypatch.setattr(
        plots, "trajectories", lambda paths, *a: drawn.append(paths) or real(paths, *a)
    )
    env = gym.make(PROCEDURAL, **PROCEDURAL_SHORT)
    driven = {}
    for seed in (1, 2):
        env.reset(seed=seed)
        driven[seed] = env.unwrapped.course
    env.close()
    assert driven[1].seed != driven[2].seed

    out = str(tmp_path / "a")
    compare(
        PROCEDURAL,
        ["fixed-m1", "fixed-m2"],
        1,
        out,
        workers=1,
        env_kwargs=PROCEDURAL_SHORT,
        first_seed=1,
        progress=False,
    )
    assert os.path.getsize(os.path.join(out, "trajectories.jpg")) > 0
    logs = batch.read_logs(batch.log_path(out, s, 1) for s in ("fixed-m1", "fixed-m2"))
    assert [m["course_seed"] for _, m in logs] == [driven[1].seed] * 2
    (tiles,) = drawn
    assert [label for label, *_ in tiles] == [
        plots.short_label(s) for s in ("fixed-m1", "fixed-m2")
    ]
    for _, course, xy, _ in tiles:
        assert (course.name, course.seed) == ("hazards", driven[1].seed)
        # the path starts at the course's start pose (jittered by at most 5 cm)
        assert np.hypot(*(xy[0] - np.asarray(driven[1].start[:2]))) < 0.1

    # fixed-m2's first seed is 2: its path is drawn on seed 2's course, not on fixed-m1's
    other = str(tmp_path / "b")
    compare(
        PROCEDURAL,
        ["fixed-m2"],
        1,
        other,
        workers=1,
        env_kwargs=PROCEDURAL_SHORT,
        first_seed=2,
        progress=False,
    )
    mixed = [logs[0], *batch.read_logs([batch.log_path(other, "fixed-m2", 2)])]
    rows = [{"selector": "fixed-m1"}, {"selector": "fixed-m2"}]
    drawn.clear()
    compare_module._trajectories(rows, mixed, str(tmp_path / "mixed.jpg"))
    (tiles,) = drawn
    assert [c.seed for _, c, _, _ in tiles] == [driven[1].seed, driven[2].seed]
    for (*_, xy, _), seed in zip(tiles, (1, 2), strict=True):
        assert np.hypot(*(xy[0] - np.asarray(driven[seed].start[:2]))) < 0.1


def test_a_drawn_course_without_its_seed_is_left_out_of_the_picture_with_a_reason(capsys):
    from ado_gym.eval.compare import _course_driven

    assert _course_driven({"course": "flat"}) == ("flat", None)
    assert _course_driven({"course": "hazards", "course_seed": 7}) == ("hazards", 7)
    assert "has no course_seed" in _course_driven({"course": "hazards", "course_seed": None})
    assert "unknown course 'moon'" in _course_driven({"course": "moon"})
