"""The batch workers' env pool: one env per (id, kwargs), every env closed at the end."""

import json
import os

import gymnasium as gym
import pytest

from ado_gym.errors import AdoGymError
from ado_gym.eval import batch
from ado_gym.eval.env_pool import EnvPool
from ado_gym.workers import run_pool

ENV = "ADOOffroadFast-v0"
KWARGS = json.dumps({"course": "flat", "planner": "lite", "max_seconds": 0.2}, sort_keys=True)
STUB = "AdoGymPoolStub-v0"


class StubEnv(gym.Env):
    """An env whose close() leaves a marker file: what a test in another process can see."""

    observation_space = gym.spaces.Discrete(1)
    action_space = gym.spaces.Discrete(1)

    def __init__(self, marker: str, counterfactuals: bool = False) -> None:
        self.marker = marker
        self.counterfactuals = counterfactuals

    def close(self) -> None:
        with open(self.marker, "a") as fh:
            fh.write(f"{os.getpid()}\n")


def _register_stub() -> None:
    if STUB not in gym.registry:
        gym.register(STUB, entry_point=f"{__name__}:StubEnv")


def _use_the_workers_pool(marker: str) -> int:
    """A task: take an env from this worker process's pool, as ``run_job`` does."""
    _register_stub()
    env = batch._open_pool().get(STUB, json.dumps({"marker": marker}))
    assert env.unwrapped.counterfactuals  # the batch runs record every model's errors
    return os.getpid()


def test_the_pool_keeps_one_env_per_setting_and_closes_them_all():
    with EnvPool() as pool:
        a = pool.get(ENV, KWARGS)
        assert pool.get(ENV, KWARGS) is a and len(pool) == 1
        assert a.unwrapped.config.counterfactuals  # every model replayed: logs feed datasets
        a.reset(seed=0)
    assert pool.closed and len(pool) == 0
    with pytest.raises(AdoGymError, match="env is closed"):
        a.reset(seed=0)
    with pytest.raises(AdoGymError, match="pool is closed"):
        pool.get(ENV, KWARGS)
    pool.close()  # twice is fine


def test_every_env_is_closed_even_if_one_close_fails(tmp_path):
    _register_stub()
    pool = EnvPool()
    first = pool.get(STUB, json.dumps({"marker": str(tmp_path / "a")}))
    pool.get(STUB, json.dumps({"marker": str(tmp_path / "b")}))

    def broken():
        raise RuntimeError("close failed")

    first.unwrapped.close = broken
    with pytest.raises(RuntimeError, match="close failed"):
        pool.close()
    assert (tmp_path / "b").exists() and len(pool) == 0


def test_run_jobs_in_this_process_closes_its_envs(tmp_path, monkeypatch):
    made = []
    real = EnvPool.get
    monkeypatch.setattr(EnvPool, "get", lambda self, *a: made.append(real(self, *a)) or made[-1])
    jobs = batch.plan_jobs(ENV, ["fixed-m1", "random"], [0], str(tmp_path), json.loads(KWARGS))
    metas = batch.run_jobs(jobs, workers=1, progress=False)
    assert [m["selector"] for m in metas] == ["fixed-m1", "random"]
    assert made and all(env is made[0] for env in made)  # one env for both episodes
    assert batch._POOL is None
    with pytest.raises(AdoGymError, match="env is closed"):
        made[0].reset(seed=0)


def test_worker_processes_close_their_envs_when_they_end(tmp_path):
    marker = str(tmp_path / "closed")
    pids = run_pool(_use_the_workers_pool, [marker] * 4, workers=2, initializer=batch._init_worker)
    closed = open(marker).read().split()  # run_pool has joined the workers: all are done
    assert sorted(set(closed)) == sorted({str(p) for p in pids})
    assert len(closed) == len(set(pids))  # one env per worker, each closed once
