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
        budgets: (K, H) pairs; ``budget`` (the index used by the next ``plan``) starts
            at the last one.
    """

    def __init__(self, config: MPPIConfig, budgets) -> None:
        self.budgets = check_budgets(budgets)
        self.planners = [
            MPPI(dataclasses.replace(config, samples=k, horizon=h)) for k, h in self.budgets
        ]
        self.budget = len(self.budgets) - 1
        self._last: int | None = None  # the budget whose nominal is the current one
        self._throttle_max = 1.0

    @property
    def config(self) -> MPPIConfig:
        """The config of the current budget's planner."""
        return self.planners[self.budget].config

    @property
    def nominal(self) -> torch.Tensor:
        """The current nominal sequence (H of the budget that planned last, 2)."""
        return self.planners[self.budget if self._last is None else self._last].nominal

    @property
    def throttle_max(self) -> float:
        """The throttle cap (latency-scaled speed limit), shared by every budget."""
        return self._throttle_max

    @throttle_max.setter
    def throttle_max(self, value: float) -> None:
        self._throttle_max = value
        for p in self.planners:
            p.throttle_max = value

    def reset(self, seed: int | None = None) -> None:
        """Zero every nominal sequence and reseed every planner's noise alike."""
        for p in self.planners:
            p.reset(seed)
        self._last = None

    def get_state(self) -> dict:
        """Every budget's planner state (``MPPI.get_state``), the budget and the last one."""
        return {
            "planners": [p.get_state() for p in self.planners],
            "budget": self.budget,
            "last": self._last,
            "throttle_max": self._throttle_max,
        }

    def set_state(self, state: dict) -> None:
        """Back to a ``get_state`` reading."""
        for p, s in zip(self.planners, state["planners"], strict=True):
            p.set_state(s)
        self.budget, self._last = state["budget"], state["last"]
        self._throttle_max = state["throttle_max"]

    def plan(self, state: torch.Tensor, model, terrain, cost) -> PlanResult:
        """One MPPI iteration at budget ``self.budget``, warm-started from the last plan."""
        if not 0 <= self.budget < len(self.planners):
            raise ValueError(f"budget index must be in [0, {len(self.planners) - 1}]")
        planner = self.planners[self.budget]
        if self._last is not None and self._last != self.budget:
            planner.nominal = resize_nominal(
                self.planners[self._last].nominal, planner.config.horizon
            )
        self._last = self.budget
        return planner.plan(state, model, terrain, cost)
