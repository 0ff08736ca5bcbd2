"""The fused rollouts (``dynamics.fused``) against the eager ones they replace."""

import pytest
import torch

from ado_gym import numerics
from ado_gym.dynamics import fused
from ado_gym.dynamics.library import load_library
from ado_gym.dynamics.sequential import FieldReader, linear_layers, sequential_rollout
from ado_gym.dynamics.terrain_map import TerrainMap
from ado_gym.planning.costs import PathCost
from ado_gym.planning.mppi import MPPI, MPPIConfig
from ado_gym.terrain.courses import make_course

pytestmark = pytest.mark.skipif(not fused.HAVE_NUMBA, reason="numba is not installed")

#: (K, H): one sample, odd sizes, and one above fused.SPLIT_SAMPLES (two halves).
SIZES = ((1, 1), (7, 30), (37, 11), (fused.SPLIT_SAMPLES + 3, 20))
#: Largest |fused - eager| allowed over a rollout: the same equations in float64 against
#: float32, over at most 30 steps (measured: below 2e-6 at 2000 x 30).
ATOL = 2e-5


@pytest.fixture(scope="module")
def library():
    return load_library()


@pytest.fixture(scope="module")
def terrain():
    return TerrainMap.from_course(make_course("rocky"))


def _inputs(k: int, h: int, seed: int) -> tuple[torch.Tensor, torch.Tensor]:
    """Start states spread over the map with headings, speeds (some reversing) and yaw rates
    off zero, and controls over their whole range."""
    g = torch.Generator().manual_seed(seed)
    x0 = torch.zeros(k, 12)
    x0[:, :2] = torch.rand(k, 2, generator=g) * 8 - 4
    x0[:, 5] = torch.rand(k, generator=g) * 6 - 3
    x0[:, 6] = torch.rand(k, generator=g) * 2.4 - 0.6
    x0[:, 7] = 0.1 * torch.randn(k, generator=g)
    x0[:, 11] = torch.randn(k, generator=g)
    return x0, torch.rand(k, h, 2, generator=g) * 2 - 1


def _rollout(model, x0, controls, terrain, fast: bool, monkeypatch) -> torch.Tensor:
    monkeypatch.setattr(numerics, "FAST_ROLLOUTS", fast)
    with torch.inference_mode():
        return model.rollout(x0, controls, terrain).clone()


@pytest.mark.parametrize(("k", "h"), SIZES)
def test_fused_rollouts_match_the_eager_ones(library, terrain, monkeypatch, k, h):
    """M2 and M3: same shape, dtype and start states bit for bit, every later value within
    float tolerance of the eager rollout, yaw wrapped to [-pi, pi). M1 is eager either way."""
    x0, u = _inputs(k, h, seed=k + h)
    assert torch.equal(
        _rollout(library[0], x0, u, terrain, True, monkeypatch),
        _rollout(library[0], x0, u, terrain, False, monkeypatch),
    )
    for model in library[1:]:
        ours = _rollout(model, x0, u, terrain, True, monkeypatch)
        eager = _rollout(model, x0, u, terrain, False, monkeypatch)
        assert ours.shape == eager.shape == (k, h + 1, 12) and ours.dtype == torch.float32
        assert torch.equal(ours[:, 0], x0), model.name
        torch.testing.assert_close(ours, eager, atol=ATOL, rtol=0, msg=model.name)
        assert not torch.equal(ours, eager) or k == 1, model.name  # it did run fused
        assert (ours[:, 1:, 5] >= -torch.pi).all() and (ours[:, 1:, 5] < torch.pi).all()
        assert (ours[:, 1:, 8:11] == 0).all()


def test_the_two_halves_give_the_same_bits_as_one_call(library, terrain, monkeypatch):
    """Above SPLIT_SAMPLES with two threads the kernels run in two halves; each sample is
    computed alone, so the kernels over all samples at once give the same bits (at the
    same torch thread count: the head's GEMMs may round differently on other counts)."""
    x0, u = _inputs(fused.SPLIT_SAMPLES * 2 + 1, 12, seed=5)
    threads = torch.get_num_threads()
    torch.set_num_threads(2)
    try:
        for model in library[1:]:
            split = _rollout(model, x0, u, terrain, True, monkeypatch)
            monkeypatch.setattr(fused, "SPLIT_SAMPLES", 10**9)
            whole = _rollout(model, x0, u, terrain, True, monkeypatch)
            monkeypatch.undo()
            assert torch.equal(split, whole), model.name
    finally:
        torch.set_num_threads(threads)


