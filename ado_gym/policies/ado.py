"""ADO as a selector: the orchestrator's argmin, computed from the observation alone."""

from __future__ import annotations

import numpy as np

from ado_gym.envs.ado_offroad import unpack_competence
from ado_gym.errors import ArtifactError
from ado_gym.orchestration.score import (
    check_weights,
    proactive_scores,
    reactive_scores,
    select,
)

#: Default weights (accuracy, uncertainty, cost); ``ado-gym sweep`` finds tuned ones.
DEFAULT_WEIGHTS = {"alpha": 1.0, "beta": 1.0, "gamma": 0.3}


class ADOSelector:
    """Reactive (global E, V, C) or proactive (per cluster, weighted by P(k | xi_future)).

    Args:
        proactive: use the competence map and ``terrain_ahead``.
        alpha, beta, gamma: score weights.
    """

    def __init__(
        self, proactive: bool, alpha: float = 1.0, beta: float = 1.0, gamma: float = 0.3
    ) -> None:
        self.proactive = proactive
        self.alpha, self.beta, self.gamma = check_weights(alpha, beta, gamma)
        self.name = "ado-proactive" if proactive else "ado-reactive"

    @classmethod
    def from_spec(
        cls, proactive: bool, alpha: float, beta: float, gamma: float, **kw
    ) -> ADOSelector:
        """Registry factory: ``from=sweep.json`` takes the weights from ``ado-gym sweep``'s
        operating point (or, when that point is of the other mode, from this mode's knee)."""
        path = kw.pop("from", None)
        if path:
            alpha, beta, gamma = weights_from_sweep(str(path), proactive)
        selector = cls(proactive, alpha, beta, gamma)
        if path:
            selector.name += f":from={path}"
        return selector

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


def weights_from_sweep(path: str, proactive: bool) -> tuple[float, float, float]:
    """(alpha, beta, gamma) for this mode from a ``sweep.json`` written by ``ado-gym sweep``."""
    import os

    from ado_gym.artifacts import read_json
    from ado_gym.eval.sweep import load_operating_point

    try:
        op = load_operating_point(path)  # validates the file, errors name it
    except ArtifactError:
        raise
    except ValueError as exc:
        raise ArtifactError(str(exc)) from exc
    mode = "proactive" if proactive else "reactive"
    if op["mode"] == mode:
        return op["alpha"], op["beta"], op["gamma"]
    fix = "rerun `ado-gym sweep` with both modes"
    doc = read_json(
        os.path.join(path, "sweep.json") if os.path.isdir(path) else path, "sweep file", fix
    )
    modes = doc.get("modes") if isinstance(doc, dict) else None
    knee = (
        modes.get(mode, {}).get("knee")
        if isinstance(modes, dict) and isinstance(modes.get(mode), dict)
        else None
    )
    if not isinstance(knee, dict):
        raise ArtifactError(f"{path} has no {mode} sweep; {fix}")
    try:
        return check_weights(knee.get("alpha"), knee.get("beta"), knee.get("gamma"))
    except ValueError as exc:
        raise ArtifactError(f"{path}: {mode} knee: {exc}; {fix}") from exc
