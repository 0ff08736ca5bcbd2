"""Seeded malformed files: the inputs of the fuzz run (``benchmarks/fuzz.py``).

Every generator takes a valid file's content (a parsed JSON document, the arrays of an
``.npz``, the bytes of a zip, a Minari HDF5 file, a CSV text), a count ``n`` and a
``seed``, and returns ``n`` ``Sample``s: the same seed gives the same bytes. Each sample
damages its base in one way (its ``how`` says which), so a reader that fails on it can be
traced to one change:

- JSON: a node (any level, the root included) of the wrong type, a missing key, nesting
  far deeper than ``artifacts.MAX_JSON_DEPTH``, numbers beyond float64 or non-finite
  (``NaN``, ``Infinity``), a truncated text, bytes that are not UTF-8, a huge string;
- npz: a missing or extra member, a wrong dtype or shape, non-finite values, an object
  array holding a pickle that creates a marker file when unpickled, a truncated archive,
  a member whose header declares far more data than it holds, a zip bomb;
- zip (SB3 selector files): the description JSON damaged as above, a pickle planted in
  an entry, a declared network far beyond the limits, an entry dropped or replaced by
  junk, a truncated archive;
- HDF5 (Minari datasets): truncated, a dataset of the wrong shape or dtype, a dataset
  removed, bytes flipped;
- CSV (SB3 monitor files): truncated, fields missing, non-numbers, non-finite numbers,
  negative lengths, a header only, non-UTF-8 bytes.
"""

from __future__ import annotations

import copy
import dataclasses
import io
import json
import os
import pickle
import zipfile

import numpy as np

#: Values put where a node was: every JSON type, and numbers at the edges of float64.
WRONG_VALUES = (None, True, False, 0, -1, 1.5, 1e308, -1e308, "", "x", [], [1, 2], {}, {"a": 1})
#: Number literals no finite float64 holds (json.loads reads them as inf, nan or a huge int).
HUGE_NUMBERS = ("1e999", "-1e999", "NaN", "Infinity", "-Infinity", "9" * 400)
#: Nesting depths of the deep-JSON samples: past MAX_JSON_DEPTH and past Python's recursion.
DEPTHS = (64, 5_000, 100_000)
#: Length of the huge-string samples (characters); below MAX_JSON_BYTES, so it is parsed.
HUGE_STRING = 1 << 20
#: Uncompressed size of the zip-bomb member (bytes of zeros; it deflates ~1000 fold).
BOMB_BYTES = 32 << 20
#: Elements an npy header claims in the lying-header samples (8 TB of float64).
LYING_ELEMENTS = 10**12
_SENTINEL = "\x00ado-gym-fuzz\x00"


@dataclasses.dataclass(frozen=True)
class Sample:
    """One malformed file.

    Attributes:
        kind: ``json``, ``npz``, ``zip``, ``hdf5`` or ``csv``.
        how: the one change made to the valid base, e.g. ``"$.metrics: -> []"``.
        data: the file's bytes.
        payload: the file holds a pickle that creates the marker file if it is unpickled.
    """

    kind: str
    how: str
    data: bytes
    payload: bool = False


class Payload:
    """Unpickling this creates ``path`` (what a malicious file would do, made harmless)."""

    def __init__(self, path: str) -> None:
        self.path = path

    def __reduce__(self):
        return (open, (self.path, "w"))


def payload_bytes(marker: str) -> bytes:
    """A pickle that creates ``marker`` when loaded."""
    return pickle.dumps(Payload(marker))


# -- JSON --------------------------------------------------------------------------------------


def _paths(node, prefix=()) -> list[tuple]:
    """Every node's path (tuple of keys and indices), the root's ``()`` first."""
    out = [prefix]
    if isinstance(node, dict):
        for k, v in node.items():
            out += _paths(v, (*prefix, k))
    elif isinstance(node, list):
        for i, v in enumerate(node):
            out += _paths(v, (*prefix, i))
    return out


