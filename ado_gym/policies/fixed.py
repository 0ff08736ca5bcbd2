"""Fixed-model selectors: always the same model (the paper's static baselines)."""

from __future__ import annotations

import numpy as np

from ado_gym.errors import ConfigError


class FixedSelector:
    """Always model ``index`` (``fixed-m1`` is index 0; ``fixed-mN`` for any N).

    On a joint-action env it returns the bare model index, which the env runs at its
    reference budget, or with ``budget`` the joint action ``[index, budget]``: one fixed
    (model, MPPI budget) arm (``fixed-m3:budget=4`` is M3 at the joint env's fifth (K, H)
    pair, K = 250 and H = 30 of the default budgets).

    Raises:
        ConfigError: ``budget`` not an integer >= 0; at the first ``select``, if the env
            has fewer than ``index + 1`` models, or ``budget`` is set and the env has no
            joint action or fewer than ``budget + 1`` budgets.
    """

    def __init__(self, index: int, name: str | None = None, budget: int | None = None) -> None:
        self.index = int(index)
        self.name = name or f"fixed-{index}"
        if budget is not None and (
            isinstance(budget, bool) or not isinstance(budget, int) or budget < 0
        ):
            raise ConfigError(
                f"{self.name}: budget is an index of the joint action's budgets (0, 1, ...), "
                f"got {budget!r}"
            )
        self.budget = budget

    def reset(self, seed: int | None = None) -> None:
        pass

    def select(self, obs: dict, info: dict) -> int | np.ndarray:
        n = int(np.asarray(obs.get("active_model", ())).shape[-1] or self.index + 1)
        if self.index >= n:
            raise ConfigError(
                f"{self.name}: the env has {n} models, so the fixed selectors are "
                f"fixed-m1 .. fixed-m{n}"
            )
        if self.budget is None:
            return self.index
        # the joint action's observation has one active-budget flag per budget
        n_budgets = int(np.asarray(obs.get("active_budget", ())).shape[-1])
        if self.budget >= n_budgets:
            raise ConfigError(
                f"{self.name}:budget={self.budget} needs a joint-action env with at least "
                f"{self.budget + 1} budgets (env kwarg budgets, e.g. 'default'); this env "
                f"has {n_budgets}"
            )
        return np.array([self.index, self.budget], dtype=np.int64)

    def update(self, obs, action, reward, next_obs, info) -> None:
        pass
