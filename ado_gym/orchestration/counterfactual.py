"""Counterfactual replay: roll every model through the controls the robot really executed.

Each control cycle, for the most recent complete window (N model steps ending
at the newest recorded state), a model is rolled out open loop from the
window's first true state through the executed controls and scored with the
paper's discounted residual error. The active model is scored every cycle,
each inactive one every ``inactive_every`` cycles (staggered, so the cost per
cycle stays flat). Because the error depends only on what was executed, it is
the same whichever model was driving.
"""

from __future__ import annotations

import time

import numpy as np
import torch

from ado_gym.config import ResidualConfig
from ado_gym.orchestration.history import History
from ado_gym.orchestration.residual import discounted_residual_error
from ado_gym.orchestration.windowing import interpolate_windows


class CounterfactualReplay:
    """Scores the library on the latest window of a ``History``.

    Args:
        library: the models (``KinodynamicModel``), in action order.
        residual: window length N and discount lambda.
        dt: model step, s.
        inactive_every: cycles between evaluations of an inactive model (>= 1).
    """

    def __init__(self, library, residual: ResidualConfig | None = None, dt: float = 0.15,
                 inactive_every: int = 5) -> None:
        if inactive_every < 1:
            raise ValueError(f"inactive_every must be >= 1, got {inactive_every!r}")
        self.library = list(library)
        self.residual = residual or ResidualConfig()
        self.dt = float(dt)
        self.inactive_every = int(inactive_every)
        self.last_time_s = 0.0

    @property
    def span_s(self) -> float:
        """Length of a window, s."""
        return self.residual.window * self.dt

    def due(self, active: int, cycle: int) -> list[int]:
        """Models to score at control cycle ``cycle``: the active one and the inactive due."""
        n = len(self.library)
        return [i for i in range(n)
                if i == active or (cycle + i) % self.inactive_every == 0]

    def latest_window(self, history: History) -> tuple[torch.Tensor, torch.Tensor,
                                                        np.ndarray] | None:
        """(states (1, N + 1, 12), controls (1, N, 2), P(k | xi) at the window start) or None."""
        t, states, t_control, controls, resp = history.arrays()
        # the first command must already act at the window start
        if len(t) < 2 or t[-1] - max(t[0], t_control[0]) < self.span_s - 1e-9:
            return None
        start = t[-1] - self.span_s
        s, u = interpolate_windows(t, states, t_control, controls, np.array([start]),
                                   self.residual.window, self.dt)
        k = int(np.searchsorted(t, start + 1e-9, side="right") - 1)
        return (torch.from_numpy(s).float(), torch.from_numpy(u).float().clamp(-1, 1),
                resp[max(k, 0)])

    @torch.inference_mode()
    def evaluate(self, history: History, models: list[int], terrain
                 ) -> tuple[dict[int, float], np.ndarray | None]:
        """Residual error e_i of each model in ``models`` on the latest window.

        Returns:
            ({model index: e_i}, P(k | xi) at the window start); empty when the
            history is shorter than a window. ``last_time_s`` holds the wall time spent.
        """
        start = time.perf_counter()
        window = self.latest_window(history)
        if window is None:
            self.last_time_s = time.perf_counter() - start
            return {}, None
        states, controls, resp = window
        errors = {}
        for i in models:
            pred = self.library[i].rollout(states[:, 0], controls, terrain)
            errors[i] = float(discounted_residual_error(pred, states, self.residual.lam)[0])
        self.last_time_s = time.perf_counter() - start
        return errors, resp
