"""The weight grid of the sweep: the paper's Table III (alpha, beta, gamma) configurations."""

from __future__ import annotations

import dataclasses

import numpy as np

from ado_gym.policies.operating_point import MODES

__all__ = ["MODES", "TABLE3_GRID", "Grid", "as_configs"]


@dataclasses.dataclass(frozen=True, eq=False)
class Grid:
    """A product grid of weights; configurations run alpha-major, then beta, then gamma.

    Attributes:
        alpha, beta, gamma: 1-D axes (unitless weights >= 0).
    """

    alpha: np.ndarray
    beta: np.ndarray
    gamma: np.ndarray

    def __len__(self) -> int:
        return self.alpha.size * self.beta.size * self.gamma.size

    def configs(self) -> np.ndarray:
        """(len(self), 3) float64 rows (alpha, beta, gamma)."""
        a, b, g = np.meshgrid(self.alpha, self.beta, self.gamma, indexing="ij")
        return np.stack([a.ravel(), b.ravel(), g.ravel()], axis=1)


def _axis(steps: int, per_unit: int) -> np.ndarray:
    """0, 1/per_unit, ..., steps/per_unit from integers: each value is the double nearest
    its decimal (0.07 == 7 / 100), which float accumulation would not give."""
    axis = np.arange(steps + 1) / per_unit
    axis.setflags(write=False)
    return axis


#: The paper's Table III: alpha 0..1 step .01, beta 0..3 step .1, gamma 0..1 step .01.
TABLE3_GRID = Grid(alpha=_axis(100, 100), beta=_axis(30, 10), gamma=_axis(100, 100))


def as_configs(grid) -> np.ndarray:
    """A ``Grid`` or an (N, 3) array-like -> (N, 3) float64, checked finite and >= 0."""
    configs = grid.configs() if isinstance(grid, Grid) else np.asarray(grid, np.float64)
    configs = np.atleast_2d(configs)
    if configs.ndim != 2 or configs.shape[1] != 3:
        raise ValueError(
            f"configurations must be (N, 3) rows (alpha, beta, gamma), got shape {configs.shape}"
        )
    if not (np.isfinite(configs).all() and (configs >= 0).all()):
        raise ValueError("alpha, beta, gamma must be finite numbers >= 0 (as ADOSelector's)")
    return configs