def test_reads_that_do_not_opt_in_and_autograd_run_eagerly(library, terrain, monkeypatch):
    """A plain function as ``read`` (a plug-in that does not opt in) runs the eager steps,
    bit for bit those of the switch turned off; so does a rollout autograd records."""
    m3 = library[2]
    x0, u = _inputs(40, 9, seed=2)
    with torch.inference_mode():
        emb = m3.embedding(terrain)
    layers = linear_layers(m3.head.net)
    scale = m3.attitude_scale[:, None]
    reader = m3.terrain_reader(terrain, emb)
    assert isinstance(reader, FieldReader)

    def plain(basis):
        return reader(basis)

    monkeypatch.setattr(numerics, "FAST_ROLLOUTS", True)
    with torch.inference_mode():
        opted_out = sequential_rollout(x0, u, terrain, m3.config, layers, plain, scale)
        opted_in = sequential_rollout(x0, u, terrain, m3.config, layers, reader, scale)
    eager = _rollout(m3, x0, u, terrain, False, monkeypatch)
    assert torch.equal(opted_out, eager)
    assert not torch.equal(opted_in, eager)
    torch.testing.assert_close(opted_in, eager, atol=ATOL, rtol=0)
    monkeypatch.setattr(numerics, "FAST_ROLLOUTS", True)
    m2 = library[1]
    trained = m2.rollout(x0, u, terrain)  # grad mode on, the weights require grad
    assert trained.requires_grad
    assert not fused.available(*m2.mlp.parameters())


def test_the_switch_and_the_inputs_decide(monkeypatch):
    """``available``: the switch, CPU float32 only, nothing autograd records."""
    t = torch.zeros(3)
    monkeypatch.setattr(numerics, "FAST_ROLLOUTS", True)
    assert fused.available(t, t)
    assert not fused.available(t, t.double())
    assert not fused.available(torch.zeros(3, requires_grad=True))
    with torch.no_grad():
        assert fused.available(torch.zeros(3, requires_grad=True))
    monkeypatch.setattr(numerics, "FAST_ROLLOUTS", False)
    assert not fused.available(t)


@pytest.mark.parametrize("name", ["M2", "M3"])
def test_a_planning_call_picks_the_same_sample_and_plan(library, monkeypatch, name):
    """On fixed seeds the fused and the eager rollouts give MPPI the same best sample, and
    plans whose first control and trajectory agree to float tolerance, call after call."""
    model = next(m for m in library if m.name == name)
    course = make_course("rocky")
    terrain = TerrainMap.from_course(course)
    cost = PathCost.for_course(course, terrain)
    cfg = MPPIConfig(samples=600, horizon=20)
    state = torch.zeros(12)
    state[0], state[1], state[6] = course.start[0], course.start[1], 0.5
    plans = {}
    for fast in (True, False):
        monkeypatch.setattr(numerics, "FAST_ROLLOUTS", fast)
        planner = MPPI(cfg)
        planner.reset(seed=11)
        calls = []
        with torch.inference_mode():
            for _ in range(3):
                controls = planner.sample_controls()
                states = model.rollout(planner.start_states(state), controls, terrain)
                costs = cost(states, controls)
                u0, trajectory, _ = planner.update(controls, states, costs)
                calls.append((int(costs.argmin()), costs, u0, trajectory))
        plans[fast] = calls
    for (best, costs, u0, traj), (best_e, costs_e, u0_e, traj_e) in zip(
        plans[True], plans[False], strict=True
    ):
        assert best == best_e
        torch.testing.assert_close(costs, costs_e, atol=1e-3, rtol=1e-4)
        torch.testing.assert_close(u0, u0_e, atol=1e-4, rtol=0)
        torch.testing.assert_close(traj, traj_e, atol=1e-4, rtol=0)
