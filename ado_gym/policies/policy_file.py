"""Selector policy files: stable-baselines3 policies read without unpickling anything.

SB3's own ``.zip`` (``PPO.load``) unpickles parts of the file (its ``data`` entry holds
cloudpickled spaces, schedules and classes), so loading a file someone else made runs
whatever code they put in it. This module reads only two entries of the zip:

- ``ado_gym_policy.json``: a plain JSON description (``describe``): format and
  version, algorithm, SB3 policy class name, observation space (per key: shape,
  dtype, bounds), number of actions (``n``; ``nvec`` for the joint action's
  ``MultiDiscrete``), policy keyword arguments (JSON values only);
- ``policy.pth``: the policy's ``state_dict``, read with ``torch.load(weights_only=True)``
  (tensors and plain containers only, no code).

From them it rebuilds the policy object itself (``load_policy``). Files written by
``ado-gym train-selector`` are SB3 zips with the description added (``add_description``),
so SB3 can still resume training from them; ``export`` writes the slim file (description
plus weights) shipped as ``ado_gym/policies/trained/ppo_replay.zip``. A zip without the
description can be loaded only through SB3 with an explicit trust flag (see
``policies.sb3``).

Convert an SB3 file you made yourself (this unpickles it, so only for your own files)::

    python -m ado_gym.policies.policy_file SRC.zip DEST.zip --algo ppo --trust
"""

from __future__ import annotations

import io
import json
import math
import os
import zipfile

import numpy as np

from ado_gym.artifacts import parse_json, require_file
from ado_gym.errors import ArtifactError
from ado_gym.io import atomic_write_bytes

FORMAT = "ado-gym-sb3-policy"
FORMAT_VERSION = 1
DESCRIPTION = "ado_gym_policy.json"
WEIGHTS = "policy.pth"
#: The SB3 policy classes the project trains (``MultiInputPolicy`` of each algorithm).
POLICY_CLASSES = {"ppo": "MultiInputActorCriticPolicy", "dqn": "MultiInputPolicy"}
#: Activation functions a description may name (``policy_kwargs["activation_fn"]``).
ACTIVATIONS = ("ReLU", "Tanh", "ELU", "LeakyReLU", "SiLU", "GELU")
#: Largest ``policy.pth`` accepted, bytes (the shipped one is ~70 kB).
MAX_WEIGHTS_BYTES = 64 << 20
#: Largest observation accepted, elements (the camera image is 20,736).
MAX_OBS_ELEMENTS = 1 << 20
#: Largest ``ado_gym_policy.json`` accepted, bytes (the shipped one is ~1 kB); checked from
#: the zip's directory before the entry is read.
MAX_DESCRIPTION_BYTES = 1 << 20
#: Hidden layers per network of ``net_arch`` and units per layer accepted (SB3's default is
#: two layers of 64): checked before the policy is built, which allocates its weights.
MAX_LAYERS = 16
MAX_LAYER_WIDTH = 4096
#: Most parameters a described network may declare: as many float32 as ``MAX_WEIGHTS_BYTES``
#: holds, since weights for more could not be in the file anyway.
MAX_PARAMETERS = MAX_WEIGHTS_BYTES // 4
#: The ``policy_kwargs`` a description may hold (the ones ``ado-gym train-selector`` can set).
POLICY_KWARGS = ("net_arch", "activation_fn", "ortho_init", "share_features_extractor")
#: Features of an image observation after SB3's ``NatureCNN`` (its ``features_dim``).
_CNN_FEATURES = 512


def rebuild_hint(algo: str) -> str:
    return f"retrain it with `ado-gym train-selector --algo {algo}`"


def _policy_class(algo: str, name: str):
    if algo == "ppo":
        from stable_baselines3.common.policies import MultiInputActorCriticPolicy as cls
    else:
        from stable_baselines3.dqn.policies import MultiInputPolicy as cls
    if name != POLICY_CLASSES[algo]:
        raise ValueError(f"policy class {name!r} (this loader builds {POLICY_CLASSES[algo]})")
    return cls


