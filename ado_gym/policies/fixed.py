"""Fixed-model selectors: always the same model (the paper's static baselines)."""

from __future__ import annotations

import numpy as np

from ado_gym.errors import ConfigError


class FixedSelector:
    """Always model ``index`` (``fixed-m1`` is index 0; ``fixed-mN`` for any N).

    On a joint-action env it returns the bare model index, which the env runs at its
    reference budget.

    Raises:
        ConfigError: at the first ``select``, if the env has fewer than ``index + 1`` models.
    """

    def __init__(self, index: int, name: str | None = None) -> None:
        self.index = int(index)
        self.name = name or f"fixed-{index}"

    def reset(self, seed: int | None = None) -> None:
        pass

    def select(self, obs: dict, info: dict) -> int:
        n = int(np.asarray(obs.get("active_model", ())).shape[-1] or self.index + 1)
        if self.index >= n:
            raise ConfigError(
                f"{self.name}: the env has {n} models, so the fixed selectors are "
                f"fixed-m1 .. fixed-m{n}"
            )
        return self.index

    def update(self, obs, action, reward, next_obs, info) -> None:
        pass
