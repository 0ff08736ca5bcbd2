"""ADO as a selector: the orchestrator's argmin, computed from the observation alone."""

from __future__ import annotations

import numpy as np

from ado_gym.config import check_number
from ado_gym.envs.observation import unpack_budget_cost, unpack_competence
from ado_gym.errors import ConfigError
from ado_gym.orchestration.score import (
    check_weights,
    proactive_scores,
    reactive_scores,
    select,
)
from ado_gym.policies.operating_point import mode_weights

#: The default compute weight, chosen on tuning data (proving-ground seeds 100-102 and the
#: procedural validation split); the measurements and the trade-off it makes are in
#: docs/results.md ("How the compute weight was chosen") and results/gamma.
DEFAULT_GAMMA = 0.375


class ADOSelector:
    """Reactive (global E, V, C) or proactive (per cluster, weighted by P(k | xi_future)).

    On a joint-action env (an observation with ``budget_cost``) it scores every (model i,
    budget b) pair with the cost of that pair: ``J_ib = alpha E_i + beta V_i + gamma
    C_ib`` (proactive: ``sum_k p_k (alpha E_ik + beta V_ik) + gamma C_ib sum_k p_k``) and
    plays the argmin (ties to the cheaper pair). A model's competence is shared by its
    budgets: counterfactual replay scores the model on the executed controls, which says
    nothing about how well a K x H plan would steer. So the score sees what a budget
    costs but not what it buys, and with gamma > 0 it always takes each model's cheapest
    budget (docs/joint.md); ``budget=INDEX`` fixes the budget and selects the model only.

    Args:
        proactive: use the competence map and ``terrain_ahead``.
        alpha, beta, gamma: score weights (accuracy, uncertainty, cost), >= 0.
        source: a ``sweep.json`` of ``ado-gym sweep`` (or its folder; the spec's
            ``from=PATH``) whose weights replace alpha, beta, gamma: the operating point
            if it is of this mode, else this mode's knee.
        budget: on a joint-action env, always this budget index (None: score the pairs).
    """

    def __init__(
        self,
        proactive: bool,
        alpha: float = 1.0,
        beta: float = 1.0,
        gamma: float = DEFAULT_GAMMA,
        source: str | None = None,
        budget: int | None = None,
    ) -> None:
        if source:
            alpha, beta, gamma = mode_weights(str(source), proactive)
        self.proactive = proactive
        self.alpha, self.beta, self.gamma = check_weights(alpha, beta, gamma)
        if budget is not None:
            budget = int(check_number("budget", budget, 0, integer=True))
        self.budget = budget
        self.name = "ado-proactive" if proactive else "ado-reactive"
        if source:
            self.name += f":from={source}"
        if budget is not None:
            self.name += f"{',' if source else ':'}budget={budget}"

    def reset(self, seed: int | None = None) -> None:
        pass

    def scores(self, obs: dict, cost: np.ndarray | None = None) -> np.ndarray:
        """J (n,) from the observation's competence, or J (n, B) with ``cost`` C_ib (n, B)
        in place of C_i."""
        E, V, C, E_k, V_k = unpack_competence(obs)
        if cost is not None:  # one column per budget: the competence broadcasts over them
            C, E, V, E_k, V_k = cost, E[:, None], V[:, None], E_k[:, None], V_k[:, None]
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

    def select(self, obs: dict, info: dict):
        """The model index; on a joint-action env, the (model, budget) pair as an array."""
        cost = unpack_budget_cost(obs)
        if cost is None:
            return int(select(self.scores(obs), unpack_competence(obs)[2]))
        if self.budget is not None:
            if self.budget >= cost.shape[1]:
                raise ConfigError(
                    f"{self.name}: the env has {cost.shape[1]} budgets (0..{cost.shape[1] - 1})"
                )
            cost = cost[:, self.budget : self.budget + 1]
        J = self.scores(obs, cost)
        i, b = divmod(int(select(J.ravel(), cost.ravel())), cost.shape[1])
        return np.array([i, b if self.budget is None else self.budget])

    def update(self, obs, action, reward, next_obs, info) -> None:
        pass