# -- writing ----------------------------------------------------------------------------------


def _bound(a) -> float | list:
    a = np.asarray(a, dtype=np.float64)
    if a.size and (a == a.flat[0]).all():
        return float(a.flat[0])
    return a.tolist()


def describe(algo: str, model) -> dict:
    """The JSON description of a live SB3 model's policy.

    ``policy_kwargs`` are the model's own (what SB3 passes to the policy class); an
    activation function is stored by name, anything else that is not plain JSON data
    cannot be described (ValueError).
    """
    from gymnasium import spaces

    policy = model.policy
    obs = policy.observation_space
    act = policy.action_space
    if not isinstance(obs, spaces.Dict) or not isinstance(
        act, (spaces.Discrete, spaces.MultiDiscrete)
    ):
        raise ValueError("only Dict observations and Discrete or MultiDiscrete actions")
    _policy_class(algo, type(policy).__name__)  # raises unless it is a class load_policy builds
    plain = {}
    for key, value in (model.policy_kwargs or {}).items():
        if key == "activation_fn" and getattr(value, "__name__", None) in ACTIVATIONS:
            plain[key] = value.__name__
            continue
        try:
            json.dumps(value)
        except TypeError as exc:
            raise ValueError(f"policy_kwargs {key}={value!r} is not plain data") from exc
        plain[key] = value
    return {
        "format": FORMAT,
        "version": FORMAT_VERSION,
        "algo": algo,
        "policy_class": type(policy).__name__,
        "observation_space": {
            k: {
                "shape": list(s.shape),
                "dtype": str(s.dtype),
                "low": _bound(s.low),
                "high": _bound(s.high),
            }
            for k, s in obs.spaces.items()
        },
        "action_space": (
            {"n": int(act.n)}
            if isinstance(act, spaces.Discrete)
            else {"nvec": [int(v) for v in act.nvec]}
        ),
        "policy_kwargs": plain,
    }


def _weights_bytes(policy) -> bytes:
    import torch

    buf = io.BytesIO()
    torch.save(policy.state_dict(), buf)
    return buf.getvalue()


def export(algo: str, model, dest: str | os.PathLike) -> None:
    """Write the slim policy file (description + weights) of a live SB3 model, atomically."""
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w", zipfile.ZIP_DEFLATED) as zf:
        zf.writestr(_entry(DESCRIPTION), json.dumps(describe(algo, model), indent=1) + "\n")
        zf.writestr(_entry(WEIGHTS), _weights_bytes(model.policy))
    atomic_write_bytes(dest, buf.getvalue())


def slim_copy(src: str | os.PathLike, algo: str, dest: str | os.PathLike) -> None:
    """Write the slim file (description + weights, the same bytes every time) of a
    described policy file ``src``, atomically: an SB3 zip of ``ado-gym train-selector``
    or a checkpoint keeps SB3's pickled entries, which the slim file leaves out. ``src``
    is checked with ``load_policy`` first, which unpickles nothing.

    Raises:
        ArtifactError: ``src`` is not a described ``algo`` policy file (``load_policy``).
    """
    load_policy(src, algo)
    with zipfile.ZipFile(src) as zf:
        desc, raw = zf.read(DESCRIPTION), zf.read(WEIGHTS)
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w", zipfile.ZIP_DEFLATED) as zf:
        zf.writestr(_entry(DESCRIPTION), desc)
        zf.writestr(_entry(WEIGHTS), raw)
    atomic_write_bytes(dest, buf.getvalue())


def _entry(name: str) -> zipfile.ZipInfo:
    info = zipfile.ZipInfo(name, date_time=(1980, 1, 1, 0, 0, 0))  # same bytes every time
    info.compress_type = zipfile.ZIP_DEFLATED
    return info