def _replace(doc, path: tuple, value):
    """A copy of ``doc`` with the node at ``path`` replaced by ``value``."""
    if not path:
        return value
    doc = copy.deepcopy(doc)
    node = doc
    for key in path[:-1]:
        node = node[key]
    node[path[-1]] = value
    return doc


def _label(path: tuple) -> str:
    return "$" + "".join(f"[{p}]" if isinstance(p, int) else f".{p}" for p in path)


def _with_raw(doc, path: tuple, raw: str) -> str:
    """``doc`` as JSON text with the node at ``path`` replaced by the literal text ``raw``."""
    return json.dumps(_replace(doc, path, _SENTINEL)).replace(json.dumps(_SENTINEL), raw, 1)


def json_samples(doc, n: int, seed: int) -> list[Sample]:
    """``n`` malformed JSON texts made from the valid document ``doc``."""
    rng = np.random.default_rng(seed)
    paths = _paths(doc)
    text = json.dumps(doc)
    ops = ("type", "type", "missing", "deep", "number", "truncate", "utf8", "string")
    out = []
    for _ in range(n):
        op = ops[rng.integers(len(ops))]
        path = paths[rng.integers(len(paths))]
        if op == "type":
            value = WRONG_VALUES[rng.integers(len(WRONG_VALUES))]
            out.append(
                Sample("json", f"{_label(path)} -> {value!r}", _with_raw_value(doc, path, value))
            )
        elif op == "missing":
            keyed = [p for p in paths if p and isinstance(p[-1], str)] or [()]
            path = keyed[rng.integers(len(keyed))]
            if path:
                parent = _get(doc, path[:-1])
                smaller = {k: v for k, v in parent.items() if k != path[-1]}
                data = json.dumps(_replace(doc, path[:-1], smaller)).encode()
            else:
                data = b"{}"
            out.append(Sample("json", f"{_label(path)} removed", data))
        elif op == "deep":
            depth = DEPTHS[rng.integers(len(DEPTHS))]
            opener = "[" if rng.random() < 0.5 else '{"a":'
            closer = "]" if opener == "[" else "}"
            raw = opener * depth + "0" + closer * depth
            out.append(
                Sample(
                    "json",
                    f"{_label(path)} nested {depth} deep",
                    _with_raw(doc, path, raw).encode(),
                )
            )
        elif op == "number":
            raw = HUGE_NUMBERS[rng.integers(len(HUGE_NUMBERS))]
            label = raw if len(raw) < 12 else f"a {len(raw)}-digit integer"
            out.append(
                Sample("json", f"{_label(path)} -> {label}", _with_raw(doc, path, raw).encode())
            )
        elif op == "truncate":
            cut = int(rng.integers(0, max(len(text), 1)))
            out.append(
                Sample("json", f"truncated to {cut} of {len(text)} bytes", text[:cut].encode())
            )
        elif op == "utf8":
            raw = text.encode()
            at = int(rng.integers(0, len(raw) + 1))
            out.append(
                Sample("json", f"bytes ff fe at byte {at}", raw[:at] + b"\xff\xfe" + raw[at:])
            )
        else:
            big = "A" * HUGE_STRING
            out.append(
                Sample(
                    "json",
                    f"{_label(path)} -> a {HUGE_STRING}-character string",
                    _with_raw_value(doc, path, big),
                )
            )
    return out


def _get(doc, path: tuple):
    for key in path:
        doc = doc[key]
    return doc


def _with_raw_value(doc, path: tuple, value) -> bytes:
    return json.dumps(_replace(doc, path, value)).encode()


# -- npz ---------------------------------------------------------------------------------------


def npz_bytes(arrays: dict, allow_pickle: bool = False) -> bytes:
    """``arrays`` as an ``.npz`` archive (deflated, as the package writes them)."""
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w", zipfile.ZIP_DEFLATED) as zf:
        for key, value in arrays.items():
            member = io.BytesIO()
            np.lib.format.write_array(member, np.asanyarray(value), allow_pickle=allow_pickle)
            zf.writestr(_entry(f"{key}.npy"), member.getvalue())
    return buf.getvalue()


