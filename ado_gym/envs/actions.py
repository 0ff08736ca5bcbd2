"""Checking an ``ADOOffroadEnv`` action: a model index, or (model index, budget index)."""

from __future__ import annotations

import numpy as np

from ado_gym.errors import AdoGymError


def is_scalar(action) -> bool:
    """A bare model index: a Python or numpy number, or a one-element array."""
    return np.ndim(action) == 0 or np.size(action) == 1


def check_action(
    action, model_names: tuple[str, ...], budgets, reference_budget: int | None
) -> tuple[int, int | None]:
    """(model index, budget index or None) of a valid action, else ``AdoGymError``.

    Args:
        model_names: the library's names, in action order. budgets: the joint action's
            (K, H) pairs or None. reference_budget: the budget a bare model index runs at.
    """
    if budgets is not None and not is_scalar(action):
        pair = np.asarray(action)
        if pair.shape != (2,) or not np.issubdtype(pair.dtype, np.integer):
            raise AdoGymError(
                f"action must be (model index, budget index), e.g. np.array([2, "
                f"{len(budgets) - 1}]), or a bare model index; got {action!r}"
            )
        model, budget = int(pair[0]), int(pair[1])
        if not 0 <= budget < len(budgets):
            names = ", ".join(f"{k}x{h}" for k, h in budgets)
            raise AdoGymError(
                f"budget index {budget} out of range: valid budget indices are "
                f"0..{len(budgets) - 1} ({names})"
            )
        return check_model(model, model_names), budget
    return check_model(action, model_names), reference_budget


def check_model(action, model_names: tuple[str, ...]) -> int:
    """The model index of a bare action (an int, an integral float or a one-element
    array), else ``AdoGymError`` naming the valid indices."""
    n = len(model_names)
    if isinstance(action, np.ndarray):
        if action.shape not in ((), (1,)):
            raise AdoGymError(f"action must be a single model index, got shape {action.shape}")
        action = action.reshape(-1)[0]
    if isinstance(action, (bool, np.bool_)) or not isinstance(action, (int, np.integer)):
        if isinstance(action, (float, np.floating)) and float(action).is_integer():
            action = int(action)
        else:
            raise AdoGymError(
                f"action must be an int model index in [0, {n - 1}] "
                f"({', '.join(model_names)}), got {action!r}"
            )
    if not 0 <= int(action) < n:
        raise AdoGymError(
            f"action {int(action)} out of range: valid model indices are "
            f"0..{n - 1} ({', '.join(model_names)})"
        )
    return int(action)
