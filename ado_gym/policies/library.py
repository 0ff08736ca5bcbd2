"""Registers the built-in selectors by name."""

from __future__ import annotations

from ado_gym.policies.ado import DEFAULT_WEIGHTS, ADOSelector
from ado_gym.policies.base import register
from ado_gym.policies.fixed import FixedSelector

for _i, _m in enumerate(("m1", "m2", "m3")):
    register(f"fixed-{_m}", lambda i=_i, m=_m: FixedSelector(i, f"fixed-{m}"))
register("ado-reactive", lambda **kw: ADOSelector(False, **kw), **DEFAULT_WEIGHTS)
register("ado-proactive", lambda **kw: ADOSelector(True, **kw), **DEFAULT_WEIGHTS)