def _entry(name: str) -> zipfile.ZipInfo:
    info = zipfile.ZipInfo(name, date_time=(1980, 1, 1, 0, 0, 0))  # same bytes every time
    info.compress_type = zipfile.ZIP_DEFLATED
    return info


def _lying_member(declared: int) -> bytes:
    """An npy member whose header declares ``declared`` float64 elements and holds 8 bytes."""
    header = io.BytesIO()
    np.lib.format.write_array_header_1_0(
        header, {"descr": "<f8", "fortran_order": False, "shape": (declared,)}
    )
    return header.getvalue() + b"\x00" * 8


def _zip_with_member(arrays: dict, name: str, chunks) -> bytes:
    """``arrays`` as an npz plus a member ``name`` written from the byte ``chunks``."""
    buf = io.BytesIO(npz_bytes(arrays))
    with zipfile.ZipFile(buf, "a") as zf, zf.open(_entry(name), "w", force_zip64=True) as fh:
        for chunk in chunks:
            fh.write(chunk)
    return buf.getvalue()


def _bomb_chunks():
    """An npy member of ``BOMB_BYTES`` zeros, in 1 MB chunks (it deflates ~1000 fold)."""
    header = io.BytesIO()
    np.lib.format.write_array_header_1_0(
        header, {"descr": "|u1", "fortran_order": False, "shape": (BOMB_BYTES,)}
    )
    yield header.getvalue()
    chunk = bytes(1 << 20)
    for _ in range(BOMB_BYTES >> 20):
        yield chunk


