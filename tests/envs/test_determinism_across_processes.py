"""The same seed gives the same episode in another process: an ADO episode that drives
into the test bunker (``tests/envs/hazard_episode.py``), run here, in a spawned worker and
in a second interpreter, agrees bit for bit: actions, rewards, observations, executed
states and controls, counterfactual errors and the outcome."""

import multiprocessing
import os
import pathlib
import subprocess
import sys

import numpy as np

from tests.courses import bunker_course
from tests.envs.hazard_episode import hazard_episode

ROOT = pathlib.Path(__file__).resolve().parents[2]


def test_an_episode_into_the_bunker_repeats_in_a_spawned_worker_and_another_interpreter(
    tmp_path,
):
    out = tmp_path / "episode.npz"
    env = {
        **os.environ,
        "PYTHONPATH": os.pathsep.join([str(ROOT), os.environ.get("PYTHONPATH", "")]),
    }
    interpreter = subprocess.Popen(
        [sys.executable, "-m", "tests.envs.hazard_episode", str(out)],
        cwd=ROOT,
        env=env,
        stderr=subprocess.PIPE,
        text=True,
    )
    with multiprocessing.get_context("spawn").Pool(1) as pool:
        spawned = pool.apply_async(hazard_episode)
        here = hazard_episode()
        spawned = spawned.get()
    _, err = interpreter.communicate()
    assert interpreter.returncode == 0, err
    with np.load(out) as data:
        other = dict(data)
    (hazard,) = bunker_course().hazards
    assert float(here["progress_m"]) > hazard.s_start  # it reached the bunker
    assert len(here["action"]) > 3 and here["states"].shape[1] == 12
    for name, run in (("spawned worker", spawned), ("second interpreter", other)):
        assert set(run) == set(here), name
        for key in here:
            np.testing.assert_array_equal(run[key], here[key], err_msg=f"{name}: {key}")
