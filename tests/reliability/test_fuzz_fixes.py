"""Regression tests of what the fuzz run (``benchmarks/fuzz.py``) found: each input ended
in a traceback before its fix and ends in one line now."""

import contextlib
import copy
import io
import json
import os
import sys

import pytest

sys.path.insert(0, os.path.join(os.path.dirname(__file__), os.pardir, os.pardir, "benchmarks"))
import bad_inputs  # noqa: E402

from ado_gym.errors import ArtifactError  # noqa: E402
from ado_gym.eval.curves import read_seeds  # noqa: E402
from ado_gym.eval.logs import LogError  # noqa: E402

SEEDS = {
    "algo": "ppo",
    "selected_seed": 0,
    "seeds": {
        "0": {"timesteps": [0, 100], "validation_return": [0.1, 0.5]},
        "1": {"timesteps": [0, 100], "validation_return": [0.2, 0.4]},
    },
}


def _seeds_run(tmp_path, doc) -> str:
    (tmp_path / "seeds.json").write_text(json.dumps(doc))
    return str(tmp_path)


def _changed(path, value):
    doc = copy.deepcopy(SEEDS)
    node = doc
    for key in path[:-1]:
        node = node[key]
    if value is ...:
        del node[path[-1]]
    else:
        node[path[-1]] = value
    return doc


def test_a_valid_seeds_file_reads(tmp_path):
    assert read_seeds(_seeds_run(tmp_path, SEEDS)) == SEEDS


@pytest.mark.parametrize(
    "path, value, words",
    [
        (("seeds", "0", "validation_return", 0), {}, "validation_return[0] must be"),
        (("seeds", "1", "timesteps", 1), "100", "timesteps[1] must be an int"),
        (("selected_seed",), ..., "selected_seed must be an int"),
        (("algo",), 3, "algo must be a string"),
        (("seeds", "0", "validation_return"), [0.1], "1 returns for 2 timesteps"),
        (("seeds",), {}, "lists no seeds"),
        (("seeds", "0", "validation_return", 1), -1e308, "not a finite return"),
        (("seeds", "0", "validation_return", 1), float("nan"), "not a finite return"),
        (("selected_seed",), 7, "selected_seed 7 is not one of the seeds"),
        (("seeds",), {"x": {"timesteps": [], "validation_return": []}}, "'x' is not an int"),
    ],
)
def test_seeds_of_the_wrong_type_are_one_error(tmp_path, path, value, words):
    """learning-curve and summarize_curves raised TypeError, KeyError or ValueError here."""
    with pytest.raises(ArtifactError, match="seeds file") as err:
        read_seeds(_seeds_run(tmp_path, _changed(path, value)))
    assert words in str(err.value) and "\n" not in str(err.value)


@pytest.fixture
def logs_without_traversal(tmp_path):
    """A compare-like folder whose one log lacks ``meta.metrics.traversal_s``."""
    logs = tmp_path / "logs"
    logs.mkdir()
    metrics = {"success": True, "return": 1.0, "outcome": "success", "error_mean": 0.1}
    bad_inputs.small_log(str(logs / "seed_000.npz"), meta={"metrics": metrics})
    return tmp_path


def test_stats_refuses_a_log_without_a_metric_it_averages(logs_without_traversal, tmp_path):
    """``ado-gym stats`` raised KeyError: 'traversal_s' from eval.metrics."""
    from ado_gym.cli import main

    err = io.StringIO()
    with contextlib.redirect_stderr(err):
        rc = main(["stats", str(logs_without_traversal), "--out", str(tmp_path / "o")])
    lines = err.getvalue().strip().splitlines()
    assert rc == 2 and len(lines) == 1
    assert "meta.metrics.error_var missing" in lines[0] and "fixed-m1" in lines[0]
    assert not (tmp_path / "o" / "stats.json").exists()


def test_require_metrics_names_a_string_metric():
    from ado_gym.eval.logs import require_metrics

    meta = {"selector": "s", "seed": 3, "metrics": {"a": 1.0, "b": "slow"}}
    require_metrics([meta], "RUN", ["a"])
    with pytest.raises(LogError, match=r"seed 3\) has meta.metrics.b 'slow', not a number"):
        require_metrics([meta], "RUN", ["a", "b"])


def test_report_refuses_a_log_without_a_metric_it_averages(logs_without_traversal):
    """``ado-gym report`` of a compare folder without stats.md computes them: KeyError."""
    from ado_gym.eval.report import build_report

    (logs_without_traversal / "compare.md").write_text("# compare\n\n| selector |\n")
    with pytest.raises(LogError, match="meta.metrics.error_var missing"):
        build_report(str(logs_without_traversal))
    assert not (logs_without_traversal / "report.md").exists()


def _log_with(tmp_path, **changes) -> str:
    """A valid log (``bad_inputs.small_log``) with arrays replaced by ``changes``."""
    import numpy as np

    from ado_gym.eval.logs import read_log, write_log

    path = bad_inputs.small_log(str(tmp_path / "log.npz"))
    arrays, meta = read_log(path)
    arrays.update({k: np.asarray(v) for k, v in changes.items()})
    write_log(path, arrays, meta)
    return path


@pytest.mark.parametrize(
    "changes, words",
    [
        ({"format_version": [2]}, "format_version has shape (1,), expected ()"),
        ({"model_names": "M1"}, "model_names has shape (), expected ('*',)"),
        ({"model_names": [1, 2, 3]}, "model_names has dtype int64"),
        ({"start_time_s": 1j}, "start_time_s has dtype complex128"),
        ({"start_terrain_class": 0.5}, "start_terrain_class has dtype float64"),
        ({"replay_ms": [0.6, 1.9]}, "replay_ms has shape (2,), expected (3,)"),
        ({"model_latency_ms": [2.7, -1.0, 17.4]}, "model_latency_ms has values below 0"),
        ({"inactive_every": 0}, "inactive_every has values below 1"),
    ],
)
def test_log_constants_of_the_wrong_shape_or_dtype_are_one_error(tmp_path, changes, words):
    """ope and dataset raised TypeError (``int()`` of a (1,) array, ``len()`` of a 0-d
    array, ``float()`` of a complex) on these logs."""
    from ado_gym.eval.logs import read_log

    path = _log_with(tmp_path, **changes)
    with pytest.raises(LogError, match="log ") as err:
        read_log(path)
    assert words in str(err.value) and "\n" not in str(err.value)


def test_a_valid_log_still_reads(tmp_path):
    from ado_gym.eval.logs import read_log

    arrays, meta = read_log(_log_with(tmp_path))
    assert list(arrays["model_names"]) == ["M1", "M2", "M3"] and meta["selector"] == "fixed-m1"


def test_sweep_of_a_log_without_env_id_is_one_error(tmp_path):
    """``load_sweep_logs`` indexed ``m["env_id"]``: a KeyError traceback."""
    from ado_gym.eval.sweep.files import load_sweep_logs

    logs = tmp_path / "logs"
    logs.mkdir()
    bad_inputs.small_log(str(logs / "seed_000.npz"), meta={"env_id": ...})
    with pytest.raises(LogError, match="env_id"):
        load_sweep_logs([str(logs)])
