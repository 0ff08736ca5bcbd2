import pytest
import torch

from ado_gym.dynamics.terrain_map import TerrainMap
from ado_gym.planning.mppi import MPPI, MPPIConfig


class Integrator:
    """Toy linear system: x[k+1] = x[k] + dt * u[k] in state[0]; the rest stays zero."""

    name = "toy"
    description = "integrator"

    def __init__(self, dt):
        self.dt = dt

    def rollout(self, x0, controls, terrain):
        k, h, _ = controls.shape
        out = torch.zeros(k, h + 1, 12)
        out[:, 0] = x0
        out[:, 1:, 0] = x0[:, :1] + torch.cumsum(controls[..., 0] * self.dt, dim=1)
        return out


def quadratic_cost(goal, effort):
    def cost(states, controls):
        return (states[:, -1, 0] - goal) ** 2 + effort * (controls[..., 0] ** 2).sum(1)

    return cost


TERRAIN = TerrainMap(torch.zeros(4, 4), (0.0, 0.0), 1.0)


def test_converges_to_the_known_optimum_of_a_linear_quadratic_problem():
    cfg = MPPIConfig(
        samples=2000, horizon=10, model_dt=0.1, sigma=(0.3, 0.1), temperature=0.01, smoothing=0.0
    )
    mppi = MPPI(cfg)
    goal, effort, h, dt = 0.5, 0.01, 10, 0.1
    # minimise (h dt u - goal)^2 + effort h u^2 over a constant u
    u_star = goal * h * dt / ((h * dt) ** 2 + effort * h)
    x0 = torch.zeros(12)
    for _ in range(60):
        result = mppi.plan(x0, Integrator(dt), TERRAIN, quadratic_cost(goal, effort))
    assert result.nominal[:, 0].mean().item() == pytest.approx(u_star, abs=0.03)
    assert result.trajectory[-1, 0].item() == pytest.approx(h * dt * u_star, abs=0.05)
    assert result.u0.shape == (2,) and result.time_s > 0


def test_same_seed_same_controls():
    cfg = MPPIConfig(samples=64, horizon=5, model_dt=0.1)
    a, b = MPPI(cfg), MPPI(cfg)
    for _ in range(3):
        ra = a.plan(torch.zeros(12), Integrator(0.1), TERRAIN, quadratic_cost(1.0, 0.0))
        rb = b.plan(torch.zeros(12), Integrator(0.1), TERRAIN, quadratic_cost(1.0, 0.0))
        torch.testing.assert_close(ra.nominal, rb.nominal)
    a.reset(seed=5)
    b.reset(seed=6)
    ra = a.plan(torch.zeros(12), Integrator(0.1), TERRAIN, quadratic_cost(1.0, 0.0))
    rb = b.plan(torch.zeros(12), Integrator(0.1), TERRAIN, quadratic_cost(1.0, 0.0))
    assert not torch.equal(ra.nominal, rb.nominal)


def test_controls_respect_the_bounds():
    cfg = MPPIConfig(samples=128, horizon=6, model_dt=0.1, u_min=(-0.2, -1.0), u_max=(0.3, 1.0))
    mppi = MPPI(cfg)
    for _ in range(20):
        result = mppi.plan(torch.zeros(12), Integrator(0.1), TERRAIN, quadratic_cost(5.0, 0.0))
    assert result.nominal[:, 0].max() <= 0.3 + 1e-6
    assert result.nominal[:, 0].mean() > 0.25  # pushes to the bound toward a far goal


def test_warm_start_shift_is_fractional():
    cfg = MPPIConfig(samples=8, horizon=4, model_dt=0.15, control_hz=50.0)
    mppi = MPPI(cfg)
    mppi.nominal = torch.tensor([[0.0, 0.0], [1.5, 0.0], [3.0, 0.0], [4.5, 0.0]])
    mppi.shift()  # 0.02 s = 2/15 of a model step
    torch.testing.assert_close(mppi.nominal[:3, 0], torch.tensor([0.2, 1.7, 3.2]))
    assert mppi.nominal[3, 0] == pytest.approx(4.5)  # the end is held


@pytest.mark.parametrize(
    "bad",
    [
        dict(samples=0),
        dict(horizon=0),
        dict(sigma=(-0.1, 0.2)),
        dict(temperature=0.0),
        dict(smoothing=1.0),
        dict(u_min=(1.0, -1.0), u_max=(0.5, 1.0)),
        dict(samples=2.5),
    ],
)
def test_invalid_configs_raise(bad):
    with pytest.raises(ValueError, match="MPPIConfig"):
        MPPIConfig(**bad)


def test_presets():
    assert (MPPIConfig.paper().samples, MPPIConfig.paper().horizon) == (2000, 30)
    fast = MPPIConfig.fast()
    assert fast.samples < 2000 and fast.horizon * fast.model_dt >= 3.0


def test_executed_command_stays_within_bounds_when_the_mean_rounds_over():
    """All weight on samples saturated at steer = 1: their float32 weighted mean can come out
    as 1.0000001, which the actuators reject; the executed u0 is clamped to the bounds."""
    overshoots = 0
    for seed in range(10):
        cfg = MPPIConfig(
            samples=101, horizon=1, model_dt=0.1, sigma=(0.5, 100.0), smoothing=0.0, temperature=1.0
        )
        mppi = MPPI(cfg)
        mppi.reset(seed)
        result = mppi.plan(
            torch.zeros(12), Integrator(0.1), TERRAIN, lambda s, c: -1000 * c[..., 1].sum(1)
        )
        overshoots += int(result.nominal[0, 1] > 1.0)
        assert -1.0 <= float(result.u0[1]) <= 1.0
        assert float(result.u0[1]) == pytest.approx(1.0)
    assert overshoots > 0  # the rounding this guards against does happen here