def add_description(path: str | os.PathLike, algo: str, model) -> None:
    """Add the description to an SB3 zip written by ``model.save`` (atomic rewrite)."""
    path = os.fspath(path)
    buf = io.BytesIO()
    with zipfile.ZipFile(path) as src, zipfile.ZipFile(buf, "w", zipfile.ZIP_DEFLATED) as dst:
        for info in src.infolist():
            if info.filename != DESCRIPTION:
                dst.writestr(info, src.read(info))
        dst.writestr(_entry(DESCRIPTION), json.dumps(describe(algo, model), indent=1) + "\n")
    atomic_write_bytes(path, buf.getvalue())


# -- reading ----------------------------------------------------------------------------------


def has_description(path: str) -> bool:
    """Whether ``path`` is a zip with a policy description (False for anything else)."""
    try:
        with zipfile.ZipFile(path) as zf:
            return DESCRIPTION in zf.namelist()
    except Exception:  # noqa: BLE001 - not a readable zip: load_policy reports it
        return False


def _space(desc: dict):
    from gymnasium import spaces

    obs = desc.get("observation_space")
    if not isinstance(obs, dict) or not obs:
        raise ValueError("observation_space must be a non-empty object")
    boxes = {}
    total = 0
    for key, box in obs.items():
        if not isinstance(box, dict):
            raise ValueError(f"observation_space.{key} must be an object")
        shape = box.get("shape")
        if not (
            isinstance(shape, list)
            and shape
            and all(isinstance(n, int) and not isinstance(n, bool) and 1 <= n for n in shape)
        ):
            raise ValueError(f"observation_space.{key}.shape must be a list of ints >= 1")
        total += math.prod(shape)
        if total > MAX_OBS_ELEMENTS:
            raise ValueError(f"observations of more than {MAX_OBS_ELEMENTS} elements")
        if box.get("dtype") not in ("float32", "float64", "uint8"):
            raise ValueError(f"observation_space.{key}.dtype must be float32, float64 or uint8")
        try:
            bounds = [
                np.broadcast_to(np.asarray(box.get(b), dtype=np.float64), shape)
                for b in ("low", "high")
            ]
        except (TypeError, ValueError) as exc:
            raise ValueError(f"observation_space.{key} bounds do not fit its shape") from exc
        if not all(np.isfinite(b).all() for b in bounds) or (bounds[0] > bounds[1]).any():
            raise ValueError(f"observation_space.{key} needs finite bounds low <= high")
        dtype = np.dtype(box["dtype"])
        boxes[key] = spaces.Box(
            bounds[0].astype(dtype), bounds[1].astype(dtype), tuple(shape), dtype
        )
    act = desc.get("action_space")
    act = act if isinstance(act, dict) else {}

    def count(v) -> bool:
        return isinstance(v, int) and not isinstance(v, bool) and 1 <= v <= 64

    if "nvec" in act:  # the joint action: MultiDiscrete([models, budgets])
        nvec = act["nvec"]
        if not (isinstance(nvec, list) and 1 <= len(nvec) <= 4 and all(map(count, nvec))):
            raise ValueError("action_space.nvec must be a list of 1 to 4 ints in 1..64")
        return spaces.Dict(boxes), spaces.MultiDiscrete(nvec)
    if not count(act.get("n")):
        raise ValueError("action_space.n must be an int in 1..64")
    return spaces.Dict(boxes), spaces.Discrete(act["n"])


def _layers(value, name: str) -> list[int]:
    """``value`` if it is a list of at most ``MAX_LAYERS`` widths in 1..``MAX_LAYER_WIDTH``."""
    ok = isinstance(value, list) and len(value) <= MAX_LAYERS
    ok = ok and all(
        isinstance(n, int) and not isinstance(n, bool) and 1 <= n <= MAX_LAYER_WIDTH for n in value
    )
    if not ok:
        raise ValueError(
            f"{name} must be a list of at most {MAX_LAYERS} layer widths in 1..{MAX_LAYER_WIDTH}"
        )
    return value


