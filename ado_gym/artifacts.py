"""Reading the package's files so that every problem with one is a single ``ArtifactError``.

The loaders (weights, perception parameters, competence maps, latency profiles,
datasets, logs, selectors) read through these functions. A file can be missing,
a folder, truncated, bit-flipped, of another format or of absurd declared
sizes; each case becomes an ``ArtifactError`` whose message names the file,
says what is wrong and which command rebuilds it (``rebuild``), never a
``zlib.error``, ``BadZipFile`` or ``EOFError`` traceback.

``.npz`` files are read member by member with ``allow_pickle=False``: each
member's declared array size is checked against the member's size in the
archive before anything is allocated, and every member is read to its end so
that the archive's CRC-32 is verified (``np.load`` stops at the last byte of
the array and never checks it).
"""

from __future__ import annotations

import json
import math
import os
import zipfile
from typing import Any

import numpy as np

from ado_gym.errors import ArtifactError

#: Largest array a package file may hold, bytes (the largest shipped one is ~0.1 MB,
#: a full dataset ~50 MB); larger declared sizes are corrupt headers.
MAX_ARRAY_BYTES = 1 << 30


def require_file(path: str | os.PathLike, what: str, rebuild: str) -> str:
    """``path`` as a string if it is an existing regular file, else an ``ArtifactError``.

    Args:
        what: the kind of file, e.g. ``"weights file"``; starts the message.
        rebuild: what to do about it, e.g. ``"rebuild it with `ado-gym train-perception`"``.
    """
    path = os.fspath(path)
    if os.path.isdir(path):
        raise ArtifactError(f"{what} {path} is a folder, not a file; {rebuild}")
    if not os.path.exists(path):
        raise ArtifactError(f"{what} {path} is missing; {rebuild}")
    return path


def corrupt(path: str, what: str, rebuild: str, reason: str) -> ArtifactError:
    """The error for a file that exists but cannot be used."""
    return ArtifactError(f"{what} {path} is corrupt or not a valid file ({reason}); {rebuild}")


def _reason(exc: BaseException) -> str:
    text = str(exc).splitlines()[0] if str(exc) else ""
    return f"{type(exc).__name__}: {text[:200]}" if text else type(exc).__name__


def _read_member(zf: zipfile.ZipFile, info: zipfile.ZipInfo) -> np.ndarray:
    """One ``.npy`` member, its declared size checked before allocation, its CRC verified."""
    fmt = np.lib.format
    with zf.open(info) as fh:
        version = fmt.read_magic(fh)
        if version == (1, 0):
            shape, fortran, dtype = fmt.read_array_header_1_0(fh)
        elif version in ((2, 0), (3, 0)):
            shape, fortran, dtype = fmt.read_array_header_2_0(fh)
        else:
            raise ValueError(f"unsupported .npy version {version}")
        if dtype.hasobject:
            raise ValueError(f"{info.filename} holds Python objects (would need pickle)")
        nbytes = math.prod(shape) * dtype.itemsize
        if nbytes > min(MAX_ARRAY_BYTES, info.file_size):
            raise ValueError(
                f"{info.filename} declares {nbytes} bytes of data but holds at "
                f"most {info.file_size}"
            )
        data = fh.read(nbytes)
        if len(data) != nbytes:
            raise ValueError(f"{info.filename} is truncated")
        fh.read()  # to the end: zipfile checks the CRC-32 only there
    order = "F" if fortran else "C"
    return np.frombuffer(data, dtype=dtype).reshape(shape, order=order).copy(order=order)


