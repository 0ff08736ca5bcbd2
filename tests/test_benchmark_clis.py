"""Bad arguments to the benchmark scripts end in one error line (``SCRIPT.py: error: ...``,
exit status 2), before any measurement: a count of zero, a missing or foreign file, an
unknown id, course or selector. Each script is run as ``__main__`` in this process."""

import os
import runpy
import sys

import pytest

BENCH = os.path.join(os.path.dirname(os.path.dirname(os.path.abspath(__file__))), "benchmarks")
README = os.path.join(os.path.dirname(BENCH), "README.md")

CASES = [
    ("bench_sim", ["--seconds", "0"], "--seconds: must be in (0, inf)"),
    ("bench_env", ["--steps", "0"], "--steps: must be in [1, inf)"),
    ("bench_env", ["--baseline-course", "nope"], "--baseline-course: invalid choice"),
    ("bench_sweep", ["--loop-configs", "0"], "--loop-configs: must be in [1,"),
    ("bench_sweep", ["--log", README], "is corrupt or not a valid file"),
    ("bench_bandits", ["/nonexistent.npz"], "is neither a log file nor a folder of logs"),
    ("bench_bandits", [README], "no decision of these logs has every model scored"),
    ("bench_malloc", ["--rounds", "0"], "--rounds: must be in [1, inf)"),
    ("bench_replay", ["--dataset", "/nonexistent.h5"], "does not exist or is not a file"),
    ("bench_soak", ["--env", "nope"], "--env: invalid choice"),
    ("bench_train_selector", ["--timesteps", "0"], "--timesteps: must be in [1, inf)"),
    ("bench_branches", ["--seconds", "-1"], "--seconds: must be in (0, 60]"),
    ("bench_backends", ["--out", BENCH], "is a folder; give a file name"),
    ("fast_budget", ["--budgets", "default"], "a budget is KxH (samples x horizon, e.g. 500x30)"),
    ("fast_budget", ["--budgets", "3"], "got '3'"),
    ("fast_budget", ["--selectors", "nope"], "unknown selector 'nope'"),
    ("check_unchanged", ["--out", README], "is a file; give a folder"),
    ("bench_orchestration", ["--cycles", "10"], "--cycles must be at least"),
]


@pytest.mark.parametrize(
    "script, args, message", CASES, ids=[f"{s} {' '.join(a)}" for s, a, _ in CASES]
)
def test_a_bad_argument_is_one_error_line(script, args, message, monkeypatch, capsys):
    path = os.path.join(BENCH, f"{script}.py")
    monkeypatch.syspath_prepend(BENCH)
    monkeypatch.setattr(sys, "argv", [path, *args])
    with pytest.raises(SystemExit) as exit_:
        runpy.run_path(path, run_name="__main__")
    err = capsys.readouterr().err
    assert exit_.value.code == 2, err
    assert "Traceback" not in err
    last = [line for line in err.splitlines() if line.strip()][-1]
    assert last.startswith(f"{script}.py: error: ") and message in last, err
