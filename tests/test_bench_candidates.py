"""The rollout candidates of ``benchmarks/bench_candidates.py`` compute the library's rollouts:
its functional rewrites (the units it compiles and traces) match the package's eager ones."""

import os
import sys

import pytest
import torch

sys.path.insert(0, os.path.join(os.path.dirname(__file__), os.pardir, "benchmarks"))

from ado_gym import numerics  # noqa: E402
from ado_gym.dynamics.library import load_library  # noqa: E402
from ado_gym.dynamics.terrain_map import TerrainMap  # noqa: E402
from ado_gym.terrain.courses import make_course  # noqa: E402


def _starts(k: int, seed: int):
    """(k, 12) start states on the testbed and (k, 7, 2) controls, drawn from ``seed``."""
    g = torch.Generator().manual_seed(seed)
    x0 = torch.zeros(k, 12)
    x0[:, 0], x0[:, 1] = torch.rand(k, generator=g) * 4 - 5, torch.rand(k, generator=g) * 4 - 5
    x0[:, 5], x0[:, 6] = torch.rand(k, generator=g) * 6 - 3, torch.rand(k, generator=g)
    x0[:, 11] = torch.rand(k, generator=g) - 0.5
    u = torch.rand(k, 7, 2, generator=g) * 2 - 1
    return x0, u


@pytest.fixture(scope="module")
def world():
    terrain = TerrainMap.from_course(make_course("testbed"))
    x0, u = _starts(48, 3)
    return {m.name: m for m in load_library()}, terrain, x0, u


@pytest.mark.parametrize("name", ["M1", "M2", "M3"])
def test_functional_rewrites_match_the_eager_rollout(world, name, monkeypatch):
    from bench_candidates import Bicycle, Step, step_rollout

    library, terrain, x0, u = world
    model = library[name]
    monkeypatch.setattr(numerics, "FAST_ROLLOUTS", False)
    with torch.no_grad():
        reference = model.rollout(x0, u, terrain)
        if name == "M1":
            mine = Bicycle(model, terrain, u.shape[1])(x0, u)
        else:
            step = Step(model, terrain)
            mine = step_rollout(step, step, model, x0, u)
    assert mine.shape == reference.shape == (48, 8, 12)
    assert torch.allclose(mine, reference, atol=2e-5), (mine - reference).abs().max()
    assert (mine[:, 1:] != mine[:, :1]).any()  # the states move: the check is not vacuous


def test_a_candidate_row_has_its_ratios_and_difference(world, monkeypatch):
    import time

    import bench_candidates

    library, terrain, x0, u = world
    monkeypatch.setattr(bench_candidates, "K", 48)
    rows = bench_candidates.measure(
        library["M2"], terrain, x0, u, ["eager", "trace"], 1, 1, time.process_time
    )
    assert [r["candidate"] for r in rows] == ["eager", "trace"]
    assert rows[0]["diff"] == 0.0 and rows[1]["diff"] < 2e-5
    assert all(r["ms"] > 0 and r["vs gemms"] > 0 for r in rows)


def test_the_thread_candidates_run_one_torch_thread_per_half_and_restore_the_settings(
    world, monkeypatch
):
    import threading

    import bench_candidates

    library, terrain, x0, u = world
    seen = []

    class Spy:
        def rollout(self, a, b, terrain):
            seen.append((threading.get_ident(), torch.get_num_threads(), numerics.FAST_ROLLOUTS))
            return torch.zeros(a.shape[0], b.shape[1] + 1, 12)

    monkeypatch.setattr(numerics, "FAST_ROLLOUTS", False)
    with bench_candidates._torch_threads(2):
        out = bench_candidates._halves(Spy(), terrain)(x0, u)
        assert out.shape == (48, 8, 12)
        # two halves on two threads, each with one torch thread and the fused path on
        assert len({s[0] for s in seen}) == 2 and {s[1:] for s in seen} == {(1, True)}
        assert torch.get_num_threads() == 2 and numerics.FAST_ROLLOUTS is False
        seen.clear()
        bench_candidates._one_thread(lambda a, b: Spy().rollout(a, b, terrain))(x0, u)
        assert [s[1] for s in seen] == [1] and torch.get_num_threads() == 2


@pytest.mark.parametrize("name", ["M2", "M3"])
def test_the_thread_candidates_compute_the_fused_rollout(world, name):
    import bench_candidates

    library, terrain, _, _ = world
    k = 1024  # above fused.SPLIT_SAMPLES: `fused` on two threads splits its kernel calls
    x0, u = _starts(k, 5)
    with bench_candidates._torch_threads(2), torch.no_grad():
        reference = bench_candidates._fused(library[name], terrain, True)(x0, u)
        eager = bench_candidates._fused(library[name], terrain, False)(x0, u)
        one, _ = bench_candidates.candidate("fused-1t", library[name], terrain, x0, u)
        halves, _ = bench_candidates.candidate("halves", library[name], terrain, x0, u)
        one, halves = one(x0, u), halves(x0, u)
    assert not torch.equal(reference, eager)  # the fused path ran: its last bits differ
    for mine in (one, halves):
        assert mine.shape == reference.shape == (k, 8, 12)
        assert torch.allclose(mine, reference, rtol=0, atol=1e-5)
    if name == "M2":  # one torch thread computes M2's fused rollout bit for bit
        assert torch.equal(one, reference)
