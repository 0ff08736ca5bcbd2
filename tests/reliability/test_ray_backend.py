"""The Ray backend on a two-node local cluster (``ray.cluster_utils.Cluster``).

Same seeds give the same logs and tables as the local backend; a worker killed
mid-episode is retried and its episode's log is complete, with nothing half-written in
the folder; a rerun of a finished folder runs nothing; the sweep in grid chunks equals
the local sweep. Skipped only where Ray is not installed (CI installs the ``ray`` extra).
"""

import glob
import json
import os

import numpy as np
import pytest

ray = pytest.importorskip("ray")

from ray.cluster_utils import Cluster  # noqa: E402

from ado_gym.eval import batch  # noqa: E402
from ado_gym.eval.compare import compare  # noqa: E402
from ado_gym.eval.logs import read_log  # noqa: E402

ENV = "ADOOffroadFast-v0"
SHORT = {"max_seconds": 2.0, "course": "flat"}  # the small course: resets are cheap
SELECTORS = ["fixed-m1", "ado-proactive"]
SEEDS = 1  # each worker builds its env once (~5 s): one seed keeps the file under a minute
ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))


@pytest.fixture(scope="module")
def cluster():
    """A head and a second node, one CPU each; workers import ``tests.*`` (PYTHONPATH)."""
    old = os.environ.get("PYTHONPATH")
    os.environ["PYTHONPATH"] = os.pathsep.join(p for p in (ROOT, old) if p)
    for var in ("OMP_NUM_THREADS", "MKL_NUM_THREADS"):
        os.environ.setdefault(var, "1")
    c = Cluster(initialize_head=True, head_node_args={"num_cpus": 1, "include_dashboard": False})
    c.add_node(num_cpus=1)
    ray.init(address=c.address, logging_level="ERROR")
    try:
        c.wait_for_nodes()
        yield c
    finally:
        ray.shutdown()
        c.shutdown()
        if old is None:
            os.environ.pop("PYTHONPATH", None)
        else:
            os.environ["PYTHONPATH"] = old


@pytest.fixture(scope="module")
def local_run(tmp_path_factory):
    out = str(tmp_path_factory.mktemp("local"))
    rows = compare(ENV, SELECTORS, SEEDS, out, workers=1, env_kwargs=SHORT, progress=False)
    return out, rows


@pytest.fixture(scope="module")
def ray_run(cluster, tmp_path_factory):
    out = str(tmp_path_factory.mktemp("ray"))
    rows = compare(ENV, SELECTORS, SEEDS, out, env_kwargs=SHORT, progress=False, backend="ray")
    return out, rows


def _table(out):
    with open(os.path.join(out, "compare.json")) as fh:
        return json.load(fh)["rows"]


def test_two_nodes_are_up(cluster):
    alive = [n for n in ray.nodes() if n["Alive"]]
    assert len(alive) == 2
    assert ray.cluster_resources()["CPU"] == 2


def test_ray_and_local_give_the_same_logs_tables_and_statistics(local_run, ray_run):
    (lo, lrows), (ro, rrows) = local_run, ray_run
    assert json.dumps(lrows) == json.dumps(rrows)  # text: NaN == NaN
    assert json.dumps(_table(lo)) == json.dumps(_table(ro))
    for name in ("compare.md", "stats.md"):
        assert open(os.path.join(lo, name)).read() == open(os.path.join(ro, name)).read()
    for sel in SELECTORS:
        for seed in range(SEEDS):
            a, ma = read_log(batch.log_path(lo, sel, seed))
            b, mb = read_log(batch.log_path(ro, sel, seed))
            assert ma.pop("wall_s") > 0 and mb.pop("wall_s") > 0  # measured, so it differs
            assert json.dumps(ma) == json.dumps(mb)
            assert a.keys() == b.keys()
            for key in a:
                np.testing.assert_array_equal(a[key], b[key], err_msg=key)