def test_plan_is_its_parts_run_in_order():
    """plan = sample_controls, rollout, cost, update (benchmarks time the parts)."""
    cfg = MPPIConfig(samples=64, horizon=5, model_dt=0.1)
    whole, parts = MPPI(cfg), MPPI(cfg)
    model, cost = Integrator(0.1), quadratic_cost(1.0, 0.01)
    state = torch.zeros(12)
    for _ in range(3):
        result = whole.plan(state, model, TERRAIN, cost)
        controls = parts.sample_controls()
        states = model.rollout(state.expand(64, 12), controls, TERRAIN)
        u0, trajectory, best = parts.update(controls, states, cost(states, controls))
        assert torch.equal(result.u0, u0) and torch.equal(result.nominal, parts.nominal)
        assert torch.equal(result.trajectory, trajectory) and result.best_cost == best


def test_sampled_controls_are_nominal_plus_noise_clamped_with_the_throttle_cap():
    """sample_controls = the shifted nominal + noise, clamped to [u_min, min(u_max, cap)]."""
    cfg = MPPIConfig(samples=200, horizon=6, sigma=(0.8, 0.8), seed=3)
    planner, reference = MPPI(cfg), MPPI(cfg)
    planner.nominal = reference.nominal = torch.linspace(-0.5, 0.9, 12).view(6, 2)
    controls = planner.sample_controls(throttle_max=0.4)
    reference.shift()
    raw = reference.nominal + reference.sample_noise()
    cap = torch.tensor([0.4, 1.0])
    expected = torch.maximum(torch.minimum(raw, cap), torch.tensor([-1.0, -1.0]))
    assert torch.equal(controls, expected)
    assert controls[..., 0].max() == 0.4 and controls[..., 1].max() > 0.4  # the cap bites


@pytest.mark.parametrize(
    "cap, u_min, expected_low",
    [
        (float("nan"), -1.0, None),  # a NaN cap is no cap
        (-2.0, -1.0, -1.0),  # a cap below the lower bound leaves the lower bound
        (0.1, 0.2, 0.2),
        (5.0, -1.0, None),  # a cap above the upper bound changes nothing
    ],
)
def test_throttle_cap_edge_cases_clamp_as_max_of_min(cap, u_min, expected_low):
    """The per-channel clamp equals max(min(x, cap), u_min) with the cap taken if below u_max."""
    cfg = MPPIConfig(samples=200, horizon=6, sigma=(0.8, 0.8), seed=3, u_min=(u_min, -1.0))
    planner, reference = MPPI(cfg), MPPI(cfg)
    controls = planner.sample_controls(throttle_max=cap)
    reference.shift()
    raw = reference.nominal + reference.sample_noise()
    upper = torch.tensor([cap if cap < 1.0 else 1.0, 1.0])
    expected = torch.maximum(torch.minimum(raw, upper), torch.tensor([u_min, -1.0]))
    assert torch.equal(controls, expected)
    if expected_low is None:
        assert controls[..., 0].max() == 1.0
    else:
        assert (controls[..., 0] == expected_low).all()


def test_update_equals_the_raw_softmax_mean_bit_for_bit():
    """MPPI drops its weights under 1e-20 (subnormals are slow to multiply); on a paper-size
    call with M1 on the testbed that changes neither the nominal nor the trajectory."""
    from ado_gym.dynamics.m1_bicycle import BicycleSE3
    from ado_gym.planning.costs import PathCost
    from ado_gym.planning.mppi import softmax_weights
    from ado_gym.terrain.courses import make_course

    testbed_course = make_course("testbed")
    terrain = TerrainMap.from_course(testbed_course)
    cost = PathCost.for_course(testbed_course, terrain)
    planner = MPPI(MPPIConfig.paper())
    state = torch.zeros(12)
    state[:2] = torch.tensor(testbed_course.waypoints[0], dtype=torch.float32)
    model = BicycleSE3()
    dropped = 0
    with torch.inference_mode():
        for _ in range(3):
            controls = planner.sample_controls()
            states = model.rollout(planner.start_states(state), controls, terrain)
            costs = cost(states, controls)
            raw = softmax_weights(
                costs - costs.min(),
                planner.config.temperature,
                planner.config.ess_target * planner.config.samples,
            )
            dropped += int(((raw > 0) & (raw < 1e-20)).sum())
            nominal = (raw[:, None, None] * controls).sum(0)
            trajectory = (raw @ states.reshape(len(raw), -1)).view(-1, 12)
            _, got_trajectory, _ = planner.update(controls, states, costs)
            assert torch.equal(planner.nominal, nominal) and torch.equal(got_trajectory, trajectory)
    assert dropped > 0  # the case the drop is for does occur


def test_temperature_rises_until_the_weights_reach_the_effective_sample_size():
    from ado_gym.planning.mppi import softmax_weights

    excess = torch.linspace(0.0, 500.0, 2000)
    fixed = softmax_weights(excess, 0.3, 0.0)
    assert torch.equal(fixed, torch.softmax(-excess / 0.3, dim=0))
    assert 1.0 / float(fixed.square().sum()) < 20.0  # a few samples carry all the weight
    adapted = softmax_weights(excess, 0.3, 20.0)
    ess = 1.0 / float(adapted.square().sum())
    assert 20.0 <= ess < 2 * 20.0 + 5  # doubling the temperature at most doubles the ESS
    assert torch.allclose(adapted.sum(), torch.tensor(1.0))
    # costs that already spread the weight keep the given temperature
    flat = torch.zeros(100)
    assert torch.equal(softmax_weights(flat, 0.3, 20.0), torch.full((100,), 0.01))
