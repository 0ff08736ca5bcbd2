"""The selector interface and the registry that builds selectors from specs.

A selector picks the model index for the next env step from the observation
(and ``info``), and may learn from the transition afterwards.

A spec is a registered name with optional keyword parameters,
``ado-proactive:alpha=0.6,gamma=0.2``, or an entry point of your own,
``my_pkg.selectors:MySelector:window=5``: ``package.module:attribute``, then the
parameters. Registered names are entry-point strings in ``SELECTORS``, resolved only
when a selector is built, so nothing registers itself by being imported. The
parameters a selector accepts, and their defaults, are its factory's keyword
parameters (minus those the name binds).
"""

from __future__ import annotations

import dataclasses
import importlib
import inspect
from collections.abc import Mapping
from typing import Protocol, runtime_checkable

from ado_gym.errors import ConfigError


@runtime_checkable
class Selector(Protocol):
    """What ``eval.runner.run_episode`` and the evaluation commands call."""

    name: str

    def reset(self, seed: int | None = None) -> None: ...

    def select(self, obs: dict, info: dict) -> int: ...

    def update(self, obs: dict, action: int, reward: float, next_obs: dict, info: dict) -> None: ...


@dataclasses.dataclass(frozen=True)
class SelectorEntry:
    """How a registered name builds its selector.

    Attributes:
        entry_point: ``"package.module:attribute"`` (the attribute may be dotted, e.g.
            ``Class.classmethod``): the factory, imported when the selector is built.
        bound: keyword arguments the name fixes (``fixed-m2`` binds ``index=1``).
        positional: the parameter a bare value sets: with ``"path"``, ``ppo:runs/a.zip``
            means ``ppo:path=runs/a.zip``.
        aliases: spec key -> keyword, for keys that are not Python names (``from``).
    """

    entry_point: str
    bound: Mapping = dataclasses.field(default_factory=dict)
    positional: str | None = None
    aliases: Mapping = dataclasses.field(default_factory=dict)


def _fixed(index: int) -> SelectorEntry:
    return SelectorEntry(
        "ado_gym.policies.fixed:FixedSelector", {"index": index, "name": f"fixed-m{index + 1}"}
    )


def _ado(proactive: bool) -> SelectorEntry:
    # ``from=sweep.json``: the weights of ``ado-gym sweep``'s operating point
    return SelectorEntry(
        "ado_gym.policies.ado:ADOSelector",
        {"proactive": proactive},
        aliases={"from": "source"},
    )


def _sb3(algo: str) -> SelectorEntry:
    return SelectorEntry("ado_gym.policies.sb3:SB3Selector", {"algo": algo}, positional="path")


_BANDITS = "ado_gym.policies.bandits"

#: Every registered selector name and its entry.
SELECTORS: dict[str, SelectorEntry] = {
    "fixed-m1": _fixed(0),
    "fixed-m2": _fixed(1),
    "fixed-m3": _fixed(2),
    "ado-reactive": _ado(False),
    "ado-proactive": _ado(True),
    "random": SelectorEntry(f"{_BANDITS}:RandomSelector"),
    "egreedy": SelectorEntry(f"{_BANDITS}:EpsilonGreedySelector"),
    "ucb1": SelectorEntry(f"{_BANDITS}:UCB1Selector"),
    "thompson": SelectorEntry(f"{_BANDITS}:ThompsonSelector"),
    "linucb": SelectorEntry(f"{_BANDITS}:LinUCBSelector"),
    "hedge": SelectorEntry(f"{_BANDITS}:HedgeSelector"),
    "oracle": SelectorEntry(f"{_BANDITS}:WindowOracleSelector"),
    "ppo": _sb3("ppo"),
    "dqn": _sb3("dqn"),
}


def selector_names() -> list[str]:
    """Every registered selector name, sorted."""
    return sorted(SELECTORS)


def load_entry_point(entry_point: str):
    """The object ``"package.module:attribute[.attribute]"`` names (imports the module).

    Raises:
        ConfigError: a malformed string, a module that does not import, or a missing
            attribute.
    """
    module_name, sep, attr = entry_point.partition(":")
    if not sep or not module_name or not attr:
        raise ConfigError(
            f"entry point {entry_point!r} must be 'package.module:attribute', "
            "e.g. 'my_pkg.selectors:MySelector'"
        )
    try:
        obj = importlib.import_module(module_name)
    except ImportError as exc:
        raise ConfigError(
            f"entry point {entry_point!r}: cannot import {module_name} ({exc})"
        ) from exc
    for part in attr.split("."):
        try:
            obj = getattr(obj, part)
        except AttributeError:
            raise ConfigError(
                f"entry point {entry_point!r}: {module_name} has no attribute {attr!r}"
            ) from None
    return obj


def _parse_value(text: str):
    for cast in (int, float):
        try:
            return cast(text)
        except ValueError:
            pass
    return text


def parameters(entry: SelectorEntry) -> dict:
    """{spec key: default} of the parameters a selector takes (its factory's keyword
    parameters, less the bound ones, under their spec keys). Imports the factory."""
    factory = load_entry_point(entry.entry_point)
    keys = {v: k for k, v in entry.aliases.items()}
    out = {}
    for p in inspect.signature(factory).parameters.values():
        if p.kind in (p.POSITIONAL_OR_KEYWORD, p.KEYWORD_ONLY) and p.name not in entry.bound:
            out[keys.get(p.name, p.name)] = None if p.default is p.empty else p.default
    return out


def _split_spec(spec: str) -> tuple[str, SelectorEntry, str]:
    """(name, entry, parameter text) of a spec: a registered name or an entry point."""
    name, _, params = spec.partition(":")
    if name in SELECTORS:
        return name, SELECTORS[name], params
    attr, _, params = params.partition(":")
    if (
        name.replace(".", "_").isidentifier()
        and attr
        and all(part.isidentifier() for part in attr.split("."))
    ):
        return f"{name}:{attr}", SelectorEntry(f"{name}:{attr}"), params
    raise ConfigError(
        f"unknown selector {name!r}; valid selectors: {', '.join(selector_names())}, "
        "or an entry point 'package.module:Class[:key=value,...]'"
    )


def make_selector(spec: str) -> Selector:
    """Build a selector from ``name``, ``name:key=value,key=value`` or
    ``package.module:Class[:key=value,...]``.

    Raises:
        ConfigError: unknown name or parameter (the message lists the valid ones), a
            malformed parameter, or an entry point that does not resolve.
    """
    if not isinstance(spec, str):
        raise ConfigError(
            f"a selector spec is a string like 'ado-proactive:gamma=0.2', got {spec!r}"
        )
    name, entry, params = _split_spec(spec)
    accepted = parameters(entry)
    factory = load_entry_point(entry.entry_point)
    kwargs = {}
    if entry.positional and params and "=" not in params:
        kwargs[entry.positional] = params
    else:
        for item in filter(None, params.split(",")):
            key, eq, value = item.partition("=")
            if not eq:
                raise ConfigError(f"selector parameter {item!r} must be key=value")
            if key not in accepted:
                valid = ", ".join(accepted) or "(none)"
                raise ConfigError(f"selector {name!r} has no parameter {key!r}; valid: {valid}")
            kwargs[entry.aliases.get(key, key)] = _parse_value(value)
    return factory(**entry.bound, **kwargs)
