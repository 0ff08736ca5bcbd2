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

An entry point builds only what can be a model or a selector: a class (which, given a
``protocol``, defines its methods) or a factory function written in Python outside the
standard library. A builtin (``os:system``), a module, a constant or a standard-library
function (``subprocess:run``) is refused before anything is called. Entry points are
resolved only for specs the user typed: a spec read from a file (a log, a dataset, a
sweep file) is matched against the registered names instead (``policies.base``).
Standard library only.
"""

from __future__ import annotations

import importlib
import inspect
import sys
import types

from ado_gym.errors import ConfigError


def _stdlib(module: str | None) -> bool:
    """True for a module of the standard library (or builtins): nothing there is a plug-in."""
    top = (module or "builtins").partition(".")[0]
    return top in sys.stdlib_module_names or top == "builtins"


def check_factory(obj, entry_point: str, protocol: tuple[str, ...] = ()) -> None:
    """Refuse anything ``entry_point`` names that is not a plug-in class or factory.

    Args:
        obj: what the entry point resolved to.
        protocol: method names a class must define (``("reset", "select", "update")``);
            a factory's result is checked by its caller after it is built.

    Raises:
        ConfigError: a builtin, module, constant or standard-library object, or a class
            without the protocol's methods.
    """
    kind = type(obj).__name__
    if inspect.isclass(obj):
        if _stdlib(obj.__module__):
            raise ConfigError(
                f"entry point {entry_point!r} names the standard-library class {kind}: it is "
                "not a class or factory of a model or selector; name your own class"
            )
        missing = [m for m in protocol if not callable(getattr(obj, m, None))]
        if missing:
            raise ConfigError(
                f"entry point {entry_point!r}: class {obj.__name__} has no "
                f"{', '.join(missing)} method; it must implement {', '.join(protocol)} "
                "(docs/plugins.md)"
            )
        return
    func = obj.__func__ if isinstance(obj, types.MethodType) else obj
    if not isinstance(func, types.FunctionType):
        raise ConfigError(
            f"entry point {entry_point!r} names a {kind}, which is not a class or factory: "
            "an entry point must name a class or a Python function that returns a "
            "model or selector"
        )
    if _stdlib(func.__module__):
        raise ConfigError(
            f"entry point {entry_point!r} names the standard-library function "
            f"{func.__module__}.{func.__qualname__}, which is not a class or factory of a "
            "model or selector; name your own class or factory"
        )


def load_entry_point(entry_point: str, protocol: tuple[str, ...] = ()):
    """The class or factory ``"package.module:attribute[.attribute]"`` names (imports the
    module), checked by ``check_factory`` before anything calls it.

    Args:
        protocol: method names a class must define (see ``check_factory``).

    Raises:
        ConfigError: a malformed string, a module that does not import, a missing
            attribute, or an object that is not a plug-in class or factory.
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
    check_factory(obj, entry_point, protocol)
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
