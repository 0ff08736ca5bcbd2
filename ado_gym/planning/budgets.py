"""MPPI at a budget chosen per call: the joint action's (K samples, H steps).

``BudgetedMPPI`` keeps one ``MPPI`` per budget (each allocates and samples exactly its
own K x H, so a small budget costs what a small planner costs) and behaves like a single
planner with a warm start that survives a change of budget: the control sequence the
last plan produced (the nominal) is handed to the next budget's planner, cut to its
horizon or extended with its last control (what ``MPPI.shift`` does at the horizon's
end). The model step is the same for every budget, so step j of one nominal is step j
of the other. Every planner is reseeded alike at ``reset``.
"""

from __future__ import annotations

import dataclasses

import torch

from ado_gym.planning.config import DEFAULT_BUDGETS, MPPIConfig, check_budgets
from ado_gym.planning.mppi import MPPI, PlanResult

__all__ = ["DEFAULT_BUDGETS", "BudgetedMPPI", "resize_nominal"]


def resize_nominal(nominal: torch.Tensor, horizon: int) -> torch.Tensor:
    """A nominal sequence (H, 2) cut to ``horizon`` steps, or extended by repeating its
    last control."""
    h = nominal.shape[0]
    if horizon <= h:
        return nominal[:horizon].clone()
    return torch.cat([nominal, nominal[-1:].expand(horizon - h, -1)])


class BudgetedMPPI:
    """Several MPPI planners, one per (K, H), planning as one with a shared warm start.

    Args:
        config: the planner's other parameters (noise, temperature, bounds, seed); its
            ``samples`` and ``horizon`` are replaced per budget.
        budgets: (K, H) pairs; ``plan`` takes the index of the one to plan at (default the
            last).
    """

    def __init__(self, config: MPPIConfig, budgets) -> None:
        self.budgets = check_budgets(budgets)
        self.planners = [
            MPPI(dataclasses.replace(config, samples=k, horizon=h)) for k, h in self.budgets
        ]
        self._last: int | None = None  # the budget whose nominal is the current one

    @property
    def default_budget(self) -> int:
        """The budget index ``plan`` uses when given none: the last."""
        return len(self.budgets) - 1

    @property
    def config(self) -> MPPIConfig:
        """The config of the budget that planned last (before any plan: the default's)."""
        return self.planners[self.default_budget if self._last is None else self._last].config

    @property
    def nominal(self) -> torch.Tensor:
        """The current nominal sequence (H of the budget that planned last, 2)."""
        return self.planners[self.default_budget if self._last is None else self._last].nominal

    def reset(self, seed: int | None = None) -> None:
        """Zero every nominal sequence and reseed every planner's noise alike."""
        for p in self.planners:
            p.reset(seed)
        self._last = None

    def get_state(self) -> dict:
        """Every budget's planner state (``MPPI.get_state``) and the budget that planned
        last."""
        return {"planners": [p.get_state() for p in self.planners], "last": self._last}

    def set_state(self, state: dict) -> None:
        """Back to a ``get_state`` reading."""
        for p, s in zip(self.planners, state["planners"], strict=True):
            p.set_state(s)
        self._last = state["last"]

    def plan(
        self,
        state: torch.Tensor,
        model,
        terrain,
        cost,
        *,
        budget: int | None = None,
        throttle_max: float = 1.0,
    ) -> PlanResult:
        """One MPPI iteration at budget index ``budget`` (None: ``default_budget``),
        warm-started from the last plan, whatever its budget (``MPPI.plan`` for the rest).

        Raises:
            ValueError: ``budget`` is not an index of ``budgets``.
        """
        budget = self.default_budget if budget is None else budget
        if not 0 <= budget < len(self.planners):
            raise ValueError(f"budget index must be in [0, {len(self.planners) - 1}]")
        planner = self.planners[budget]
        if self._last is not None and self._last != budget:
            planner.nominal = resize_nominal(
                self.planners[self._last].nominal, planner.config.horizon
            )
        self._last = budget
        return planner.plan(state, model, terrain, cost, throttle_max=throttle_max)
