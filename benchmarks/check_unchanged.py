"""Fingerprint of what the package computes: a check that a restructure changes no output.

It records, in one text file, one line per item:

- every line of ``benchmarks/hash_outputs.py`` (model rollouts, path costs, MPPI plans);
- ``ado-gym compare`` on ``ADOOffroadFast-v0`` (fixed-m1, ado-reactive, ado-proactive,
  hedge; 2 episodes) and on ``ADOOffroad-v0`` (camera perception, paper planner; fixed-m1
  and ado-proactive, 1 episode): the printed table, every row of ``compare.json``, and the
  SHA-256 of every array and of the metadata of every per-episode log.

Record before a change, then check after it::

    python benchmarks/check_unchanged.py --out /tmp/before
    python benchmarks/check_unchanged.py --out /tmp/after --against /tmp/before/fingerprint.txt

The second call prints the lines that differ and exits 1 if any do. About 3 minutes on
2 cores. The fingerprint is of this machine: compare runs on the same machine.
"""

from __future__ import annotations

import argparse
import difflib
import hashlib
import json
import os
import subprocess
import sys

import numpy as np

from ado_gym.cli.options import existing_file, out_dir
from ado_gym.io import atomic_write_text

RUNS = (
    ("fast", "ADOOffroadFast-v0", ("fixed-m1", "ado-reactive", "ado-proactive", "hedge"), 2),
    ("paper", "ADOOffroad-v0", ("fixed-m1", "ado-proactive"), 1),
)


def _sha(data: bytes) -> str:
    return hashlib.sha256(data).hexdigest()[:16]


#: Metadata a log takes from the clock (``eval.batch``: the episode's wall time), which two
#: runs of the same code never share: left out of the fingerprint.
CLOCK_KEYS = ("wall_s",)


def _log_lines(tag: str, folder: str) -> list[str]:
    """One line per array of every log under ``folder``, plus one for its metadata (without
    ``CLOCK_KEYS``)."""
    lines = []
    for root, _, files in sorted(os.walk(folder)):
        for name in sorted(files):
            if not name.endswith(".npz"):
                continue
            path = os.path.join(root, name)
            rel = os.path.relpath(path, folder)
            with np.load(path, allow_pickle=False) as npz:
                for key in sorted(npz.files):
                    value = npz[key]
                    if key == "meta":
                        meta = json.loads(str(value))
                        for clock in CLOCK_KEYS:
                            meta.pop(clock, None)
                        meta = json.dumps(meta, sort_keys=True)
                        lines.append(f"{tag} log {rel} meta {_sha(meta.encode())}")
                    else:
                        digest = _sha(np.ascontiguousarray(value).tobytes())
                        lines.append(f"{tag} log {rel} {key} {value.dtype} {value.shape} {digest}")
    return lines


def _run(argv: list[str], what: str) -> str:
    """The stdout of ``argv``; if it fails, one line naming it (``what``) and its last error
    line, and exit 2 (nothing of the fingerprint is written)."""
    done = subprocess.run(argv, capture_output=True, text=True)
    if done.returncode != 0:
        last = (done.stderr.strip().splitlines() or ["no output"])[-1]
        sys.stderr.write(
            f"check_unchanged.py: error: {what} failed (exit {done.returncode}): {last}\n"
        )
        sys.exit(2)
    return done.stdout


def fingerprint(out: str) -> list[str]:
    """Run everything into ``out`` (a new folder) and return the fingerprint lines."""
    here = os.path.dirname(os.path.abspath(__file__))
    hashed = _run([sys.executable, os.path.join(here, "hash_outputs.py")], "hash_outputs.py")
    lines = [f"hash_outputs {line}" for line in hashed.splitlines()]
    for tag, env_id, selectors, episodes in RUNS:
        folder = os.path.join(out, tag)
        table = _run(
            [
                sys.executable,
                "-m",
                "ado_gym.cli",
                "compare",
                "--env",
                env_id,
                "--selectors",
                *selectors,
                "--episodes",
                str(episodes),
                "--out",
                folder,
            ],
            f"ado-gym compare --env {env_id}",
        )
        lines += [f"{tag} table {row}" for row in table.splitlines() if row.startswith("|")]
        with open(os.path.join(folder, "compare.json")) as fh:
            rows = json.load(fh)["rows"]
        lines += [f"{tag} row {json.dumps(r, sort_keys=True)}" for r in rows]
        lines += _log_lines(tag, os.path.join(folder, "logs"))
    return lines


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--out", type=out_dir, required=True, help="a new folder for the runs")
    parser.add_argument(
        "--against", type=existing_file, default=None, help="a fingerprint.txt to compare with"
    )
    args = parser.parse_args()
    if os.path.exists(args.out) and os.listdir(args.out):
        parser.error(f"--out {args.out} is not empty; give a new folder (runs resume otherwise)")
    os.makedirs(args.out, exist_ok=True)
    lines = fingerprint(args.out)
    path = os.path.join(args.out, "fingerprint.txt")
    atomic_write_text(path, "\n".join(lines) + "\n")
    print(f"wrote {path} ({len(lines)} lines)")
    if args.against is None:
        return 0
    with open(args.against) as fh:
        old = fh.read().splitlines()
    diff = list(difflib.unified_diff(old, lines, args.against, path, lineterm="", n=0))
    if diff:
        print("\n".join(diff))
        print(f"DIFFERENT: {sum(d[:1] in '+-' for d in diff[2:])} lines differ")
        return 1
    print(f"identical to {args.against}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
