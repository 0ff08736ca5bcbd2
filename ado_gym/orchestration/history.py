"""Ring buffer of what the robot executed, at the control rate, for counterfactual replay."""

from __future__ import annotations

import numpy as np


class History:
    """The last ``capacity`` control cycles: state, executed command (with the time it took
    effect, i.e. after the planning latency), responsibilities.

    Args:
        capacity: cycles kept (enough for one replay window plus margin).
        n_clusters: K of the responsibilities stored with each cycle.
    """

    def __init__(self, capacity: int, n_clusters: int) -> None:
        self.capacity = int(capacity)
        self.t = np.zeros(capacity)
        self.t_control = np.zeros(capacity)
        self.states = np.zeros((capacity, 12))
        self.controls = np.zeros((capacity, 2))
        self.resp = np.zeros((capacity, n_clusters))
        self.size = 0
        self._head = 0

    def clear(self) -> None:
        self.size = 0
        self._head = 0

    def get_state(self) -> dict:
        """The ring buffer's arrays (copies), size and head."""
        arrays = {k: getattr(self, k).copy() for k in ("t", "t_control", "states", "controls")}
        return {**arrays, "resp": self.resp.copy(), "size": self.size, "head": self._head}

    def set_state(self, state: dict) -> None:
        """Back to a ``get_state`` reading of a buffer of the same capacity and K."""
        for k in ("t", "t_control", "states", "controls", "resp"):
            getattr(self, k)[...] = state[k]
        self.size, self._head = state["size"], state["head"]

    def record(
        self, t: float, state: np.ndarray, t_control: float, control: np.ndarray, resp: np.ndarray
    ) -> None:
        """Append a cycle: ``state`` at time ``t`` (s); ``control`` acted from ``t_control``."""
        i = self._head
        self.t[i], self.states[i], self.resp[i] = t, state, resp
        self.t_control[i], self.controls[i] = t_control, control
        self._head = (i + 1) % self.capacity
        self.size = min(self.size + 1, self.capacity)

    def newest_time(self) -> float:
        """Time of the newest recorded state, s."""
        return float(self.t[(self._head - 1) % self.capacity])

    def oldest_times(self) -> tuple[float, float]:
        """(state time, command effect time) of the oldest kept cycle, s."""
        i = (self._head - self.size) % self.capacity
        return float(self.t[i]), float(self.t_control[i])

    def arrays(self) -> tuple[np.ndarray, ...]:
        """(t, states, t_control, controls, resp) oldest first."""
        idx = (self._head - self.size + np.arange(self.size)) % self.capacity
        return (
            self.t[idx],
            self.states[idx],
            self.t_control[idx],
            self.controls[idx],
            self.resp[idx],
        )
