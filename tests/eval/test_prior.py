"""Competence priors fitted to episode logs (``eval.prior``, ``ado-gym fit-prior``)."""

import re

import numpy as np
import pytest

from ado_gym.cli import main
from ado_gym.errors import AdoGymError, ConfigError
from ado_gym.eval.logs import write_log
from ado_gym.eval.prior import fit_prior
from ado_gym.orchestration.competence import CompetenceMap
from tests.eval.test_metrics import hand_log


def training_log(
    path, errors, p_start, selector="fixed-m1", course="hazards", split="train", names=None
):
    """A format-2 log with the given per-cycle errors (C, 3) and responsibilities (C, 5)."""
    arrays, meta = hand_log()
    if names:
        arrays["model_names"] = np.array(names)
    cycles = len(errors)
    arrays.update(
        states=np.zeros((cycles, 12), np.float32),
        controls=np.zeros((cycles, 2), np.float32),
        cycle_model=np.zeros(cycles, int),
        cycle_errors=np.asarray(errors, float),
        cycle_replayed=np.asarray(errors) >= 0,
        cycle_p_start=np.asarray(p_start, float),
        cycle_overhead_ms=np.zeros(cycles),
        format_version=np.array(2),
    )
    meta = {**meta, "selector": selector, "course": course, "env_id": "ADOOffroadProcedural-v0"}
    meta["env_kwargs"] = {"course_split": split}
    path.parent.mkdir(parents=True, exist_ok=True)
    write_log(str(path), arrays, meta)


def two_logs(tmp_path):
    # log a: two sand windows (cluster 0) and one half-rock window; the first is unscored
    a_err = [[-1, -1, -1], [0.8, 0.6, 0.2], [0.6, 0.4, 0.2], [0.4, 0.2, 0.1]]
    a_p = [[0, 0, 0, 0, 0], [1, 0, 0, 0, 0], [1, 0, 0, 0, 0], [0.5, 0, 0, 0, 0.5]]
    # log b: one rock window; M2 not scored on it
    b_err = [[0.9, -1, 0.3]]
    b_p = [[0, 0, 0, 0, 1]]
    training_log(tmp_path / "logs" / "fixed-m1" / "seed_000.npz", a_err, a_p)
    training_log(tmp_path / "logs" / "fixed-m3" / "seed_000.npz", b_err, b_p, "fixed-m3")


def test_fit_is_the_responsibility_weighted_mean_and_variance_of_the_scored_windows(tmp_path):
    two_logs(tmp_path)
    prior, summary = fit_prior([str(tmp_path)])
    # M1 on sand: windows 0.8 (p 1), 0.6 (p 1), 0.4 (p 0.5) -> weight 2.5
    mean = (0.8 + 0.6 + 0.5 * 0.4) / 2.5
    var = (0.8**2 + 0.6**2 + 0.5 * 0.4**2) / 2.5 - mean**2
    assert prior.E_k[0, 0] == pytest.approx(mean) and prior.V_k[0, 0] == pytest.approx(var)
    assert prior.W_k[0, 0] == pytest.approx(2.5)
    # M1 on rock: 0.4 (p 0.5) and 0.9 (p 1); M2 on rock: its one scored window, 0.2
    assert prior.E_k[0, 4] == pytest.approx((0.5 * 0.4 + 0.9) / 1.5)
    assert prior.E_k[1, 4] == pytest.approx(0.2) and prior.V_k[1, 4] == pytest.approx(0.0)
    assert prior.W_k[1, 4] == pytest.approx(0.5)
    # clusters never seen keep weight 0: the env falls back to the global estimate there
    assert np.all(prior.W_k[:, 1:4] == 0)
    # global: every scored window alike
    assert prior.count.tolist() == [4, 3, 4]
    assert prior.E[2] == pytest.approx(np.mean([0.2, 0.2, 0.1, 0.3]))
    assert prior.V[1] == pytest.approx(np.var([0.6, 0.4, 0.2]))
    # C: the nominal latency as a fraction of the 20 ms control period
    assert prior.C == pytest.approx(np.array([2.7, 12.5, 17.4]) / 20)
    assert summary["episodes"] == {"fixed-m1": 1, "fixed-m3": 1}
    # the map saves and loads for this library and K
    prior.save(str(tmp_path / "prior.npz"))
    loaded = CompetenceMap.load(str(tmp_path / "prior.npz"), ("M1", "M2", "M3"), 5)
    assert np.array_equal(loaded.E_k, prior.E_k) and np.array_equal(loaded.W_k, prior.W_k)


def test_held_out_courses_are_refused_unless_asked(tmp_path):
    err, p = [[0.5, 0.4, 0.3]], [[1, 0, 0, 0, 0]]
    training_log(tmp_path / "test" / "a.npz", err, p, split="test")
    training_log(tmp_path / "pg" / "a.npz", err, p, course="proving_ground")
    for folder, where in (("test", "hazards (test split)"), ("pg", "proving_ground")):
        with pytest.raises(ConfigError, match=re.escape(f"held-out courses ({where}")):
            fit_prior([str(tmp_path / folder)])
        prior, _ = fit_prior([str(tmp_path / folder)], held_out=True)
        assert prior.E_k[0, 0] == pytest.approx(0.5)


def test_unusable_logs_are_one_clear_error(tmp_path):
    with pytest.raises(AdoGymError, match="neither a log file nor a folder"):
        fit_prior([str(tmp_path / "none")])
    arrays, meta = hand_log()  # format 1: no per-cycle errors
    (tmp_path / "old").mkdir()
    write_log(str(tmp_path / "old" / "a.npz"), arrays, meta)
    with pytest.raises(ConfigError, match="log format 1"):
        fit_prior([str(tmp_path / "old")])
    training_log(tmp_path / "mixed" / "a.npz", [[0.5, 0.4, 0.3]], [[1, 0, 0, 0, 0]])
    training_log(
        tmp_path / "mixed" / "b.npz", [[0.5, 0.4, 0.3]], [[1, 0, 0, 0, 0]], names=["M1", "M2", "M4"]
    )
    with pytest.raises(ConfigError, match="different model libraries or cluster counts"):
        fit_prior([str(tmp_path / "mixed")])


def test_fit_prior_command_writes_a_map_the_env_loads(tmp_path, capsys):
    two_logs(tmp_path)
    out = tmp_path / "prior.npz"
    assert main(["fit-prior", str(tmp_path / "logs"), "--out", str(out)]) == 0
    text = capsys.readouterr().out
    assert "| M1 |" in text and "4 rock" in text and f"competence_prior='{out}'" in text
    CompetenceMap.load(str(out), ("M1", "M2", "M3"), 5)
    assert main(["fit-prior", str(tmp_path / "none"), "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert err.startswith("ado-gym fit-prior: error: ") and len(err.splitlines()) == 1
