"""Model weights on disk: ``.npz`` of float32 arrays plus a JSON header, never pickle.

Each file holds the ``state_dict`` tensors under their names and one extra
entry, ``__header__``, a JSON string with the architecture (so a loader can
rebuild the right shapes) and provenance. Files are written atomically.
"""

from __future__ import annotations

import io
import json
import os

import numpy as np
import torch

from ado_gym.artifacts import check_array, json_field, read_npz
from ado_gym.errors import ArtifactError
from ado_gym.io import atomic_write_bytes

#: Where shipped weights live.
WEIGHTS_DIR = os.path.join(os.path.dirname(__file__), "weights")
HOW_TO_REBUILD = (
    "rebuild it with `ado-gym collect --out data/dynamics.npz` then "
    "`ado-gym train-models --data data/dynamics.npz`"
)


#: Largest architecture size a header may ask for (hidden units, embedding channels):
#: a corrupt ``hidden=1e9`` would otherwise make torch allocate terabytes.
MAX_WIDTH = 4096


#: A weights file is missing, corrupt or does not fit the model (the name is kept for
#: callers; it is the project's ``ArtifactError``).
WeightsError = ArtifactError


def weights_bytes(module: torch.nn.Module, header: dict) -> bytes:
    """The weights file of ``module.state_dict()`` and ``header`` (``.npz`` contents)."""
    arrays = {
        k: v.detach().cpu().numpy().astype(np.float32) for k, v in module.state_dict().items()
    }
    arrays["__header__"] = np.array(json.dumps(header, sort_keys=True))
    buf = io.BytesIO()
    np.savez_compressed(buf, **arrays)
    return buf.getvalue()


def save_weights(path: str, module: torch.nn.Module, header: dict) -> None:
    """Write ``module.state_dict()`` and ``header`` to ``path`` (atomic)."""
    atomic_write_bytes(path, weights_bytes(module, header))


def read_weights(path: str) -> tuple[dict[str, torch.Tensor], dict]:
    """Read a weights file -> (tensors, header).

    Raises:
        WeightsError: the file is missing, unreadable, or holds non-float or non-finite
            arrays; the message names the file and the commands that rebuild it.
    """
    what = "weights file"
    arrays = read_npz(path, what, HOW_TO_REBUILD, required=("__header__",))
    header = json_field(arrays, "__header__", path, what, HOW_TO_REBUILD)
    if not isinstance(header, dict):
        raise WeightsError(f"{what} {path}: __header__ must be a JSON object; {HOW_TO_REBUILD}")
    tensors = {
        k: torch.from_numpy(check_array(a, k, path, what, HOW_TO_REBUILD))
        for k, a in arrays.items()
        if k != "__header__"
    }
    return tensors, header


def header_int(header: dict, key: str, path: str) -> int:
    """An integer architecture field of a weights header in [1, ``MAX_WIDTH``], or a
    ``WeightsError`` (checked before the model is built, so nothing huge is allocated)."""
    value = header.get(key)
    if (
        isinstance(value, bool)
        or not isinstance(value, (int, float))
        or not (1 <= value <= MAX_WIDTH and float(value).is_integer())
    ):
        raise WeightsError(
            f"weights file {path}: header lacks a valid {key!r} (an integer in "
            f"1..{MAX_WIDTH}, got {value!r}); {HOW_TO_REBUILD}"
        )
    return int(value)


def load_into(module: torch.nn.Module, tensors: dict[str, torch.Tensor], path: str) -> None:
    """Copy tensors into ``module``, turning any name/shape mismatch into a ``WeightsError``."""
    expected = module.state_dict()
    missing = sorted(set(expected) - set(tensors))
    extra = sorted(set(tensors) - set(expected))
    wrong = sorted(
        k
        for k in set(expected) & set(tensors)
        if tuple(expected[k].shape) != tuple(tensors[k].shape)
    )
    if missing or extra or wrong:
        details = "; ".join(
            f"{label}: {', '.join(names[:4])}"
            for label, names in (
                ("missing", missing),
                ("unexpected", extra),
                ("wrong shape", wrong),
            )
            if names
        )
        raise WeightsError(
            f"weights file {path} does not fit {type(module).__name__} "
            f"({details}); {HOW_TO_REBUILD}"
        )
    module.load_state_dict(tensors)
