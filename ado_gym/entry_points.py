"""Entry-point strings and specs: how plug-in models and selectors are named.

An *entry point* is ``"package.module:attribute"`` (the attribute may be dotted, e.g.
``Class.classmethod``): the object it names is imported only when something is built
from it, so nothing registers itself by being imported. A *spec* is a registered name or
an entry point, then optional keyword parameters::

    ado-proactive:alpha=0.6,gamma=0.2          a registered selector with parameters
    my_pkg.selectors:MySelector:window=5       a selector of your own
    my_pkg.models:MyModel                      a kinodynamic model of your own

The registries (``dynamics.registry.MODELS``, ``policies.base.SELECTORS``) are tables of
entry-point strings; this module resolves them and parses the parameters, for both.
Standard library only.
"""

from __future__ import annotations

import importlib

from ado_gym.errors import ConfigError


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
            f"entry point {entry_point!r}: cannot import {module_name} ({exc}); is its "
            "folder on PYTHONPATH?"
        ) from exc
    for part in attr.split("."):
        try:
            obj = getattr(obj, part)
        except AttributeError:
            raise ConfigError(
                f"entry point {entry_point!r}: {module_name} has no attribute {attr!r}"
            ) from None
    return obj


def split_entry_point(spec: str) -> tuple[str, str] | None:
    """``("package.module:attribute", parameter text)`` if ``spec`` starts with an entry
    point (``package.module:Attr[:key=value,...]``), else None (a plain name)."""
    name, _, rest = spec.partition(":")
    attr, _, params = rest.partition(":")
    if (
        name
        and name.replace(".", "_").isidentifier()
        and attr
        and all(part.isidentifier() for part in attr.split("."))
    ):
        return f"{name}:{attr}", params
    return None


def parse_value(text: str):
    """``"3"`` -> 3, ``"0.5"`` -> 0.5, anything else stays a string."""
    for cast in (int, float):
        try:
            return cast(text)
        except ValueError:
            pass
    return text


def parse_params(what: str, params: str, accepted, aliases=None) -> dict:
    """``"key=value,key=value"`` -> {keyword: value}, each key one of ``accepted``.

    Args:
        what: named in the messages, e.g. ``"selector 'ucb1'"``.
        accepted: the spec keys allowed (``None``: any key).
        aliases: spec key -> keyword, for keys that are not Python names (``from``).

    Raises:
        ConfigError: an item without ``=`` or an unknown key (listing the valid ones).
    """
    aliases = aliases or {}
    out = {}
    for item in filter(None, params.split(",")):
        key, eq, value = item.partition("=")
        if not eq:
            raise ConfigError(f"{what} parameter {item!r} must be key=value")
        if accepted is not None and key not in accepted:
            valid = ", ".join(accepted) or "(none)"
            raise ConfigError(f"{what} has no parameter {key!r}; valid: {valid}")
        out[aliases.get(key, key)] = parse_value(value)
    return out
