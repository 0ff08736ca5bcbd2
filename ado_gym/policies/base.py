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

A spec read from a file (a log's ``meta.selector``, a dataset's episode list) is data,
not a command: ``file_spec`` matches it against the registered names and refuses an
entry point or a ``trust`` flag in it, unless the user named that same spec on the
command line (``named``). So no log, dataset or sweep file can import a module or make
SB3 unpickle a policy file.
"""

from __future__ import annotations

import dataclasses
import inspect
import re
from collections.abc import Mapping
from typing import Protocol, runtime_checkable

from ado_gym.entry_points import load_entry_point, parse_params, split_entry_point
from ado_gym.errors import ConfigError

__all__ = [
    "SELECTORS",
    "Selector",
    "SelectorEntry",
    "file_spec",
    "load_entry_point",
    "make_selector",
]


@runtime_checkable
class Selector(Protocol):
    """What ``eval.runner.run_episode`` and the evaluation commands call: the extension
    point for selectors of your own (docs/plugins.md).

    Attributes:
        name: label in tables and logs.
    """

    name: str

    def reset(self, seed: int | None = None) -> None:
        """Start an episode: forget the last one; seed any randomness from ``seed``."""
        ...

    def select(self, obs: dict, info: dict) -> int:
        """The model index for the next env step, in 0..n-1 (n = ``len(obs["active_model"])``);
        on a joint-action env, (model, budget) as an int array of shape (2,) may be returned
        instead. ``info`` is the last step's (``reset``'s before the first step)."""
        ...

    def update(self, obs: dict, action: int, reward: float, next_obs: dict, info: dict) -> None:
        """Learn from the transition just taken (or do nothing)."""
        ...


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
    "linucb-ahead": SelectorEntry(f"{_BANDITS}:LinUCBAheadSelector"),
    "hedge": SelectorEntry(f"{_BANDITS}:HedgeSelector"),
    "oracle": SelectorEntry(f"{_BANDITS}:WindowOracleSelector"),
    "carried": SelectorEntry("ado_gym.policies.carried:CarriedSelector"),
    "supervised": SelectorEntry(
        "ado_gym.policies.supervised:SupervisedSelector", positional="path"
    ),
    # the shipped learned selector: the leaderboard row its card names (policies.learned)
    "learned": SelectorEntry("ado_gym.policies.learned:LearnedSelector"),
    "ppo": _sb3("ppo"),
    "dqn": _sb3("dqn"),
}


def selector_names() -> list[str]:
    """Every registered selector name, sorted."""
    return sorted(SELECTORS)


def parameters(entry: SelectorEntry) -> dict:
    """{spec key: default} of the parameters a selector takes (its factory's keyword
    parameters, less the bound ones, under their spec keys). Imports the factory."""
    factory = load_entry_point(entry.entry_point, _METHODS)
    keys = {v: k for k, v in entry.aliases.items()}
    out = {}
    for p in inspect.signature(factory).parameters.values():
        if p.kind in (p.POSITIONAL_OR_KEYWORD, p.KEYWORD_ONLY) and p.name not in entry.bound:
            out[keys.get(p.name, p.name)] = None if p.default is p.empty else p.default
    return out


#: What ``make_selector`` checks a built selector has (the ``Selector`` protocol).
_PROTOCOL = ("name", "reset", "select", "update")
#: The methods a selector class must define before it is built (``name`` may be set in
#: ``__init__``, so it is checked on the built object only).
_METHODS = ("reset", "select", "update")
#: Spec keys that a file may not set: they widen what loading does (``trust=1`` lets SB3
#: unpickle a policy file, which runs code from it).
USER_ONLY_KEYS = ("trust",)

#: ``fixed-mN`` for any N >= 1: always model N - 1 (a plug-in fourth model is ``fixed-m4``).
_FIXED = re.compile(r"fixed-m([1-9][0-9]*)")


def _split_spec(spec: str) -> tuple[str, SelectorEntry, str]:
    """(name, entry, parameter text) of a spec: a registered name or an entry point."""
    name, _, params = spec.partition(":")
    if name in SELECTORS:
        return name, SELECTORS[name], params
    fixed = _FIXED.fullmatch(name)
    if fixed:
        return name, _fixed(int(fixed[1]) - 1), params
    split = split_entry_point(spec)
    if split is not None:
        return split[0], SelectorEntry(split[0]), split[1]
    raise ConfigError(
        f"unknown selector {name!r}; valid selectors: {', '.join(selector_names())}, "
        "fixed-mN for model N, or an entry point 'package.module:Class[:key=value,...]'"
    )


def spec_kwargs(spec: str) -> tuple[str, SelectorEntry, dict]:
    """(name, entry, keyword arguments) of a spec string, as ``make_selector`` builds it
    (a bare value sets the entry's positional parameter)."""
    name, entry, params = _split_spec(spec)
    if entry.positional and params and "=" not in params:
        return name, entry, {entry.positional: params}
    return name, entry, parse_params(f"selector {name!r}", params, parameters(entry), entry.aliases)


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
    name, entry, kwargs = spec_kwargs(spec)
    factory = load_entry_point(entry.entry_point, _METHODS)
    selector = factory(**entry.bound, **kwargs)
    missing = [m for m in _PROTOCOL if not hasattr(selector, m)]
    if missing:
        raise ConfigError(
            f"selector {spec!r} built a {type(selector).__name__} without "
            f"{', '.join(missing)}; a selector needs name, reset(seed), select(obs, info) "
            "and update(obs, action, reward, next_obs, info) (docs/plugins.md)"
        )
    return selector


def file_spec(spec, source: str, named=()) -> str:
    """A selector spec read from a file, checked to be data before anything is built.

    Args:
        spec: the spec as found (any JSON value).
        source: where it was read, for the message (``"log runs/a.npz"``).
        named: specs the user gave on the command line; those are built as given.

    Returns:
        ``spec``, a registered name (or ``fixed-mN``) with parameters and no
        ``trust`` key, or one of ``named``.

    Raises:
        ConfigError: not a string, an entry point or unknown name (a plug-in is rebuilt
            only when the user names it), or a ``trust`` flag.
    """
    if not isinstance(spec, str) or not spec.strip():
        raise ConfigError(
            f"{source}: the selector must be a spec string like 'ado-proactive', got "
            f"{str(spec)[:40]!r}; rerun the command that recorded it"
        )
    if spec in named:
        return spec
    name, _, params = spec.partition(":")
    if name not in SELECTORS and not _FIXED.fullmatch(name):
        raise ConfigError(
            f"{source} names selector {spec[:80]!r}, which is not registered; a spec read "
            "from a file is never imported: to rebuild a plug-in selector, name it "
            "yourself with --selectors"
        )
    entry = SELECTORS.get(name)
    if entry is None or not (entry.positional and params and "=" not in params):
        keys = {item.partition("=")[0] for item in params.split(",") if item}
        bad = sorted(keys & set(USER_ONLY_KEYS))
        if bad:
            raise ConfigError(
                f"{source}: selector {spec[:80]!r} sets {', '.join(bad)}, which is taken "
                "only from the command line, never from a file; name the selector yourself "
                "with --selectors if you trust the policy file"
            )
    return spec
