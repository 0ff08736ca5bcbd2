"""ADO as a selector: the orchestrator's argmin, computed from the observation alone."""

from __future__ import annotations

import numpy as np

from ado_gym.envs.observation import unpack_competence
from ado_gym.orchestration.score import (
    check_weights,
    proactive_scores,
    reactive_scores,
    select,
)
from ado_gym.policies.operating_point import mode_weights


class ADOSelector:
    """Reactive (global E, V, C) or proactive (per cluster, weighted by P(k | xi_future)).

    Args:
        proactive: use the competence map and ``terrain_ahead``.
        alpha, beta, gamma: score weights (accuracy, uncertainty, cost), >= 0.
        source: a ``sweep.json`` of ``ado-gym sweep`` (or its folder; the spec's
            ``from=PATH``) whose weights replace alpha, beta, gamma: the operating point
            if it is of this mode, else this mode's knee.
    """

    def __init__(
        self,
        proactive: bool,
        alpha: float = 1.0,
        beta: float = 1.0,
        gamma: float = 0.3,
        source: str | None = None,
    ) -> None:
        if source:
            alpha, beta, gamma = mode_weights(str(source), proactive)
        self.proactive = proactive
        self.alpha, self.beta, self.gamma = check_weights(alpha, beta, gamma)
        self.name = "ado-proactive" if proactive else "ado-reactive"
        if source:
            self.name += f":from={source}"

    def reset(self, seed: int | None = None) -> None:
        pass

    def scores(self, obs: dict) -> np.ndarray:
        E, V, C, E_k, V_k = unpack_competence(obs)
        if self.proactive:
            return proactive_scores(
                E_k,
                V_k,
                C,
                np.asarray(obs["terrain_ahead"], dtype=np.float64),
                self.alpha,
                self.beta,
                self.gamma,
            )
        return reactive_scores(E, V, C, self.alpha, self.beta, self.gamma)

    def select(self, obs: dict, info: dict) -> int:
        return int(select(self.scores(obs), unpack_competence(obs)[2]))

    def update(self, obs, action, reward, next_obs, info) -> None:
        pass
