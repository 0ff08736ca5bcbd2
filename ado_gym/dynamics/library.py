"""The model library: a registry of kinodynamic models by name, and models of your own.

A library is built from model specs, one per action index (``EnvConfig.models``):

- a registered name, ``M1``, ``M2``, ``M3`` (``MODELS``: entry-point strings, resolved
  only when a library is built, so importing this module loads no model and no torch);
- an entry point of your own, ``my_pkg.models:MyModel`` (a class or any factory that
  returns a model), optionally with keyword parameters,
  ``my_pkg.models:Ensemble:members=3``.

Every model is checked when it is built: its declarations (``name``, ``config.dt``,
``latency_ms``, ``reads_terrain``) and one cheap probe rollout against the protocol
(``dynamics.probe``). A bad spec or a model that breaks the protocol raises a one-line
``ConfigError`` naming the spec. The protocol and the declarations are documented in
``dynamics.base.KinodynamicModel`` and docs/plugins.md.
"""

from __future__ import annotations

import copy
import inspect
import math
import os

from ado_gym.entry_points import load_entry_point, parse_params, split_entry_point
from ado_gym.errors import AdoGymError, ConfigError

#: Registered model names and the entry points that build them.
MODELS = {
    "M1": "ado_gym.dynamics.m1_bicycle:BicycleSE3",
    "M2": "ado_gym.dynamics.library:load_m2",
    "M3": "ado_gym.dynamics.library:load_m3",
}
#: The paper's library, cheapest first: index i of the env's action is DEFAULT_MODELS[i].
DEFAULT_MODELS = ("M1", "M2", "M3")
#: The paper's model names (the default library's).
MODEL_NAMES = DEFAULT_MODELS
#: Most models in a library (the sweep stores model indices as int8).
MAX_MODELS = 127


def load_m2(weights_dir: str | None = None):
    """M2 with the weights of ``weights_dir`` (default: the shipped ones)."""
    from ado_gym.dynamics.m2_residual import M2_WEIGHTS, BicycleResidual

    return BicycleResidual.load(_weights(M2_WEIGHTS, weights_dir))


def load_m3(weights_dir: str | None = None):
    """M3 with the weights of ``weights_dir`` (default: the shipped ones)."""
    from ado_gym.dynamics.m3_terrain_net import M3_WEIGHTS, TerrainNet

    return TerrainNet.load(_weights(M3_WEIGHTS, weights_dir))


def _weights(shipped: str, weights_dir: str | None) -> str:
    return shipped if weights_dir is None else os.path.join(weights_dir, os.path.basename(shipped))


def _split(spec) -> tuple[str, str]:
    """(entry point, parameter text) of a model spec.

    Raises:
        ConfigError: not a string, or neither a registered name nor an entry point.
    """
    if not isinstance(spec, str):
        raise ConfigError(
            f"a model spec is a string like 'M2' or 'my_pkg.models:MyModel', got {spec!r}"
        )
    name, _, params = spec.partition(":")
    if name in MODELS:
        return MODELS[name], params
    split = split_entry_point(spec)
    if split is None:
        raise ConfigError(
            f"unknown model {spec!r}; valid: {', '.join(MODELS)}, or an entry point "
            "'package.module:ModelClass[:key=value,...]' (docs/plugins.md)"
        )
    return split


def check_model_specs(specs, minimum: int = 2) -> tuple[str, ...]:
    """``specs`` as a tuple if it is a list of ``minimum`` or more distinct model specs
    of valid form (nothing is imported: ``load_library`` resolves them).

    Raises:
        ConfigError: naming the bad spec.
    """
    if isinstance(specs, str) or not isinstance(specs, (list, tuple)):
        raise ConfigError(
            f"models must be a list of model specs, e.g. ['M1', 'M3', "
            f"'my_pkg.models:MyModel'], got {specs!r}"
        )
    if not minimum <= len(specs) <= MAX_MODELS:
        raise ConfigError(
            f"models: a library needs {minimum} to {MAX_MODELS} models, got {len(specs)}"
        )
    for spec in specs:
        try:
            _split(spec)
        except ConfigError as exc:
            raise ConfigError(f"models: {exc}") from None
    if len(set(specs)) != len(specs):
        raise ConfigError(f"models: each model once, got {list(specs)}")
    return tuple(specs)


def _keywords(factory) -> list[str] | None:
    """The keyword parameters a factory takes (None if it takes ``**kwargs`` or has no
    readable signature: then any key is passed on)."""
    try:
        params = inspect.signature(factory).parameters.values()
    except (TypeError, ValueError):
        return None
    if any(p.kind is p.VAR_KEYWORD for p in params):
        return None
    return [p.name for p in params if p.kind in (p.POSITIONAL_OR_KEYWORD, p.KEYWORD_ONLY)]


