"""The planner's device: MPPI, its cost and the models keep every tensor where their inputs
are, so the planner that runs on the CPU runs on a GPU.

Without a GPU two tricks check what a GPU run needs. With torch's default device set to
"meta", a tensor created without an explicit device lands on "meta" and the first op that
mixes it with a CPU tensor (or reads its value) fails: a CPU plan that passes has given
every tensor its device. And on the "meta" device itself (shapes, no data), a rollout and
the cost run under a mode that refuses any op mixing tensors of two devices: a CPU
constant left in a model would break a GPU rollout the same way. The CUDA tests run only
where torch sees a GPU.
"""

import contextlib

import pytest
import torch
from torch.overrides import TorchFunctionMode
from torch.utils._pytree import tree_leaves

from ado_gym.config import check_device
from ado_gym.dynamics.library import load_library, on_device
from ado_gym.dynamics.terrain_map import TerrainMap
from ado_gym.errors import ConfigError
from ado_gym.planning.budgets import BudgetedMPPI
from ado_gym.planning.costs import PathCost
from ado_gym.planning.mppi import MPPI, MPPIConfig, _softmax_weights_at_once, softmax_weights
from ado_gym.planning.path import PathField, ReferencePath
from ado_gym.terrain.courses import make_course

CUDA = pytest.mark.skipif(not torch.cuda.is_available(), reason="needs a CUDA GPU")


@pytest.fixture(scope="module")
def setting():
    """The library on the CPU, the rocky course's map and cost, and a start state."""
    course = make_course("rocky")
    terrain = TerrainMap.from_course(course)
    state = torch.zeros(12)
    state[:2] = torch.tensor(course.waypoints[0])
    state[6] = 0.3
    return load_library(), course, terrain, PathCost.for_course(course, terrain), state


@contextlib.contextmanager
def default_device(device):
    torch.set_default_device(device)
    try:
        yield
    finally:
        torch.set_default_device(None)


class OneDevice(TorchFunctionMode):
    """Refuses any torch function given tensors of two devices (a 0-d CPU tensor excepted,
    which CUDA ops accept as a scalar)."""

    def __torch_function__(self, func, types, args=(), kwargs=None):
        kwargs = kwargs or {}
        devices = {
            t.device
            for t in tree_leaves((args, kwargs))
            if isinstance(t, torch.Tensor) and not (t.ndim == 0 and t.device.type == "cpu")
        }
        if len(devices) > 1:
            raise AssertionError(f"{func} mixes devices {sorted(map(str, devices))}")
        return func(*args, **kwargs)


def plans(planner, model, terrain, cost, state, calls=3):
    """``calls`` plans from ``state`` (each the last plan's next state), as a list of the
    PlanResult tensors (and the best cost)."""
    out = []
    for j in range(calls):
        budget = {"budget": j % 2} if isinstance(planner, BudgetedMPPI) else {}
        plan = planner.plan(state, model, terrain, cost.at(0.5 * j), throttle_max=0.8, **budget)
        out += [
            plan.u0,
            plan.nominal,
            plan.trajectory,
            torch.tensor([plan.best_cost], device="cpu"),
        ]
        state = plan.trajectory[1].clone()
    return out


def test_a_cpu_plan_gives_every_tensor_it_creates_its_device(setting):
    """Under a default device of "meta", plans of every model (and of the budgeted planner,
    which hands its nominal from one budget to the other) with device="cpu" run and are
    bit for bit the plans made without the trick."""
    library, _, terrain, cost, state = setting
    for model in library:
        expected = plans(MPPI(MPPIConfig.lite(device="cpu")), model, terrain, cost, state)
        budgeted = BudgetedMPPI(MPPIConfig.lite(), [(64, 10), (128, 20)])
        expected_budgeted = plans(budgeted, model, terrain, cost, state)
        with default_device("meta"):
            got = plans(MPPI(MPPIConfig.lite(device="cpu")), model, terrain, cost, state)
            budgeted = BudgetedMPPI(MPPIConfig.lite(device="cpu"), [(64, 10), (128, 20)])
            got_budgeted = plans(budgeted, model, terrain, cost, state)
        for a, b in zip(expected + expected_budgeted, got + got_budgeted, strict=True):
            assert b.device.type == "cpu" and torch.isfinite(b).all()
            assert torch.equal(a, b), model.name


def test_the_default_device_is_the_cpu_and_gives_the_same_plans(setting):
    library, _, terrain, cost, state = setting
    assert MPPIConfig().device == "cpu" and MPPIConfig.paper(device="cpu:0").device == "cpu"
    model = library[2]
    a = plans(MPPI(MPPIConfig.lite()), model, terrain, cost, state)
    b = plans(MPPI(MPPIConfig.lite(device="cpu")), model, terrain, cost, state)
    assert all(torch.equal(x, y) for x, y in zip(a, b, strict=True))


def test_rollouts_and_the_cost_keep_to_their_inputs_device(setting):
    """On the "meta" device, with no op allowed to mix devices: every model's rollout (a
    copy moved by ``on_device``), at two sizes, and the path cost with
    the goal out of reach and in reach, give "meta" tensors of the right shapes."""
    library, course, terrain, _, _ = setting
    meta_terrain = terrain.to("meta")
    field = PathField(ReferencePath(course.waypoints), course.extent).to("meta")
    cost = PathCost(field, meta_terrain)
    for k, h in ((16, 4), (3, 2)):  # (meta ops run in Python: slow per op)
        x0 = torch.zeros(k, 12, device="meta")
        controls = torch.zeros(k, h, 2, device="meta")
        for model in library:
            moved = on_device(model, "meta")
            with torch.inference_mode(), OneDevice():
                states = moved.rollout(x0, controls, meta_terrain)
                far, near = cost(states, controls, 0.0), cost(states, controls, cost.length - 1)
            assert states.device.type == "meta" and states.shape == (k, h + 1, 12), model.name
            assert far.device.type == near.device.type == "meta" and far.shape == (k,)


