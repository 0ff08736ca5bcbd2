"""The joint action's planner and latencies: one MPPI per budget with a shared warm start,
and latencies per (model, budget), measured or scaled from the reference budget."""

import pytest
import torch

from ado_gym.errors import ConfigError
from ado_gym.orchestration.latency import (
    FIXED_SHARE,
    JETSON_MS,
    LatencyModel,
    budget_scale,
    fit_fixed_share,
)
from ado_gym.planning.budgets import BudgetedMPPI, resize_nominal
from ado_gym.planning.config import DEFAULT_BUDGETS, MPPIConfig, check_budgets


def test_resize_nominal_cuts_or_repeats_the_last_control():
    nominal = torch.arange(8.0).reshape(4, 2)
    assert torch.equal(resize_nominal(nominal, 2), nominal[:2])
    longer = resize_nominal(nominal, 6)
    assert longer.shape == (6, 2) and torch.equal(longer[:4], nominal)
    assert torch.equal(longer[4:], nominal[-1:].expand(2, 2))


def test_budgeted_mppi_keeps_one_planner_per_budget_and_hands_the_warm_start_over():
    planner = BudgetedMPPI(MPPIConfig.fast(), [[16, 4], [32, 6]])
    assert [(p.config.samples, p.config.horizon) for p in planner.planners] == [(16, 4), (32, 6)]
    assert planner.default_budget == 1 and planner.config.horizon == 6  # the last budget
    seen = {}

    def fake_plan(index, new_nominal=None):
        def plan(state, model, terrain, cost, *, throttle_max):
            seen[index] = (planner.planners[index].nominal.clone(), throttle_max)
            if new_nominal is not None:
                planner.planners[index].nominal = new_nominal
            return index

        return plan

    planned = torch.arange(8.0).reshape(4, 2)
    planner.planners[0].plan = fake_plan(0, planned)
    planner.planners[1].plan = fake_plan(1)
    assert planner.plan(None, None, None, None, budget=0, throttle_max=0.5) == 0
    assert torch.equal(planner.nominal, planned) and seen[0][1] == 0.5
    assert planner.config.horizon == 4  # the budget that planned last
    # no budget: the default one, which starts from budget 0's plan, extended to H = 6;
    # the cap is the call's, not the last call's
    assert planner.plan(None, None, None, None) == 1
    assert torch.equal(seen[1][0], resize_nominal(planned, 6)) and seen[1][1] == 1.0
    with pytest.raises(ValueError, match=r"budget index must be in \[0, 1\]"):
        planner.plan(None, None, None, None, budget=2)


def test_budgets_are_checked_and_default_ends_with_the_papers_planner():
    assert check_budgets("default") == DEFAULT_BUDGETS and DEFAULT_BUDGETS[-1] == (2000, 30)
    assert len(DEFAULT_BUDGETS) == 8
    for bad, message in (
        ("fast", "list of \\[K, H\\] pairs"),
        ([], "give 1 to"),
        ([[250]], "each entry is a \\[K, H\\] pair"),
        ([[0, 15]], "K"),
        ([[250, 15], [250, 15]], "each \\[K, H\\] pair once"),
    ):
        with pytest.raises(ConfigError, match=message):
            check_budgets(bad)


def test_jetson_latencies_scale_with_k_times_h_from_the_reference_budget():
    budgets = [(250, 15), (2000, 30)]
    lat = LatencyModel("jetson", ["M1", "M2", "M3"], budgets=budgets)
    assert lat.nominal(2, 1) == pytest.approx(JETSON_MS["M3"] / 1000)  # the reference
    assert lat.nominal(2) == lat.nominal(2, 1)
    small = FIXED_SHARE + (1 - FIXED_SHARE) * 250 * 15 / (2000 * 30)
    assert budget_scale((250, 15), (2000, 30)) == pytest.approx(small)
    assert lat.nominal(0, 0) == pytest.approx(JETSON_MS["M1"] / 1000 * small)
    with pytest.raises(ValueError, match="budget index 2 out of range"):
        lat.nominal(0, 2)


def test_fit_fixed_share_recovers_the_share_of_synthetic_times():
    ref = (2000, 30)
    times = {}
    for k, h in DEFAULT_BUDGETS:
        scale = budget_scale((k, h), ref, fixed_share=0.3)
        times[f"{k}x{h}"] = {"M1": 2.0 * scale, "M3": 17.0 * scale}
    assert fit_fixed_share(times, ref) == pytest.approx(0.3)
