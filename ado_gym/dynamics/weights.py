"""Model weights on disk: ``.npz`` of float32 arrays plus a JSON header, never pickle.

Each file holds the ``state_dict`` tensors under their names and one extra
entry, ``__header__``, a JSON string with the architecture (so a loader can
rebuild the right shapes) and provenance. Files are written atomically.
"""

from __future__ import annotations

import io
import json
import os
import zipfile

import numpy as np
import torch

from ado_gym.io import atomic_write_bytes

#: Where shipped weights live.
WEIGHTS_DIR = os.path.join(os.path.dirname(__file__), "weights")
HOW_TO_REBUILD = (
    "rebuild it with `ado-gym collect --out data/dynamics.npz` then "
    "`ado-gym train-models --data data/dynamics.npz`"
)


class WeightsError(RuntimeError):
    """A weights file is missing, corrupt or does not fit the model."""


def save_weights(path: str, module: torch.nn.Module, header: dict) -> None:
    """Write ``module.state_dict()`` and ``header`` to ``path`` (atomic)."""
    arrays = {
        k: v.detach().cpu().numpy().astype(np.float32) for k, v in module.state_dict().items()
    }
    arrays["__header__"] = np.array(json.dumps(header, sort_keys=True))
    buf = io.BytesIO()
    np.savez_compressed(buf, **arrays)
    atomic_write_bytes(path, buf.getvalue())


def read_weights(path: str) -> tuple[dict[str, torch.Tensor], dict]:
    """Read a weights file -> (tensors, header).

    Raises:
        WeightsError: the file is missing or unreadable; the message names the
            file and the commands that rebuild it.
    """
    if not os.path.exists(path):
        raise WeightsError(f"weights file {path} is missing; {HOW_TO_REBUILD}")
    try:
        with np.load(path, allow_pickle=False) as data:
            header = json.loads(str(data["__header__"]))
            tensors = {
                k: torch.from_numpy(np.array(data[k])) for k in data.files if k != "__header__"
            }
    except (OSError, ValueError, KeyError, zipfile.BadZipFile, EOFError) as exc:
        raise WeightsError(f"weights file {path} is corrupt ({exc}); {HOW_TO_REBUILD}") from exc
    return tensors, header


def header_int(header: dict, key: str, path: str) -> int:
    """An integer architecture field of a weights header, or a ``WeightsError``."""
    try:
        return int(header[key])
    except (KeyError, TypeError, ValueError) as exc:
        raise WeightsError(
            f"weights file {path}: header lacks a valid {key!r}; {HOW_TO_REBUILD}"
        ) from exc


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
