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
import re
import stat
import zipfile
from typing import Any

import numpy as np

from ado_gym.errors import ArtifactError

#: Largest array a package file may hold, bytes (the largest shipped one is ~0.1 MB,
#: a full dataset ~50 MB); larger declared sizes are corrupt headers.
MAX_ARRAY_BYTES = 1 << 30
#: Largest JSON document read, bytes: the package's JSON files (log meta, sweep.json,
#: dataset metadata, policy descriptions) are a few kB to a few MB.
MAX_JSON_BYTES = 64 << 20
#: Deepest nesting of a JSON document: the package writes at most ~6 levels; deeper
#: documents are crafted and would exhaust the recursion of the parser or of its readers.
MAX_JSON_DEPTH = 32
_STRINGS = re.compile(r'"(?:[^"\\]|\\.)*"')
_BRACKETS = re.compile(r"[\[\]{}]")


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
    check_regular(path, what)
    return path


def check_regular(path: str, what: str) -> None:
    """Refuse a FIFO, socket or device where a file is expected, from its ``stat`` alone:
    opening a FIFO for reading blocks until a writer comes, and a device never ends."""
    try:
        mode = os.stat(path).st_mode
    except OSError as exc:
        raise ArtifactError(f"cannot read {what} {path}: {exc.strerror}") from exc
    if not stat.S_ISREG(mode):
        kind = "a FIFO" if stat.S_ISFIFO(mode) else "a device or socket"
        raise ArtifactError(f"{what} {path} is {kind}, not a regular file; give the path of a file")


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
        return parse_json(str(a))
    except ValueError as exc:
        raise corrupt(path, what, rebuild, f"{key}: {_reason(exc)}") from exc


def _depth_ok(text: str, limit: int) -> bool:
    """True if no bracket of ``text`` nests deeper than ``limit`` (counted outside strings,
    without recursion, so a crafted document never reaches the recursive parser)."""
    depth = 0
    for m in _BRACKETS.finditer(_STRINGS.sub("", text)):
        depth += 1 if m.group() in "[{" else -1
        if depth > limit:
            return False
    return True


def parse_json(text: str | bytes, max_bytes: int = MAX_JSON_BYTES) -> Any:
    """A JSON document of at most ``max_bytes`` and ``MAX_JSON_DEPTH`` levels.

    Raises:
        ValueError: too large, too deep or not JSON (callers name the file).
    """
    if isinstance(text, bytes):
        if len(text) > max_bytes:
            raise ValueError(f"{len(text)} bytes of JSON, more than the limit {max_bytes}")
        text = text.decode("utf-8")
    if len(text) > max_bytes:
        raise ValueError(f"{len(text)} characters of JSON, more than the limit {max_bytes}")
    if ("[" in text or "{" in text) and not _depth_ok(text, MAX_JSON_DEPTH):
        raise ValueError(f"JSON nested deeper than {MAX_JSON_DEPTH} levels")
    try:
        return json.loads(text)
    except RecursionError:  # only if MAX_JSON_DEPTH were raised past the parser's own
        raise ValueError("JSON nested too deep") from None


def read_json(
    path: str | os.PathLike, what: str, rebuild: str, max_bytes: int = MAX_JSON_BYTES
) -> Any:
    """A JSON file's content (at most ``max_bytes`` and ``MAX_JSON_DEPTH`` levels deep),
    read only if it is a regular file, or an ``ArtifactError``."""
    path = require_file(path, what, rebuild)
    try:
        size = os.path.getsize(path)
        if size > max_bytes:
            raise ValueError(f"{size} bytes, more than the limit {max_bytes}")
        with open(path, "rb") as fh:
            return parse_json(fh.read(max_bytes + 1), max_bytes)
    except Exception as exc:  # noqa: BLE001 - OSError, UnicodeDecodeError, JSONDecodeError
        raise corrupt(path, what, rebuild, _reason(exc)) from exc


def json_type(value: Any, name: str, kind: type | tuple, path: str, what: str, rebuild: str):
    """``value`` if it is of JSON type ``kind`` (``dict``, ``list``, ``str``), else an
    ``ArtifactError`` naming the key, the type found and the file."""
    kinds = kind if isinstance(kind, tuple) else (kind,)
    names = {
        dict: "an object",
        list: "a list",
        str: "a string",
        bool: "true or false",
        int: "an int",
        float: "a number",
        type(None): "null",
    }
    if not isinstance(value, kinds) or (bool not in kinds and isinstance(value, bool)):
        want = " or ".join(names.get(k, k.__name__) for k in kinds)
        raise ArtifactError(
            f"{what} {path}: {name} must be {want}, got {type(value).__name__} "
            f"{str(value)[:40]!r}; {rebuild}"
        )
    return value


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
