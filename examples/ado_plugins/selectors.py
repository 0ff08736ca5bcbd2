"""``StickySelector``: a selector of your own, ADO's proactive score with a switching margin.

ADO switches whenever another model's score J is lower, however slightly. This selector
keeps the model in use until another one scores lower by more than ``margin`` (a
fraction of the current model's J), trading a little accuracy for fewer switches.

Use it as ``ado_plugins.selectors:StickySelector:margin=0.2`` (this folder's parent on
``PYTHONPATH``), e.g. ``ado-gym compare --selectors ado-proactive
ado_plugins.selectors:StickySelector:margin=0.2``. It implements the ``Selector``
protocol of ``ado_gym.policies.base``: ``name``, ``reset``, ``select``, ``update``.
"""

from __future__ import annotations

from ado_gym.errors import ConfigError
from ado_gym.policies.ado import DEFAULT_GAMMA, ADOSelector


class StickySelector:
    """Proactive ADO that switches model only for a relative gain above ``margin``.

    Args:
        margin: relative score gain a switch needs, >= 0 (0 is ADO itself).
        alpha, beta, gamma: ADO's score weights (ADO's defaults).
    """

    def __init__(
        self,
        margin: float = 0.2,
        alpha: float = 1.0,
        beta: float = 1.0,
        gamma: float = DEFAULT_GAMMA,
    ) -> None:
        if not isinstance(margin, (int, float)) or not 0 <= margin < 10:
            raise ConfigError(f"sticky: margin must be a number in [0, 10), got {margin!r}")
        self.margin = float(margin)
        self.ado = ADOSelector(True, alpha, beta, gamma)
        self.name = f"sticky:margin={margin:g}"
        self.reset()

    def reset(self, seed: int | None = None) -> None:
        self.current: int | None = None

    def select(self, obs: dict, info: dict) -> int:
        scores = self.ado.scores(obs)
        best = int(self.ado.select(obs, info))
        if self.current is None or scores[best] < (1 - self.margin) * scores[self.current]:
            self.current = best
        return self.current

    def update(self, obs, action, reward, next_obs, info) -> None:
        pass
