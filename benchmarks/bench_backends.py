"""The same small compare on the local backend and on Ray: wall time and overhead per episode.

Run: ``OMP_NUM_THREADS=1 python benchmarks/bench_backends.py [--rounds 2] [--out FILE.md]``
(needs ``pip install -e '.[ray]'``). Each round runs ``ado-gym compare`` (``--episodes``
seeds of ``--selectors`` on ``ADOOffroadFast-v0``, ``max_seconds`` ``--seconds``) into a
fresh folder three times, in turn:

- ``local``: the local backend, ``--workers`` spawned processes (the default);
- ``ray, one node``: ``--backend ray`` without ``--address``: a Ray instance of this
  machine with ``--workers`` CPUs, started and stopped by the command (counted);
- ``ray, two nodes``: ``--backend ray --address`` of a running two-node local cluster
  (``ray.cluster_utils.Cluster``, ``--workers`` / 2 CPUs per node; the cluster is up
  before the clock starts, as a lab cluster is; connecting is counted).

Every run's table must equal the local one. Per round and mode: the wall time, its ratio
to the local run of the same round, and the overhead per episode, (wall - local wall) /
episodes, in seconds. Medians over rounds are printed as a markdown table and written
to ``--out``.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import tempfile
import time

from timing import cli_main

from ado_gym.cli.options import out_file, positive_float, positive_int
from ado_gym.eval.compare import compare
from ado_gym.io import atomic_write_text

ENV = "ADOOffroadFast-v0"


def timed_compare(args, out: str, **backend) -> tuple[float, str]:
    """(wall s, compare.json rows as text) of one compare into ``out``."""
    start = time.perf_counter()
    compare(
        ENV,
        args.selectors,
        args.episodes,
        out,
        workers=args.workers,
        env_kwargs={"max_seconds": args.seconds},
        progress=False,
        **backend,
    )
    wall = time.perf_counter() - start
    with open(os.path.join(out, "compare.json")) as fh:
        return wall, json.dumps(json.load(fh)["rows"])


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--rounds", type=positive_int, default=2)
    parser.add_argument("--episodes", type=positive_int, default=3, help="seeds per selector")
    parser.add_argument("--selectors", nargs="+", default=["fixed-m1", "ado-proactive"])
    parser.add_argument(
        "--seconds", type=positive_float, default=5.0, help="simulated s per episode"
    )
    parser.add_argument("--workers", type=positive_int, default=2)
    parser.add_argument("--out", type=out_file(".md"), default="results/bench_backends.md")
    args = parser.parse_args()
    import ray
    from ray.cluster_utils import Cluster

    os.environ.setdefault("OMP_NUM_THREADS", "1")
    per_node = max(1, args.workers // 2)
    cluster = Cluster(initialize_head=True, head_node_args={"num_cpus": per_node})
    cluster.add_node(num_cpus=per_node)
    cluster.wait_for_nodes()
    modes = {
        "local": {},
        "ray, one node": {"backend": "ray"},
        "ray, two nodes": {"backend": "ray", "address": cluster.address},
    }
    walls: dict[str, list[float]] = {m: [] for m in modes}
    n = args.episodes * len(args.selectors)
    try:
        with tempfile.TemporaryDirectory() as tmp:
            for r in range(args.rounds):
                tables = {}
                for mode, backend in modes.items():
                    out = os.path.join(tmp, f"r{r}_{mode.replace(' ', '').replace(',', '_')}")
                    wall, tables[mode] = timed_compare(args, out, **backend)
                    walls[mode].append(wall)
                    print(f"round {r + 1}: {mode} {wall:.1f} s", flush=True)
                    assert not ray.is_initialized()  # each run connected and left
                if len(set(tables.values())) != 1:
                    raise SystemExit(f"round {r + 1}: the backends' tables differ")
    finally:
        cluster.shutdown()
    local = walls["local"]
    lines = [
        f"`bench_backends.py`: compare of {len(args.selectors)} selectors x {args.episodes} "
        f"seeds ({n} episodes of {args.seconds:g} s on {ENV}), {args.workers} CPUs, "
        f"median of {args.rounds} rounds; every backend's table equal to the local one",
        "",
        "| backend | wall s | wall / local | overhead s per episode |",
        "|---|---:|---:|---:|",
    ]
    for mode, w in walls.items():
        ratio = statistics.median(a / b for a, b in zip(w, local, strict=True))
        over = statistics.median((a - b) / n for a, b in zip(w, local, strict=True))
        lines.append(f"| {mode} | {statistics.median(w):.1f} | {ratio:.2f} | {over:+.2f} |")
    text = "\n".join(lines) + "\n"
    print(text)
    os.makedirs(os.path.dirname(os.path.abspath(args.out)), exist_ok=True)
    atomic_write_text(args.out, text)
    print(f"wrote {args.out}")


if __name__ == "__main__":
    cli_main(main)