def make_model(spec: str, weights_dir: str | None = None, probe: bool = True):
    """Build, check and probe the model a spec names.

    Args:
        spec: a registered name or ``package.module:Factory[:key=value,...]``.
        weights_dir: folder of trained weights for the registered learned models (M2, M3).
        probe: run the protocol probe (``dynamics.probe.probe_rollout``).

    Raises:
        ConfigError: a bad spec or parameter, a factory that fails, a missing or bad
            declaration, or a rollout that breaks the protocol (one line, naming the spec).
        ArtifactError: a registered model's weights file is missing or corrupt.
    """
    entry_point, params = _split(spec)
    factory = load_entry_point(entry_point)
    if not callable(factory):
        raise ConfigError(f"model {spec!r}: {entry_point} is not a class or factory")
    accepted = _keywords(factory)
    kwargs = parse_params(f"model {spec!r}", params, accepted)
    if weights_dir is not None and accepted is not None and "weights_dir" in accepted:
        kwargs.setdefault("weights_dir", weights_dir)
    try:
        model = factory(**kwargs)
    except AdoGymError:
        raise
    except Exception as exc:  # noqa: BLE001 - user code: any failure is a bad plug-in
        raise ConfigError(
            f"model {spec!r}: building it raised {type(exc).__name__}: {_first_line(exc)}"
        ) from exc
    check_declarations(model, spec)
    if probe:
        from ado_gym.dynamics.probe import probe_rollout

        probe_rollout(model, spec)
    return model


def check_declarations(model, spec: str) -> None:
    """What a library model must declare (see ``KinodynamicModel``).

    Raises:
        ConfigError: ``name`` not a non-empty string, no ``config.dt`` > 0, no callable
            ``rollout``, ``latency_ms`` not a number >= 0 or ``reads_terrain`` not a bool.
    """
    name = getattr(model, "name", None)
    if not isinstance(name, str) or not name.strip() or "," in name:
        raise ConfigError(
            f"model {spec!r} needs a name attribute: a short non-empty string without "
            f"commas, e.g. 'M4' (got {name!r})"
        )
    if not callable(getattr(model, "rollout", None)):
        raise ConfigError(f"model {spec!r} ({name}) has no rollout(x0, controls, terrain) method")
    dt = getattr(getattr(model, "config", None), "dt", None)
    if isinstance(dt, bool) or not isinstance(dt, (int, float)) or not dt > 0:
        raise ConfigError(
            f"model {spec!r} ({name}) needs config.dt, its step in s (e.g. "
            f"config = ado_gym.config.DynamicsConfig()), got {dt!r}"
        )
    for key, what in (
        ("latency_ms", "its planning time at K = 2000, H = 30 on the robot"),
        ("replay_ms", "the cost of one counterfactual replay window"),
    ):
        value = getattr(model, key, None)
        if value is not None and (
            isinstance(value, bool)
            or not isinstance(value, (int, float))
            or not math.isfinite(value)
            or value < 0
        ):
            raise ConfigError(
                f"model {spec!r} ({name}): {key} must be a number of milliseconds >= 0 "
                f"({what}), got {value!r}"
            )
    if not isinstance(reads_terrain(model), bool):
        raise ConfigError(
            f"model {spec!r} ({name}): reads_terrain must be True or False, "
            f"got {model.reads_terrain!r}"
        )


def reads_terrain(model) -> bool:
    """Whether the model reads the terrain classes (the map's semantic layer); False
    unless it declares ``reads_terrain = True``."""
    return getattr(model, "reads_terrain", False)


def _first_line(exc: BaseException) -> str:
    text = str(exc).strip().splitlines()
    return text[0][:300] if text else "(no message)"


def on_device(model, device: str):
    """``model`` for rollouts on ``device``, a name ``config.check_device`` returned.

    On the CPU the model itself (the planner and the counterfactual replays share it).
    Elsewhere a copy moved by its own ``to(device)`` (an ``nn.Module``'s parameters and
    buffers), so the library's CPU models stay as they are; a model without ``to`` (M1, a
    plug-in without tensors of its own) is used as it is, and its rollout creates its
    tensors on its inputs' device.
    """
    if device == "cpu" or not callable(getattr(model, "to", None)):
        return model
    return copy.deepcopy(model).to(device)


def load_library(weights_dir: str | None = None, models=DEFAULT_MODELS, probe: bool = True) -> list:
    """The models of ``models`` (specs, in action order), built and checked.

    Args:
        weights_dir: folder of trained M2/M3 weights (default: the shipped ones).
        models: model specs (``make_model``); default M1, M2, M3.
        probe: run each model's protocol probe.

    Raises:
        ConfigError: a bad spec or model (``make_model``), or two models of one name.
        WeightsError: a weights file is missing, corrupt or of the wrong shape.
    """
    specs = check_model_specs(models, minimum=1)
    library = [make_model(spec, weights_dir, probe) for spec in specs]
    names = [m.name for m in library]
    if len(set(names)) != len(names):
        raise ConfigError(
            f"models {list(specs)} have the names {names}: each model of a library needs "
            "its own name (give a plug-in a name parameter or attribute)"
        )
    return library