def test_a_rerun_of_a_finished_folder_runs_nothing(ray_run, monkeypatch):
    out, rows = ray_run
    stamps = {p: os.stat(p).st_mtime_ns for p in glob.glob(f"{out}/logs/*/*.npz")}
    submitted = []
    real = batch.run_tasks
    monkeypatch.setattr(
        batch,
        "run_tasks",
        lambda fn, todo, *a, **k: submitted.extend(todo) or real(fn, todo, *a, **k),
    )
    again = compare(ENV, SELECTORS, SEEDS, out, env_kwargs=SHORT, progress=False, backend="ray")
    assert submitted == [] and json.dumps(again) == json.dumps(rows)
    assert {p: os.stat(p).st_mtime_ns for p in stamps} == stamps


def test_a_worker_killed_mid_episode_is_retried_and_its_log_is_complete(
    cluster, local_run, tmp_path
):
    marker = tmp_path / "killed.pid"
    spec = f"tests.reliability.ray_plugins:DiesOnce:marker={marker}"
    out = str(tmp_path / "out")
    rows = compare(ENV, [spec], 1, out, env_kwargs=SHORT, progress=False, backend="ray")
    assert marker.exists()  # the first attempt did die (SIGKILL of its worker process)
    killed = int(marker.read_text())
    assert rows[0]["episodes"] == 1
    arrays, meta = read_log(batch.log_path(out, spec, 0))
    assert meta["metrics"]["traversal_s"] == pytest.approx(SHORT["max_seconds"], abs=0.05)
    # the retried episode is the whole episode: fixed-m1's, decision for decision
    ref, _ = read_log(batch.log_path(local_run[0], "fixed-m1", 0))
    np.testing.assert_array_equal(arrays["action"], ref["action"])
    np.testing.assert_array_equal(arrays["states"], ref["states"])
    assert not glob.glob(f"{out}/**/.tmp-*", recursive=True)  # nothing half-written
    assert killed != os.getpid()


def test_a_task_error_comes_back_as_itself(cluster):
    from ado_gym.backends import run_tasks
    from ado_gym.errors import ConfigError

    with pytest.raises(ConfigError, match="valid selectors"):
        run_tasks(_bad_selector, ["nope"], backend="ray")


def _bad_selector(spec):
    from ado_gym.policies.base import make_selector

    return make_selector(spec)


def test_sweep_in_chunks_on_ray_equals_the_local_sweep(cluster, local_run):
    from ado_gym.eval.sweep.files import load_sweep_logs, sweep_modes
    from ado_gym.eval.sweep.grid import MODES

    logs = load_sweep_logs([os.path.join(local_run[0], "logs")])
    grid = np.stack(np.meshgrid(*[np.linspace(0, 1, 9)] * 3), -1).reshape(-1, 3)  # 729
    names = ["M1", "M2", "M3"]
    here = sweep_modes(logs, MODES, names, grid=grid)
    there = sweep_modes(logs, MODES, names, backend="ray", grid=grid, chunk=200)
    for a, b in zip(here, there, strict=True):
        for key in ("alpha", "beta", "gamma", "error", "inference_ms", "switch_rate"):
            np.testing.assert_array_equal(getattr(a, key), getattr(b, key), err_msg=key)
        assert (a.steps, a.logs, a.exact_checks) == (b.steps, b.logs, b.exact_checks)


def test_train_seeds_on_ray_equals_the_local_runs(cluster, tmp_path):
    from ado_gym.training.seeds import train_seeds
    from ado_gym.training.train_selector import TrainConfig
    from tests.training.test_seeds import CFG

    cfg = TrainConfig(seed=0, **{**CFG, "timesteps": 256, "eval_freq": 128})
    here = train_seeds(cfg, 2, str(tmp_path / "local"))
    there = train_seeds(cfg, 2, str(tmp_path / "ray"), backend="ray")
    for s in ("0", "1"):  # the same training, whoever ran it (wall times aside)
        for key in ("timesteps", "validation_return"):
            assert here["seeds"][s][key] == there["seeds"][s][key]
    assert here["selected_seed"] == there["selected_seed"]
    assert sorted(f for f in os.listdir(tmp_path / "ray") if f != ".ado-gym.lock") == [
        "model.zip",
        "seed_000",
        "seed_001",
        "seeds.json",
    ]