def test_the_mode_catches_a_constant_left_on_the_cpu():
    """The check above can fail: a CPU (2, 1) constant added to device rows is refused, and
    so is a CPU matrix in a matrix product (which "meta" alone lets through)."""
    rows = torch.zeros(3, device="meta")
    with OneDevice(), pytest.raises(AssertionError, match="mixes devices"):
        rows + torch.zeros(2, 1)
    with OneDevice(), pytest.raises(AssertionError, match="mixes devices"):
        torch.addmm(
            torch.zeros(3, 1, device="meta"), torch.zeros(3, 4, device="meta"), torch.eye(4)
        )


def test_moving_a_model_or_a_map_leaves_the_cpu_ones_as_they_are(setting):
    library, course, terrain, _, _ = setting
    m1, m2, m3 = library
    assert on_device(m3, "cpu") is m3 and on_device(m1, "meta") is m1  # M1 has no tensors
    moved = on_device(m3, "meta")
    assert moved is not m3 and moved.points.device.type == "meta"
    assert all(p.device.type == "cpu" for p in [*m3.parameters(), *m3.buffers()])
    assert terrain.to("cpu") is terrain and terrain.device.type == "cpu"
    meta = terrain.to("meta")
    assert meta.heights.device.type == meta.semantics.device.type == "meta"
    assert meta.origin == terrain.origin and meta.resolution == terrain.resolution
    field = PathField(ReferencePath(course.waypoints), course.extent, resolution=0.5)
    assert field.to("cpu") is field and field.to("meta").device.type == "meta"
    assert field.device.type == "cpu"


class DeviceBlind:
    """A plug-in that creates its tensors without a device (on torch's default one)."""

    name = "blind"
    description = "integrator that ignores the device"

    def __init__(self, dt=0.15):
        from ado_gym.config import DynamicsConfig

        self.config = DynamicsConfig(dt=dt)

    def rollout(self, x0, controls, terrain):
        k, h, _ = controls.shape
        out = torch.zeros(k, h + 1, 12)
        out[:, 0] = x0
        out[:, 1:, 0] = x0[:, :1] + torch.cumsum(controls[..., 0] * self.config.dt, dim=1)
        return out


def test_a_plugin_that_ignores_the_device_still_plans_on_the_cpu(setting):
    _, _, terrain, cost, state = setting
    model = DeviceBlind()
    assert on_device(model, "cpu") is model
    planner = MPPI(MPPIConfig.lite(device="cpu"))
    first = planner.plan(state, model, terrain, cost.at(0.0))
    second = planner.plan(state, model, terrain, cost.at(0.0))
    assert torch.isfinite(first.trajectory).all() and not torch.equal(first.u0, second.u0)
    assert first.trajectory[-1, 0] != state[0]  # it moved along x


@pytest.mark.parametrize("ess", [5.0, 60.0, 1e9])
def test_the_temperature_search_at_once_picks_what_the_one_by_one_search_picks(ess):
    """The GPU's search (all 13 temperatures together, nothing read back) against the CPU's
    loop: the same temperature, the same weights up to rounding; 1e9 reaches no ESS and
    ends at the last temperature."""
    gen = torch.Generator().manual_seed(4)
    excess = torch.rand(500, generator=gen).pow(3).mul(40)
    excess[0] = 0.0
    loop = softmax_weights(excess, 0.3, ess)
    at_once = _softmax_weights_at_once(excess, 0.3, ess)
    torch.testing.assert_close(at_once, loop, rtol=1e-5, atol=1e-9)
    if ess == 1e9:
        torch.testing.assert_close(loop, torch.softmax(-excess / (0.3 * 2**12), 0))


@pytest.mark.parametrize(
    "value, says",
    [
        ("mps", "not supported"),
        ("cdua", "not a torch device name"),
        ("", "must be a torch device name"),
        (0, "must be a torch device name"),
        ("cuda:99", "needs a CUDA GPU" if not torch.cuda.is_available() else "lacks"),
    ],
)
def test_a_device_the_planner_cannot_use_is_refused_in_one_line(value, says):
    with pytest.raises(ConfigError, match=says) as err:
        MPPIConfig(device=value)
    assert "MPPIConfig.device" in str(err.value) and "\n" not in str(err.value)


@pytest.mark.skipif(torch.cuda.is_available(), reason="this machine has a GPU")
def test_cuda_without_a_gpu_says_what_to_do():
    with pytest.raises(ConfigError, match="install a CUDA build of torch") as err:
        check_device("device", "cuda")
    assert "device='cpu'" in str(err.value)


@CUDA
def test_a_plan_on_cuda_returns_cpu_tensors_and_repeats_with_its_seed(setting):
    library, course, terrain, _, state = setting
    gpu_terrain = terrain.to("cuda")
    field = PathField(ReferencePath(course.waypoints), course.extent).to("cuda")
    cost = PathCost(field, gpu_terrain)
    for model in library:
        moved = on_device(model, "cuda")
        first = plans(MPPI(MPPIConfig.lite(device="cuda")), moved, gpu_terrain, cost, state)
        again = plans(MPPI(MPPIConfig.lite(device="cuda")), moved, gpu_terrain, cost, state)
        for a, b in zip(first, again, strict=True):
            assert a.device.type == "cpu" and torch.isfinite(a).all()
            assert torch.equal(a, b), model.name