def declared_parameters(net_arch, obs_space, n_actions: int) -> int:
    """An upper estimate of the parameters of the MLPs ``net_arch`` declares on top of the
    features of ``obs_space`` (flattened boxes; ``_CNN_FEATURES`` per image), counted
    before anything is built. ``net_arch`` is a list (shared by the networks) or
    ``{"pi": [...], "vf": [...]}``; both heads are counted, each ``n_actions`` wide."""
    from stable_baselines3.common.preprocessing import is_image_space

    features = sum(
        _CNN_FEATURES if is_image_space(box) else math.prod(box.shape)
        for box in obs_space.spaces.values()
    )
    if isinstance(net_arch, dict):
        chains = [_layers(net_arch.get(k, []), f"net_arch.{k}") for k in ("pi", "vf")]
    else:
        chains = [_layers(net_arch, "net_arch")] * 2
    total = 0
    for chain in chains:
        widths = [features, *chain, n_actions]
        total += sum((a + 1) * b for a, b in zip(widths, widths[1:], strict=False))
    return total


def _kwargs(desc: dict, obs_space, act_space) -> dict:
    """The policy keyword arguments of ``desc``, with the network size checked (a crafted
    ``net_arch`` of 40000 x 40000 would allocate 6 GB while the policy is built)."""
    from gymnasium import spaces
    from torch import nn

    kwargs = desc.get("policy_kwargs", {})
    if not isinstance(kwargs, dict):
        raise ValueError("policy_kwargs must be an object")
    kwargs = dict(kwargs)
    unknown = sorted(set(kwargs) - set(POLICY_KWARGS))
    if unknown:
        raise ValueError(f"policy_kwargs {unknown} (this loader builds {', '.join(POLICY_KWARGS)})")
    if "net_arch" in kwargs:
        if isinstance(kwargs["net_arch"], dict) and set(kwargs["net_arch"]) - {"pi", "vf"}:
            raise ValueError("net_arch as an object may hold only pi and vf")
        n = act_space.n if isinstance(act_space, spaces.Discrete) else int(sum(act_space.nvec))
        declared = declared_parameters(kwargs["net_arch"], obs_space, int(n))
        if declared > MAX_PARAMETERS:
            raise ValueError(
                f"net_arch declares about {declared:.3g} parameters, more than the "
                f"{MAX_PARAMETERS:.3g} a {MAX_WEIGHTS_BYTES >> 20} MB weights entry can hold"
            )
    for key in ("ortho_init", "share_features_extractor"):
        if key in kwargs and not isinstance(kwargs[key], bool):
            raise ValueError(f"{key} must be true or false")
    if "activation_fn" in kwargs:
        if kwargs["activation_fn"] not in ACTIVATIONS:
            raise ValueError(f"activation_fn must be one of {', '.join(ACTIVATIONS)}")
        kwargs["activation_fn"] = getattr(nn, kwargs["activation_fn"])
    return kwargs


