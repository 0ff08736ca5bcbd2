"""ADO as a selector: the orchestrator's argmin, computed from the observation alone."""

from __future__ import annotations

import numpy as np

from ado_gym.orchestration.score import proactive_scores, reactive_scores, select

#: Default weights (accuracy, uncertainty, cost); ``ado-gym sweep`` finds tuned ones.
DEFAULT_WEIGHTS = {"alpha": 1.0, "beta": 1.0, "gamma": 0.3}


class ADOSelector:
    """Reactive (global E, V, C) or proactive (per cluster, weighted by P(k | xi_future)).

    Args:
        proactive: use the competence map and ``terrain_ahead``.
        alpha, beta, gamma: score weights.
    """

    def __init__(self, proactive: bool, alpha: float = 1.0, beta: float = 1.0,
                 gamma: float = 0.3) -> None:
        for key, v in (("alpha", alpha), ("beta", beta), ("gamma", gamma)):
            if not (isinstance(v, (int, float)) and v >= 0):
                raise ValueError(f"ADO {key} must be a number >= 0, got {v!r}")
        self.proactive = proactive
        self.alpha, self.beta, self.gamma = float(alpha), float(beta), float(gamma)
        self.name = ("ado-proactive" if proactive else "ado-reactive")

    def reset(self, seed: int | None = None) -> None:
        pass

    def scores(self, obs: dict) -> np.ndarray:
        comp = np.asarray(obs["competence"], dtype=np.float64)
        C = comp[:, 2]
        if self.proactive:
            cmap = np.asarray(obs["competence_map"], dtype=np.float64)
            return proactive_scores(cmap[..., 0], cmap[..., 1], C,
                                    np.asarray(obs["terrain_ahead"], dtype=np.float64),
                                    self.alpha, self.beta, self.gamma)
        return reactive_scores(comp[:, 0], comp[:, 1], C, self.alpha, self.beta, self.gamma)

    def select(self, obs: dict, info: dict) -> int:
        return int(select(self.scores(obs), np.asarray(obs["competence"])[:, 2]))

    def update(self, obs, action, reward, next_obs, info) -> None:
        pass
