"""The machinery behind the reliability guarantees: worker pools, one-unit installs, locks,
long names, and policy files that load without unpickling yet act exactly as SB3's."""

import os
import signal
import subprocess
import sys
import zipfile

import gymnasium as gym
import numpy as np
import pytest
import torch

from ado_gym import io as aio
from ado_gym.errors import AdoGymError, ArtifactError
from ado_gym.workers import Interrupted, run_pool


def _square(x):
    return x * x


def _fail_on_three(x):
    if x == 3:
        raise ValueError("three")
    return x


def test_run_pool_returns_results_in_task_order_with_two_workers():
    seen = []
    out = run_pool(_square, range(7), 2, on_result=lambda i, r: seen.append(i))
    assert out == [x * x for x in range(7)] and sorted(seen) == list(range(7))


def test_a_failing_task_stops_the_pool_and_raises_its_error():
    with pytest.raises(ValueError, match="three"):
        run_pool(_fail_on_three, range(6), 2)
    assert not [p for p in __import__("multiprocessing").active_children() if p.is_alive()]


def test_interrupted_carries_the_shell_exit_code():
    exc = Interrupted(signal.SIGTERM, "collect")
    assert isinstance(exc, AdoGymError) and exc.exit_code == 143 and "collect" in str(exc)


# SIGTERM to this process right after a worker is exec'd and before the parent has written
# the worker's start-up data down its pipe: the moment a real SIGTERM can land mid-spawn.
_SIGTERM_MID_SPAWN = """
import multiprocessing.util as util, os, signal, sys
from ado_gym.workers import run_pool
spawn = util.spawnv_passfds
def spawn_then_sigterm(path, args, passfds):
    pid = spawn(path, args, passfds)
    if "spawn_main" in repr(args):  # a pool worker, not the resource tracker
        os.kill(os.getpid(), signal.SIGTERM)
    return pid
util.spawnv_passfds = spawn_then_sigterm
try:
    run_pool(abs, range(4), 2, what="test run")
except Exception as e:
    print("error:", e, file=sys.stderr)
    sys.exit(getattr(e, "exit_code", 2))
"""


def test_a_sigterm_that_lands_mid_spawn_ends_the_run_in_one_line():
    r = subprocess.run(
        [sys.executable, "-c", _SIGTERM_MID_SPAWN],
        capture_output=True,
        text=True,
        timeout=120,
        env={**os.environ, "OMP_NUM_THREADS": "1"},
    )
    lines = [ln for ln in r.stderr.splitlines() if ln.strip()]
    assert r.returncode == 128 + signal.SIGTERM, r.stderr
    assert lines == [
        "error: test run interrupted by SIGTERM; finished work is kept: "
        "rerun the same command to resume"
    ], r.stderr


def test_install_folder_replaces_the_set_as_one_unit(tmp_path):
    dest = tmp_path / "weights"
    aio.install_folder(dest, {"a.npz": b"1", "b.npz": b"2"})
    aio.install_folder(dest, {"a.npz": b"3", "b.npz": b"4", "metadata.json": b"{}"})
    assert {p.name: p.read_bytes() for p in dest.iterdir()} == {
        "a.npz": b"3",
        "b.npz": b"4",
        "metadata.json": b"{}",
    }
    assert [p.name for p in tmp_path.iterdir()] == ["weights"]  # no temp folder left


def test_atomic_write_handles_names_near_the_limit_and_leaves_no_temp(tmp_path):
    name = "x" * 255
    aio.atomic_write_text(tmp_path / name, "ok")
    assert (tmp_path / name).read_text() == "ok" and os.listdir(tmp_path) == [name]


def test_check_writable_refuses_before_any_work(tmp_path):
    (tmp_path / "f").write_text("")
    assert aio.check_writable(str(tmp_path / "new" / "deeper" / "out.json"))
    with pytest.raises(AdoGymError, match="is a folder"):
        aio.check_writable(str(tmp_path), "--json")
    with pytest.raises(AdoGymError, match="is a file"):
        aio.check_writable(str(tmp_path / "f"), "--out", folder=True)
    with pytest.raises(AdoGymError, match="is a file, not a folder"):
        aio.check_writable(str(tmp_path / "f" / "x.png"), "--out")
    assert not (tmp_path / "new").exists()  # checking wrote nothing


def test_folder_lock_is_exclusive_across_processes_and_released_on_exit(tmp_path):
    code = (
        "import sys; from ado_gym.io import FolderLock; FolderLock(sys.argv[1]).acquire(); "
        "print('held', flush=True); sys.stdin.read()"
    )
    holder = subprocess.Popen(
        [sys.executable, "-c", code, str(tmp_path)],
        stdin=subprocess.PIPE,
        stdout=subprocess.PIPE,
        text=True,
    )
    try:
        assert holder.stdout.readline().strip() == "held"
        with pytest.raises(AdoGymError, match=f"in use by .*pid {holder.pid}"):
            aio.FolderLock(tmp_path, "ado-gym compare").acquire()
    finally:
        holder.kill()
        holder.wait()
    with aio.FolderLock(tmp_path):  # the dead holder's lock is gone with it
        pass


