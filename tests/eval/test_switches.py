import json
import subprocess
import sys
from types import SimpleNamespace

import numpy as np
import pytest

from ado_gym.errors import ConfigError
from ado_gym.eval.logs import write_log
from ado_gym.eval.switches import format_switch_points, hazard_leads, switch_points
from ado_gym.terrain.courses import make_course
from tests.eval.test_metrics import hand_log


def _hazard(kind, a, b):
    return SimpleNamespace(kind=kind, s_start=a, s_end=b)


def test_lead_is_how_far_before_the_onset_the_hazards_model_took_over():
    arrays = {
        "progress_m": np.arange(12, dtype=float),  # 1 m per step
        "action": np.array([0, 0, 0, 2, 2, 2, 2, 0, 0, 1, 2, 2]),
    }
    rows = hazard_leads(arrays, [_hazard("bunker", 5.0, 6.0), _hazard("rock", 8.5, 11.0)])
    # bunker: M3 from the step after progress 2 m -> on it 3 m before the 5 m onset
    assert rows[0] == {
        "kind": "bunker",
        "s_start": 5.0,
        "s_end": 6.0,
        "entered_on": 2,
        "model": 2,
        "lead_m": 3.0,
    }
    # rock: entered on M2 (step at 9 m), M3 only from the step after 9 m: 0.5 m inside
    assert rows[1]["entered_on"] == 1 and rows[1]["model"] == 2 and rows[1]["lead_m"] == -0.5
    # a hazard never reached has no row; a joint action's model column is used
    arrays["action"] = np.stack([arrays["action"], np.zeros(12, int)], 1)
    assert len(hazard_leads(arrays, [_hazard("far", 50.0, 51.0), _hazard("b", 5.0, 6.0)])) == 1


def _proving_ground_log(tmp_path, name="ado-proactive"):
    arrays, meta = hand_log()
    course = make_course("proving_ground")
    first = course.hazards[0]  # the sand flat
    arrays["progress_m"] = np.linspace(first.s_start - 2.0, first.s_start + 1.0, 6)
    meta = {**meta, "course": "proving_ground", "selector": name}
    path = tmp_path / "logs" / name / "seed_0.npz"
    path.parent.mkdir(parents=True)
    write_log(str(path), arrays, meta)
    return first


def test_switch_points_command_writes_the_table_json_and_figure(tmp_path):
    first = _proving_ground_log(tmp_path)
    result = switch_points([str(tmp_path)])
    row = result["episodes"][0]["hazards"][0]
    assert row["kind"] == first.kind and row["model"] == 2 and row["entered_on"] == 2
    # hand_log switches M1 -> M3 after its third step (0.6 m steps): 0.8 m before the onset
    assert row["lead_m"] == pytest.approx(0.8, abs=0.01)
    assert "| sand_flat |" in format_switch_points(result)
    out = tmp_path / "out"
    done = subprocess.run(
        [
            sys.executable,
            "-m",
            "ado_gym.cli",
            "switch-points",
            str(tmp_path / "logs"),
            "--out",
            str(out),
        ],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert done.returncode == 0, done.stderr
    assert (out / "switches.png").stat().st_size > 1000
    saved = json.loads((out / "switches.json").read_text())
    assert saved["episodes"][0]["switches"] == [[round(first.s_start - 0.8, 2), 0, 2]]


def test_bad_inputs_are_one_line_errors(tmp_path):
    with pytest.raises(ConfigError, match="neither a log file nor a folder"):
        switch_points([str(tmp_path / "missing")])
    with pytest.raises(ConfigError, match="no episode logs"):
        switch_points([str(tmp_path)])
    _proving_ground_log(tmp_path)
    with pytest.raises(ConfigError, match="no episode of selector 'fixed-m3'"):
        switch_points([str(tmp_path)], "fixed-m3")
    arrays, meta = hand_log()
    write_log(str(tmp_path / "drawn.npz"), arrays, {**meta, "course": "hazards"})
    with pytest.raises(ConfigError, match="needs a named course"):
        switch_points([str(tmp_path / "drawn.npz")])
