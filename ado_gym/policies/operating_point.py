"""Reading ``sweep.json``, the file ``ado-gym sweep`` writes: ADO's tuned weights.

The one module that reads the file (``eval.sweep.files`` writes it). It imports
nothing from the package but ``errors``, so a selector can take its weights
(``ado-proactive:from=PATH``) without importing the sweep.

The file holds ``operating_point`` ({"mode", "alpha", "beta", "gamma", ...}: the
configuration to run) and, per mode, a ``knee`` of the same form.
"""

from __future__ import annotations

import math
import os

from ado_gym.artifacts import read_json
from ado_gym.errors import ArtifactError

#: The two ADO modes, in the order the sweep reports them.
MODES = ("reactive", "proactive")
#: File name of a sweep's result in its output folder.
SWEEP_FILE = "sweep.json"
_MISSING_HINT = "run `ado-gym sweep` on recorded logs to create it"


def _read(path: str | os.PathLike) -> tuple[str, dict]:
    """(file path, parsed document) of a ``sweep.json`` or of the folder holding one."""
    path = os.fspath(path)
    if os.path.isdir(path):
        path = os.path.join(path, SWEEP_FILE)
    if not os.path.lexists(path):
        raise ArtifactError(f"{path}: no such sweep file; {_MISSING_HINT}")
    # regular files only, size and nesting bounded (a FIFO would block, deep JSON recurse)
    doc = read_json(path, "sweep file", _MISSING_HINT)
    if not isinstance(doc, dict):
        raise ArtifactError(f"{path}: not a sweep file (no JSON object); {_MISSING_HINT}")
    return path, doc


def _weights(path: str, what: str, point) -> dict:
    """{"alpha", "beta", "gamma"} of ``point`` as floats, checked finite and >= 0."""
    if not isinstance(point, dict):
        raise ArtifactError(f"{path}: no {what}; {_MISSING_HINT}")
    out = {}
    for key in ("alpha", "beta", "gamma"):
        v = point.get(key)
        if (
            isinstance(v, bool)
            or not isinstance(v, (int, float))
            or not (math.isfinite(v) and v >= 0)
        ):
            raise ArtifactError(
                f"{path}: {what} {key} must be a number >= 0, got {v!r}; {_MISSING_HINT}"
            )
        out[key] = float(v)
    return out


def load_operating_point(path: str | os.PathLike) -> dict:
    """{"mode", "alpha", "beta", "gamma"} of a ``sweep.json`` (or of its folder).

    Raises:
        ArtifactError: naming the file, if it is missing, not JSON, or lacks a valid
            operating point.
    """
    path, doc = _read(path)
    op = doc.get("operating_point")
    if isinstance(op, dict) and op.get("mode") not in MODES:
        raise ArtifactError(
            f"{path}: operating_point mode must be one of {MODES}, got "
            f"{op.get('mode')!r}; {_MISSING_HINT}"
        )
    weights = _weights(path, "operating_point", op)
    return {"mode": op["mode"], **weights}


def mode_weights(path: str | os.PathLike, proactive: bool) -> tuple[float, float, float]:
    """(alpha, beta, gamma) for one mode: the operating point if it is of that mode, else
    that mode's knee.

    Raises:
        ArtifactError: naming the file, if it is unreadable or has no sweep of the mode.
    """
    op = load_operating_point(path)
    mode = "proactive" if proactive else "reactive"
    if op["mode"] == mode:
        return op["alpha"], op["beta"], op["gamma"]
    file, doc = _read(path)
    modes = doc.get("modes")
    entry = modes.get(mode) if isinstance(modes, dict) else None
    knee = entry.get("knee") if isinstance(entry, dict) else None
    if not knee:
        raise ArtifactError(f"{file} has no {mode} sweep; rerun `ado-gym sweep` with both modes")
    w = _weights(file, f"{mode} knee", knee)
    return w["alpha"], w["beta"], w["gamma"]
