"""``benchmarks/check_unchanged.py`` fingerprints logs by what the code computed: the clock's
metadata (an episode's wall time) is left out, every array and every other field is in."""

import json
import os
import sys

import numpy as np
import pytest

sys.path.insert(0, os.path.join(os.path.dirname(os.path.dirname(__file__)), "benchmarks"))

import check_unchanged  # noqa: E402


def _log(folder, wall_s, x, seed=0):
    os.makedirs(folder, exist_ok=True)
    meta = json.dumps({"seed": seed, "wall_s": wall_s, "metrics": {"success": True}})
    np.savez(os.path.join(folder, "seed_000.npz"), meta=np.array(meta), x=np.asarray(x))
    return check_unchanged._log_lines("t", folder)


def test_two_runs_differing_only_in_wall_time_have_one_fingerprint(tmp_path):
    first = _log(tmp_path / "a", 14.9, [1.0, 2.0])
    assert first == _log(tmp_path / "b", 17.2, [1.0, 2.0])
    assert first != _log(tmp_path / "c", 14.9, [1.0, 2.5])  # an array changed
    assert first != _log(tmp_path / "d", 14.9, [1.0, 2.0], seed=1)  # other metadata changed


def test_a_failing_run_is_one_error_line(capsys):
    code = (
        "import sys; print('Traceback ...', file=sys.stderr); "
        "print('boom', file=sys.stderr); sys.exit(3)"
    )
    with pytest.raises(SystemExit) as exit_:
        check_unchanged._run([sys.executable, "-c", code], "ado-gym compare --env X")
    assert exit_.value.code == 2
    err = capsys.readouterr().err
    assert err == "check_unchanged.py: error: ado-gym compare --env X failed (exit 3): boom\n"
