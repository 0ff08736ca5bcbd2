"""Fixed-model selectors: always the same model (the paper's static baselines)."""

from __future__ import annotations


class FixedSelector:
    """Always model ``index``."""

    def __init__(self, index: int, name: str | None = None) -> None:
        self.index = int(index)
        self.name = name or f"fixed-{index}"

    def reset(self, seed: int | None = None) -> None:
        pass

    def select(self, obs: dict, info: dict) -> int:
        return self.index

    def update(self, obs, action, reward, next_obs, info) -> None:
        pass