def npz_samples(arrays: dict, n: int, seed: int, marker: str) -> list[Sample]:
    """``n`` malformed ``.npz`` files made from the valid ``arrays``; pickles create
    ``marker`` if loaded."""
    rng = np.random.default_rng(seed)
    keys = sorted(arrays)
    raw = npz_bytes(arrays)
    ops = ("missing", "dtype", "shape", "shape", "nonfinite", "pickle", "extra", "truncate")
    ops += ("lying", "bomb")
    out = []
    for _ in range(n):
        op = ops[rng.integers(len(ops))]
        key = keys[rng.integers(len(keys))]
        changed = dict(arrays)
        value = np.asarray(arrays[key])
        if op == "missing":
            del changed[key]
            out.append(Sample("npz", f"member {key} removed", npz_bytes(changed)))
        elif op == "dtype":
            dtype = ("bool", "int8", "uint64", "float16", "complex64", "<U3", "<M8[s]")
            dt = dtype[rng.integers(len(dtype))]
            try:
                changed[key] = value.astype(dt)
            except (TypeError, ValueError):  # a text array that is not a number
                changed[key] = np.zeros(value.shape, dt)
            out.append(Sample("npz", f"member {key} as {dt}", npz_bytes(changed)))
        elif op == "shape":
            shapes = ((), (0,), (1,), (3, 0), (2, 2, 2), (value.size + 1,))
            shape = shapes[rng.integers(len(shapes))]
            flat = np.resize(value.ravel() if value.size else np.zeros(1, value.dtype), shape)
            changed[key] = flat
            out.append(Sample("npz", f"member {key} of shape {shape}", npz_bytes(changed)))
        elif op == "nonfinite":
            floats = [k for k in keys if np.asarray(arrays[k]).dtype.kind == "f"] or [key]
            key = floats[rng.integers(len(floats))]
            bad = np.array(arrays[key], dtype=np.float64, copy=True)
            what = (np.nan, np.inf, -np.inf)[rng.integers(3)]
            bad.reshape(-1)[: max(1, bad.size // 3)] = what
            changed[key] = bad
            out.append(Sample("npz", f"member {key} holds {what}", npz_bytes(changed)))
        elif op == "pickle":
            changed[key] = np.array([Payload(marker)], dtype=object)
            data = npz_bytes(changed, allow_pickle=True)
            out.append(Sample("npz", f"member {key} an object array (pickle)", data, True))
        elif op == "extra":
            changed["zz_extra"] = np.array([Payload(marker)], dtype=object)
            data = npz_bytes(changed, allow_pickle=True)
            out.append(Sample("npz", "an extra pickled member", data, True))
        elif op == "truncate":
            cut = int(rng.integers(0, len(raw)))
            out.append(Sample("npz", f"truncated to {cut} of {len(raw)} bytes", raw[:cut]))
        elif op == "lying":
            del changed[key]
            data = _zip_with_member(changed, f"{key}.npy", [_lying_member(LYING_ELEMENTS)])
            out.append(Sample("npz", f"member {key} declares {LYING_ELEMENTS} floats", data))
        else:
            del changed[key]
            data = _zip_with_member(changed, f"{key}.npy", _bomb_chunks())
            out.append(Sample("npz", f"member {key} a zip bomb ({BOMB_BYTES} zeros)", data))
    return out


# -- zip (SB3 selector files) ------------------------------------------------------------------


def _zip_entries(raw: bytes) -> dict[str, bytes]:
    with zipfile.ZipFile(io.BytesIO(raw)) as zf:
        return {name: zf.read(name) for name in zf.namelist()}


def _zip(entries: dict[str, bytes]) -> bytes:
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w", zipfile.ZIP_DEFLATED) as zf:
        for name, data in entries.items():
            zf.writestr(_entry(name), data)
    return buf.getvalue()


def zip_samples(raw: bytes, n: int, seed: int, marker: str, description: str) -> list[Sample]:
    """``n`` malformed selector zips made from the valid zip ``raw``, whose JSON entry is
    ``description``; pickles create ``marker`` if loaded."""
    rng = np.random.default_rng(seed)
    entries = _zip_entries(raw)
    names = sorted(entries)
    doc = json.loads(entries[description])
    ops = ("json", "json", "pickle", "pickle", "network", "drop", "junk", "truncate")
    out = []
    for _ in range(n):
        op = ops[rng.integers(len(ops))]
        name = names[rng.integers(len(names))]
        changed = dict(entries)
        if op == "json":
            s = json_samples(doc, 1, int(rng.integers(1 << 31)))[0]
            changed[description] = s.data
            out.append(Sample("zip", f"{description}: {s.how}", _zip(changed)))
        elif op == "pickle":
            target = (name, "data", "policy.optimizer.pth")[rng.integers(3)]
            changed[target] = payload_bytes(marker)
            out.append(Sample("zip", f"entry {target} a pickle", _zip(changed), True))
        elif op == "network":
            width = (4097, 40_000, 10**9)[rng.integers(3)]
            layers = [width] * int(rng.integers(1, 40))
            big = _replace(
                doc, ("policy_kwargs",), {**doc.get("policy_kwargs", {}), "net_arch": layers}
            )
            changed[description] = json.dumps(big).encode()
            out.append(Sample("zip", f"net_arch {len(layers)} x {width}", _zip(changed)))
        elif op == "drop":
            del changed[name]
            out.append(Sample("zip", f"entry {name} removed", _zip(changed)))
        elif op == "junk":
            changed[name] = rng.bytes(int(rng.integers(0, 4096)))
            out.append(Sample("zip", f"entry {name} random bytes", _zip(changed)))
        else:
            cut = int(rng.integers(0, len(raw)))
            out.append(Sample("zip", f"truncated to {cut} of {len(raw)} bytes", raw[:cut]))
    return out


# -- HDF5 (Minari datasets) --------------------------------------------------------------------


def _datasets(h5) -> list[str]:
    import h5py

    names = []
    h5.visititems(lambda name, obj: names.append(name) if isinstance(obj, h5py.Dataset) else None)
    return sorted(names)


def hdf5_samples(path: str, n: int, seed: int) -> list[Sample]:
    """``n`` malformed copies of the valid HDF5 file at ``path`` (a Minari ``main_data.hdf5``)."""
    import h5py

    rng = np.random.default_rng(seed)
    with open(path, "rb") as fh:
        raw = fh.read()
    with h5py.File(path, "r") as h5:
        names = _datasets(h5)
    ops = ("truncate", "shape", "shape", "dtype", "remove", "flip")
    out = []
    for _ in range(n):
        op = ops[rng.integers(len(ops))]
        name = names[rng.integers(len(names))]
        if op == "truncate":
            cut = int(rng.integers(0, len(raw)))
            out.append(Sample("hdf5", f"truncated to {cut} of {len(raw)} bytes", raw[:cut]))
        elif op == "flip":
            data = bytearray(raw)
            for pos in rng.integers(0, len(raw), 16):
                data[pos] ^= 0xFF
            out.append(Sample("hdf5", "16 bytes inverted", bytes(data)))
        else:
            buf = io.BytesIO(raw)
            with h5py.File(buf, "r+") as h5:
                old = h5[name][()]
                del h5[name]
                if op == "shape":
                    shapes = ((0,), (1,), (3, 7), (np.size(old) + 5,))
                    shape = shapes[rng.integers(len(shapes))]
                    h5[name] = np.zeros(shape, np.asarray(old).dtype)
                    how = f"dataset {name} of shape {shape}"
                elif op == "dtype":
                    h5[name] = np.full(np.shape(old), b"x")
                    how = f"dataset {name} as bytes"
                else:
                    how = f"dataset {name} removed"
            out.append(Sample("hdf5", how, buf.getvalue()))
    return out


# -- CSV (SB3 monitor files) -------------------------------------------------------------------


def csv_samples(text: str, n: int, seed: int) -> list[Sample]:
    """``n`` malformed CSV texts made from the valid ``text`` (a JSON line, a header, rows)."""
    rng = np.random.default_rng(seed)
    lines = text.splitlines()
    head, rows = lines[:2], lines[2:] or ["0,0,0"]
    ops = ("truncate", "fields", "word", "nonfinite", "negative", "header", "utf8", "long")
    out = []
    for _ in range(n):
        op = ops[rng.integers(len(ops))]
        i = int(rng.integers(len(rows)))
        changed = list(rows)
        fields = changed[i].split(",")
        if op == "truncate":
            cut = int(rng.integers(0, len(text)))
            out.append(
                Sample("csv", f"truncated to {cut} of {len(text)} bytes", text[:cut].encode())
            )
            continue
        if op == "fields":
            changed[i] = ",".join(fields[: int(rng.integers(0, len(fields)))])
            how = f"row {i} with fields missing"
        elif op == "word":
            fields[rng.integers(len(fields))] = "abc"
            changed[i], how = ",".join(fields), f"row {i} with a word"
        elif op == "nonfinite":
            fields[rng.integers(len(fields))] = ("nan", "inf", "-inf", "1e999")[rng.integers(4)]
            changed[i], how = ",".join(fields), f"row {i} non-finite"
        elif op == "negative":
            fields[min(1, len(fields) - 1)] = "-5"
            changed[i], how = ",".join(fields), f"row {i} negative length"
        elif op == "header":
            changed, how = [], "header only"
        elif op == "long":
            changed[i], how = ",".join(["1"] * 100_000), f"row {i} of 100000 fields"
        else:
            data = "\n".join(head + changed).encode()
            at = int(rng.integers(0, len(data) + 1))
            out.append(
                Sample("csv", f"bytes ff fe at byte {at}", data[:at] + b"\xff\xfe" + data[at:])
            )
            continue
        out.append(Sample("csv", how, ("\n".join(head + changed) + "\n").encode()))
    return out


def write(sample: Sample, folder: str, name: str) -> str:
    """Write ``sample`` to ``folder/name``; returns the path."""
    path = os.path.join(folder, name)
    with open(path, "wb") as fh:
        fh.write(sample.data)
    return path
