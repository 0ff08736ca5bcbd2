"""The selector interface and the registry that builds selectors from names.

A selector picks the model index for the next env step from the observation
(and ``info``), and may learn from the transition afterwards. Names take
keyword parameters: ``ado-proactive:alpha=0.6,gamma=0.2``.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Protocol, runtime_checkable

from ado_gym.errors import ConfigError


@runtime_checkable
class Selector(Protocol):
    name: str

    def reset(self, seed: int | None = None) -> None: ...

    def select(self, obs: dict, info: dict) -> int: ...

    def update(self, obs: dict, action: int, reward: float, next_obs: dict, info: dict) -> None: ...


_REGISTRY: dict[str, tuple[Callable[..., Selector], dict, str | None]] = {}


def register(
    name: str, factory: Callable[..., Selector], positional: str | None = None, **defaults
) -> None:
    """Make ``name`` buildable; ``defaults`` lists the accepted keyword parameters.

    ``positional`` names the parameter that a bare value takes: with
    ``positional="path"``, ``ppo:runs/ppo/model.zip`` means ``ppo:path=runs/ppo/model.zip``.
    """
    _REGISTRY[name] = (factory, defaults, positional)


def _load_builtins() -> None:
    import ado_gym.policies.library  # noqa: F401 - registers the built-in selectors
    import ado_gym.policies.sb3  # noqa: F401 - registers ppo and dqn


def selector_names() -> list[str]:
    """Every registered selector name, sorted."""
    _load_builtins()
    return sorted(_REGISTRY)


def _parse_value(text: str):
    for cast in (int, float):
        try:
            return cast(text)
        except ValueError:
            pass
    return text


def make_selector(spec: str) -> Selector:
    """Build a selector from ``name`` or ``name:key=value,key=value``.

    Raises:
        ConfigError: unknown name or parameter (the message lists the valid ones), or a
            malformed parameter.
    """
    _load_builtins()
    if not isinstance(spec, str):
        raise ConfigError(
            f"a selector spec is a string like 'ado-proactive:gamma=0.2', got {spec!r}"
        )
    name, _, params = spec.partition(":")
    if name not in _REGISTRY:
        raise ConfigError(
            f"unknown selector {name!r}; valid selectors: {', '.join(selector_names())}"
        )
    factory, defaults, positional = _REGISTRY[name]
    kwargs = {}
    if positional and params and "=" not in params:
        return factory(**{**defaults, positional: params})
    for item in filter(None, params.split(",")):
        key, eq, value = item.partition("=")
        if not eq:
            raise ConfigError(f"selector parameter {item!r} must be key=value")
        if key not in defaults:
            valid = ", ".join(defaults) or "(none)"
            raise ConfigError(f"selector {name!r} has no parameter {key!r}; valid: {valid}")
        kwargs[key] = _parse_value(value)
    return factory(**{**defaults, **kwargs})
