"""Counterfactual replay: roll every model through the controls the robot really executed.

Each control cycle, for the most recent complete window (N model steps ending
at the newest recorded state), a model is rolled out open loop from the
window's first true state through the executed controls and scored with the
paper's discounted residual error. The active model is scored every cycle,
each inactive one every ``inactive_every`` cycles (staggered, so the cost per
cycle stays flat). Because the error depends only on what was executed, it is
the same whichever model was driving.

The replays run on the CPU, with the library's CPU models and the CPU map, whatever the
planner's device. A batch is a few windows of N = 10 steps: its cost is per-op overhead,
not arithmetic (M3 on one window about 1.7 ms on a CPU core, 0.36 ms per cycle batched per
decision; docs/ado.md). On a GPU the same batch would be about 400 kernel launches (some
40 ops per step) of 5-10 us each, 2-4 ms by that estimate, plus the copies of the windows
in and the errors out: no cheaper than the CPU (not measured: no GPU was at hand). On the
CPU the errors, and with them the competence map, are also the same whichever device plans.
"""

from __future__ import annotations

import time

import numpy as np
import torch

from ado_gym.config import ResidualConfig
from ado_gym.orchestration.history import History
from ado_gym.orchestration.residual import discounted_residual_error
from ado_gym.orchestration.schedule import due_models
from ado_gym.orchestration.windowing import interpolate_windows


class CounterfactualReplay:
    """Scores the library on the latest window of a ``History``.

    Args:
        library: the models (``KinodynamicModel``), in action order.
        residual: window length N and discount lambda.
        dt: model step, s.
        inactive_every: cycles between evaluations of an inactive model (>= 1).
    """

    def __init__(
        self,
        library,
        residual: ResidualConfig | None = None,
        dt: float = 0.15,
        inactive_every: int = 5,
    ) -> None:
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
        return due_models(active, cycle, len(self.library), self.inactive_every)

    def ready(self, history: History) -> bool:
        """Whether the newest recorded state ends a complete window (the first command must
        already act at the window start)."""
        if history.size < 2:
            return False
        t, t_control = history.oldest_times()
        return history.newest_time() - max(t, t_control) >= self.span_s - 1e-9

    def windows(
        self, history: History, ends: np.ndarray
    ) -> tuple[torch.Tensor, torch.Tensor, np.ndarray]:
        """Windows ending at the recorded state times ``ends`` (M,), s.

        Returns:
            states (M, N + 1, 12), controls (M, N, 2) clamped to [-1, 1], float32, and
            P(k | xi) at each window start (M, K).
        """
        t, states, t_control, controls, resp = history.arrays()
        starts = np.asarray(ends, dtype=np.float64) - self.span_s
        s, u = interpolate_windows(
            t, states, t_control, controls, starts, self.residual.window, self.dt
        )
        k = np.searchsorted(t, starts + 1e-9, side="right") - 1
        return (
            torch.from_numpy(s).float(),
            torch.from_numpy(u).float().clamp(-1, 1),
            resp[np.maximum(k, 0)],
        )

    @torch.inference_mode()
    def evaluate_many(
        self, history: History, requests: list[tuple[float, list[int]]], terrain
    ) -> list[tuple[dict[int, float], np.ndarray]]:
        """Residual errors on several windows at once.

        Args:
            requests: (window end time in s, a recorded state time; models to score) per
                window, each window complete (``ready`` when its end was the newest state).

        Returns:
            per request, ({model index: e_i}, P(k | xi) at the window start). Each model is
            rolled out once over all windows that ask for it: a replay of one short window
            costs mostly fixed per-call work, so batching the windows of one decision is
            several times cheaper than replaying them one by one. ``last_time_s`` holds the
            wall time spent.
        """
        start = time.perf_counter()
        out = []
        if requests:
            states, controls, resp = self.windows(history, np.array([r[0] for r in requests]))
            errors: list[dict[int, float]] = [{} for _ in requests]
            for i, model in enumerate(self.library):
                rows = [j for j, (_, models) in enumerate(requests) if i in models]
                if not rows:
                    continue
                idx = torch.tensor(rows, device="cpu")
                pred = model.rollout(states[idx, 0], controls[idx], terrain)
                e = discounted_residual_error(pred, states[idx], self.residual.lam)
                for j, ej in zip(rows, e.tolist(), strict=True):
                    errors[j][i] = ej
            out = list(zip(errors, resp, strict=True))
        self.last_time_s = time.perf_counter() - start
        return out

    def evaluate(
        self, history: History, models: list[int], terrain
    ) -> tuple[dict[int, float], np.ndarray | None]:
        """Residual error e_i of each model in ``models`` on the latest window.

        Returns:
            ({model index: e_i}, P(k | xi) at the window start); empty when the
            history is shorter than a window. ``last_time_s`` holds the wall time spent.
        """
        if not self.ready(history):
            self.last_time_s = 0.0
            return {}, None
        return self.evaluate_many(history, [(history.newest_time(), list(models))], terrain)[0]
