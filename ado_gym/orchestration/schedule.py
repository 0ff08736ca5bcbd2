"""Which models counterfactual replay scores at a control cycle (torch-free).

The active model is replayed every cycle; inactive model i whenever
``(cycle + i) % inactive_every == 0``, staggered so the cost per cycle stays flat.
``CounterfactualReplay`` runs this schedule online and the log-replay env
(``envs.replay``) recomputes it for the model an agent picks.
"""

from __future__ import annotations

import numpy as np


def inactive_due(cycles, n: int, inactive_every: int) -> np.ndarray:
    """(..., n) bool: model i is due as an inactive model at each of ``cycles`` (...,)."""
    return (np.asarray(cycles)[..., None] + np.arange(n)) % inactive_every == 0


def due_models(active: int, cycle: int, n: int, inactive_every: int) -> list[int]:
    """Models to score at control cycle ``cycle``: the active one and the inactive due."""
    due = inactive_due(cycle, n, inactive_every)
    return [i for i in range(n) if i == active or bool(due[i])]