def test_training_commands_do_not_write_into_the_package_by_default():
    from ado_gym.dynamics.weights import WEIGHTS_DIR
    from ado_gym.perception.classifier import DEFAULT_PARAMS_PATH
    from ado_gym.training import train_perception as ptrain
    from ado_gym.training.train_models import DEFAULT_OUT, out_dir_for

    assert out_dir_for(None) == DEFAULT_OUT and not os.path.abspath(DEFAULT_OUT).startswith(
        os.path.dirname(WEIGHTS_DIR)
    )
    assert out_dir_for(None, install=True) == WEIGHTS_DIR and out_dir_for("x", True) == "x"
    assert os.path.abspath(ptrain.DEFAULT_OUT) != os.path.abspath(DEFAULT_PARAMS_PATH)


class _TinyEnv(gym.Env):
    """The selector observation layout without any simulation (for saving an SB3 model)."""

    def __init__(self):
        from ado_gym.envs.observation import VEHICLE_HIGH, VEHICLE_LOW

        box = gym.spaces.Box
        self.observation_space = gym.spaces.Dict(
            {
                "competence": box(0, 10, (9,), np.float32),
                "vehicle": box(VEHICLE_LOW, VEHICLE_HIGH, dtype=np.float32),
                "terrain_ahead": box(0, 1, (5,), np.float32),
            }
        )
        self.action_space = gym.spaces.Discrete(3)

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        return self.observation_space.sample(), {}

    def step(self, action):
        return self.observation_space.sample(), 0.0, True, False, {}


@pytest.mark.parametrize("algo", ["ppo", "dqn"])
def test_policy_files_load_without_unpickling_and_act_as_sb3(tmp_path, algo):
    from stable_baselines3 import DQN, PPO

    from ado_gym.policies import policy_file
    from ado_gym.policies.sb3 import SB3Selector
    from ado_gym.training.train_selector import save_model

    cls = PPO if algo == "ppo" else DQN
    model = cls(
        "MultiInputPolicy",
        _TinyEnv(),
        seed=0,
        device="cpu",
        policy_kwargs={"net_arch": [16, 16], "activation_fn": torch.nn.Tanh},
    )
    path = str(tmp_path / "model.zip")
    save_model(model, path, algo)
    with zipfile.ZipFile(path) as zf:
        assert {"data", "policy.pth", policy_file.DESCRIPTION} <= set(zf.namelist())
    safe = SB3Selector(algo, path)
    trusted = cls.load(path, device="cpu")  # the same file through SB3's own loader
    space = trusted.observation_space
    space.seed(0)
    for _ in range(50):
        obs = space.sample()
        ours, _ = safe.policy.predict(obs, deterministic=True)
        theirs, _ = trusted.predict(obs, deterministic=True)
        assert ours == theirs
    for k, v in trusted.policy.state_dict().items():
        assert torch.equal(v, safe.policy.state_dict()[k])
    # the slim export is the same policy, and the same bytes every time
    policy_file.export(algo, trusted, str(tmp_path / "a.zip"))
    policy_file.export(algo, trusted, str(tmp_path / "b.zip"))
    assert (tmp_path / "a.zip").read_bytes() == (tmp_path / "b.zip").read_bytes()
    slim = SB3Selector(algo, str(tmp_path / "a.zip"))
    obs = space.sample()
    assert slim.select(obs, {}) == safe.select(obs, {})
    # the slim copy of a described file (no live model, nothing unpickled): the same
    # policy without SB3's pickled entries, the same bytes every time
    policy_file.slim_copy(path, algo, str(tmp_path / "c.zip"))
    policy_file.slim_copy(path, algo, str(tmp_path / "d.zip"))
    assert (tmp_path / "c.zip").read_bytes() == (tmp_path / "d.zip").read_bytes()
    with zipfile.ZipFile(tmp_path / "c.zip") as zf:
        assert sorted(zf.namelist()) == sorted([policy_file.DESCRIPTION, policy_file.WEIGHTS])
    copy = SB3Selector(algo, str(tmp_path / "c.zip"))
    for k, v in copy.policy.state_dict().items():
        assert torch.equal(v, safe.policy.state_dict()[k])
    with pytest.raises(ArtifactError, match="not 'dqn'|not 'ppo'"):
        policy_file.slim_copy(path, "dqn" if algo == "ppo" else "ppo", str(tmp_path / "e.zip"))
    assert not (tmp_path / "e.zip").exists()


def test_the_shipped_selector_is_the_slim_pickle_free_file():
    from ado_gym.policies import policy_file
    from ado_gym.policies.sb3 import SHIPPED

    with zipfile.ZipFile(SHIPPED["ppo"]) as zf:
        assert sorted(zf.namelist()) == sorted([policy_file.DESCRIPTION, policy_file.WEIGHTS])
    assert os.path.getsize(SHIPPED["ppo"]) < 100_000
