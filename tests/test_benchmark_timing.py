"""The benchmarks' timing helper: bursts of calls in turn, first and warm times."""

import os
import sys

import pytest

sys.path.insert(0, os.path.join(os.path.dirname(__file__), os.pardir, "benchmarks"))
from timing import first_and_warm, interleaved_bursts_ms, interleaved_ms  # noqa: E402


def test_bursts_call_each_function_in_turn_and_split_first_from_warm():
    calls = []
    fns = {"a": lambda: calls.append("a"), "b": lambda: calls.append("b")}
    bursts = interleaved_bursts_ms(fns, repeats=2, burst=3, warmup=1)
    assert calls == ["a", "b"] + ["a"] * 3 + ["b"] * 3 + ["a"] * 3 + ["b"] * 3
    assert {name: [len(turn) for turn in turns] for name, turns in bursts.items()} == {
        "a": [3, 3],
        "b": [3, 3],
    }
    firsts, warm = first_and_warm(bursts)
    assert firsts["a"] == [turn[0] for turn in bursts["a"]]
    assert warm["b"] == [turn[-1] for turn in bursts["b"]]
    assert all(ms >= 0 for turns in bursts.values() for turn in turns for ms in turn)


def test_single_calls_and_bad_burst():
    calls = []
    times = interleaved_ms(
        {"a": lambda: calls.append("a"), "b": lambda: calls.append("b")}, repeats=3, warmup=0
    )
    assert calls == ["a", "b"] * 3 and [len(v) for v in times.values()] == [3, 3]
    with pytest.raises(ValueError, match="burst"):
        interleaved_bursts_ms({"a": lambda: None}, repeats=1, burst=0)


def test_run_options_runs_and_spread(monkeypatch):
    import argparse

    from timing import add_run_options, parse_run_options, spaced_runs, spread

    parser = argparse.ArgumentParser()
    add_run_options(parser, repeats=7, calls="calls")
    monkeypatch.setattr(sys, "argv", ["bench", "--runs", "3"])
    args = parse_run_options(parser)
    assert (args.repeats, args.burst, args.runs, args.interval) == (7, 3, 3, 0.0)
    monkeypatch.setattr(sys, "argv", ["bench", "--interval", "-1"])
    with pytest.raises(SystemExit):
        parse_run_options(parser)
    count = iter(range(10))
    assert list(spaced_runs(lambda: next(count), runs=3, interval=0.0)) == [0, 1, 2]
    assert spread([3.0, 1.0, 2.5]) == "1.00 / 2.50 / 3.00"
    assert spread([3.0, 1.0], digits=1) == "1.0 / 2.0 / 3.0"


def test_episode_timers_charge_each_part_its_own_time():
    from bench_episode import Timers

    timers = Timers()

    def busy(seconds):
        import time

        end = time.process_time() + seconds
        while time.process_time() < end:
            pass

    inner = timers.wrap(lambda args, stack: "inner", lambda: busy(0.03))

    def outer_fn():
        busy(0.02)
        inner()
        inner()

    outer = timers.wrap(lambda args, stack: "outer", outer_fn)
    outer()  # the timers are off: nothing is charged
    assert not timers.own and not timers.calls
    timers.on = True
    outer()
    assert timers.calls == {"outer": 1, "inner": 2}
    assert timers.own["inner"] >= 0.06
    # the outer part is charged its own 20 ms, not the 60 ms of the inner calls
    assert 0.02 <= timers.own["outer"] < 0.05
    assert not timers.stack