def load_policy(path: str | os.PathLike, algo: str):
    """The SB3 policy of a described policy file, rebuilt without unpickling.

    Returns:
        ``(policy, description)``: the policy in eval mode on the CPU, and the JSON
        description it was built from.

    Raises:
        ArtifactError: the file is missing, not a zip, corrupt, has no description
            (``has_description``), is of another algorithm, describes something this
            loader does not build, or holds weights that do not fit.
    """
    import pickle

    import torch

    fix = rebuild_hint(algo)
    what = f"{algo} selector file"
    path = require_file(path, what, fix)
    try:
        with zipfile.ZipFile(path) as zf:
            names = zf.namelist()
            if DESCRIPTION not in names or WEIGHTS not in names:
                raise ArtifactError(f"{what} {path} has no {DESCRIPTION} and {WEIGHTS}; {fix}")
            # sizes from the zip's directory, before any entry is read into memory
            for entry, limit in (
                (WEIGHTS, MAX_WEIGHTS_BYTES),
                (DESCRIPTION, MAX_DESCRIPTION_BYTES),
            ):
                if zf.getinfo(entry).file_size > limit:
                    raise ValueError(f"{entry} is larger than {limit} bytes")
            desc = parse_json(zf.read(DESCRIPTION).decode("utf-8"), MAX_DESCRIPTION_BYTES)
            raw = zf.read(WEIGHTS)  # read() checks the CRC
    except ArtifactError:
        raise
    except Exception as exc:  # noqa: BLE001 - any parse failure of the archive means corrupt
        raise ArtifactError(
            f"{what} {path} is corrupt ({type(exc).__name__}: {exc}); {fix}"
        ) from exc
    if (
        not isinstance(desc, dict)
        or desc.get("format") != FORMAT
        or desc.get("version") != FORMAT_VERSION
    ):
        raise ArtifactError(
            f"{what} {path}: {DESCRIPTION} is not a {FORMAT} version "
            f"{FORMAT_VERSION} description; {fix}"
        )
    if desc.get("algo") != algo:
        raise ArtifactError(
            f"{path} holds a {desc.get('algo')!r} policy, not {algo!r}; load it "
            f"as {desc.get('algo')}:{path}"
        )
    try:
        cls = _policy_class(algo, desc.get("policy_class"))
        obs_space, act_space = _space(desc)
        kwargs = _kwargs(desc, obs_space, act_space)
    except ValueError as exc:
        raise ArtifactError(f"{what} {path}: {DESCRIPTION} is invalid ({exc}); {fix}") from exc
    try:
        state = torch.load(io.BytesIO(raw), map_location="cpu", weights_only=True)
    except (
        pickle.UnpicklingError,
        RuntimeError,
        EOFError,
        ValueError,
        TypeError,
        KeyError,
        AttributeError,
        ImportError,
        OSError,
        IndexError,
    ) as exc:
        raise ArtifactError(
            f"{what} {path}: {WEIGHTS} is not a plain state dict (refused "
            f"without unpickling: {type(exc).__name__}); {fix}"
        ) from exc
    if not (
        isinstance(state, dict)
        and all(isinstance(k, str) and isinstance(v, torch.Tensor) for k, v in state.items())
    ):
        raise ArtifactError(f"{what} {path}: {WEIGHTS} is not a dict of tensors; {fix}")
    bad = [k for k, v in state.items() if v.is_floating_point() and not torch.isfinite(v).all()]
    if bad:
        raise ArtifactError(
            f"{what} {path}: {WEIGHTS} has non-finite values in {', '.join(bad[:3])}; {fix}"
        )
    try:
        policy = cls(obs_space, act_space, lambda _: 0.0, **kwargs)
        policy.load_state_dict(state, strict=True)
    except (TypeError, ValueError, RuntimeError, KeyError) as exc:
        raise ArtifactError(
            f"{what} {path}: the weights do not fit the described policy "
            f"({str(exc).splitlines()[0][:300]}); {fix}"
        ) from exc
    policy.set_training_mode(False)
    return policy, desc


def main(argv=None) -> int:
    """``python -m ado_gym.policies.policy_file SRC DEST --algo ppo --trust``."""
    import argparse
    import sys

    p = argparse.ArgumentParser(
        prog="python -m ado_gym.policies.policy_file",
        description="Write the slim, pickle-free policy file of an SB3 .zip you made.",
    )
    p.add_argument("src", help="SB3 .zip (from ado-gym train-selector or SB3's model.save)")
    p.add_argument("dest", help="policy file to write (load it as ALGO:DEST)")
    p.add_argument("--algo", default="ppo", choices=sorted(POLICY_CLASSES))
    p.add_argument(
        "--trust",
        action="store_true",
        help="required: reading SRC through SB3 unpickles it, which runs any code "
        "it holds; pass it only for files you made",
    )
    args = p.parse_args(argv)
    if not args.trust:
        print("error: converting unpickles SRC; pass --trust if you made it", file=sys.stderr)
        return 2
    from stable_baselines3 import DQN, PPO

    path = require_file(args.src, f"{args.algo} selector file", rebuild_hint(args.algo))
    model = (PPO if args.algo == "ppo" else DQN).load(path, device="cpu")
    export(args.algo, model, args.dest)
    print(f"wrote {args.dest} ({os.path.getsize(args.dest)} bytes)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
