"""Registers the built-in selectors by name."""

from __future__ import annotations

from ado_gym.policies.ado import DEFAULT_WEIGHTS, ADOSelector
from ado_gym.policies.bandits import (
    EpsilonGreedySelector,
    HedgeSelector,
    LinUCBSelector,
    RandomSelector,
    ThompsonSelector,
    UCB1Selector,
    WindowOracleSelector,
)
from ado_gym.policies.base import register
from ado_gym.policies.fixed import FixedSelector

for _i, _m in enumerate(("m1", "m2", "m3")):
    register(f"fixed-{_m}", lambda i=_i, m=_m: FixedSelector(i, f"fixed-{m}"))
# ``from=PATH``: weights from ``ado-gym sweep``'s sweep.json (overrides the three weights)
register(
    "ado-reactive",
    lambda **kw: ADOSelector.from_spec(False, **kw),
    **DEFAULT_WEIGHTS,
    **{"from": None},
)
register(
    "ado-proactive",
    lambda **kw: ADOSelector.from_spec(True, **kw),
    **DEFAULT_WEIGHTS,
    **{"from": None},
)

# bandits and simple baselines (ado_gym/policies/bandits.py); n comes from the observation
register("random", RandomSelector)
register("egreedy", EpsilonGreedySelector, epsilon=0.1)
register("ucb1", UCB1Selector, c=1.0)
register("thompson", ThompsonSelector, prior_var=1.0, noise_var=1.0)
register("linucb", LinUCBSelector, alpha=1.0, reg=1.0)
register("hedge", HedgeSelector, eta=0.5, error_weight=0.5, compute_weight=0.05, greedy=0)
register("oracle", WindowOracleSelector, compute_weight=0.0)