def read_npz(
    path: str | os.PathLike, what: str, rebuild: str, required: tuple[str, ...] = ()
) -> dict[str, np.ndarray]:
    """Every array of an ``.npz`` file, read without pickle and fully verified.

    Args:
        what, rebuild: as in ``require_file``.
        required: names that must be present.

    Returns:
        ``{name: array}`` (writable copies).

    Raises:
        ArtifactError: the file is missing, a folder, not a zip archive, truncated,
            fails its CRC, holds object arrays or absurd sizes, or lacks a required name.
    """
    path = require_file(path, what, rebuild)
    arrays: dict[str, np.ndarray] = {}
    try:
        with zipfile.ZipFile(path) as zf:
            for info in zf.infolist():
                name = info.filename[:-4] if info.filename.endswith(".npy") else info.filename
                arrays[name] = _read_member(zf, info)
    except ArtifactError:
        raise
    except Exception as exc:  # noqa: BLE001 - parsing a corrupt archive raises anything
        raise corrupt(path, what, rebuild, _reason(exc)) from exc
    missing = [k for k in required if k not in arrays]
    if missing:
        raise ArtifactError(f"{what} {path} lacks {', '.join(missing)}; {rebuild}")
    return arrays


def json_field(arrays: dict[str, np.ndarray], key: str, path: str, what: str, rebuild: str) -> Any:
    """The JSON document stored as the 0-d string array ``arrays[key]``."""
    a = arrays.get(key)
    if a is None or a.dtype.kind != "U" or a.ndim != 0:
        raise ArtifactError(f"{what} {path}: {key!r} must be a JSON string; {rebuild}")
    try:
        return json.loads(str(a))
    except ValueError as exc:
        raise corrupt(path, what, rebuild, f"{key}: {_reason(exc)}") from exc


def read_json(path: str | os.PathLike, what: str, rebuild: str) -> Any:
    """A JSON file's content (at most ``MAX_ARRAY_BYTES``), or an ``ArtifactError``."""
    path = require_file(path, what, rebuild)
    try:
        if os.path.getsize(path) > MAX_ARRAY_BYTES:
            raise ValueError(f"{os.path.getsize(path)} bytes is too large")
        with open(path, encoding="utf-8") as fh:
            return json.load(fh)
    except Exception as exc:  # noqa: BLE001 - OSError, UnicodeDecodeError, JSONDecodeError
        raise corrupt(path, what, rebuild, _reason(exc)) from exc


def check_array(
    a: Any,
    name: str,
    path: str,
    what: str,
    rebuild: str,
    shape: tuple[int | None, ...] | None = None,
    kind: str = "f",
    finite: bool = True,
    low: float | None = None,
) -> np.ndarray:
    """``a`` as an array of the expected shape and kind, else an ``ArtifactError``.

    Args:
        shape: expected shape, ``None`` entries free; ``None``: any.
        kind: allowed ``dtype.kind`` letters (``"f"`` floats, ``"iu"`` integers, ``"fiu"``).
        finite: refuse NaN and infinities (floats only).
        low: refuse values below this.
    """
    problem = None
    if not isinstance(a, np.ndarray):
        problem = f"is not an array ({type(a).__name__})"
    elif a.dtype.kind not in kind:
        problem = f"has dtype {a.dtype}, expected kind {kind!r}"
    elif shape is not None and (
        a.ndim != len(shape)
        or any(s is not None and s != n for s, n in zip(shape, a.shape, strict=True))
    ):
        want = tuple("*" if s is None else s for s in shape)
        problem = f"has shape {a.shape}, expected {want}"
    elif finite and a.dtype.kind == "f" and not np.isfinite(a).all():
        problem = "has NaN or infinite values"
    elif low is not None and a.size and float(np.min(a)) < low:
        problem = f"has values below {low:g}"
    if problem:
        raise ArtifactError(f"{what} {path}: {name} {problem}; {rebuild}")
    return a


def check_number(
    value: Any,
    name: str,
    path: str,
    what: str,
    rebuild: str,
    low: float = -math.inf,
    high: float = math.inf,
    integer: bool = False,
) -> float:
    """A finite JSON number in ``[low, high]`` (an integer when asked), else an error."""
    ok = isinstance(value, (int, float)) and not isinstance(value, bool)
    ok = ok and math.isfinite(value) and low <= value <= high
    ok = ok and (not integer or float(value).is_integer())
    if not ok:
        kind = "an integer" if integer else "a finite number"
        raise ArtifactError(
            f"{what} {path}: {name} must be {kind} in [{low:g}, {high:g}], got {value!r}; {rebuild}"
        )
    return int(value) if integer else float(value)
