"""``ado-gym sweep``: logs in; ``sweep.json``, ``pareto_front.csv``, ``pareto.png`` out.

``policies.operating_point`` reads ``sweep.json`` back (``ado-proactive:from=PATH``).
"""

from __future__ import annotations

import csv
import glob
import io
import json
import os

import numpy as np

from ado_gym.backends import check_backend, run_tasks
from ado_gym.errors import ArtifactError, ConfigError
from ado_gym.eval.batch import read_logs
from ado_gym.eval.logs import require_meta, with_replay_costs
from ado_gym.eval.plots import plot_pareto
from ado_gym.eval.sweep.front import knee, operating_point, results_by_mode
from ado_gym.eval.sweep.grid import MODES, TABLE3_GRID, as_configs
from ado_gym.eval.sweep.replay import SweepResult, sweep
from ado_gym.io import atomic_write_bytes, atomic_write_text
from ado_gym.policies.operating_point import SWEEP_FILE


def _mode_summary(r: SweepResult) -> dict:
    front = r.front()
    return {
        "configs": len(r),
        "steps": r.steps,
        "logs": r.logs,
        "exact_checks": r.exact_checks,
        "front": [r.point(i) for i in front],
        "knee": r.point(knee(r.error, r.inference_ms, front)),
        "endpoints": {name: ep.as_dict() for name, ep in r.endpoints.items()},
        "oracle": r.oracle.as_dict(),
    }


def _front_csv(by_mode: dict) -> str:
    buf = io.StringIO()
    writer = csv.writer(buf, lineterminator="\n")
    writer.writerow(
        ["mode", "alpha", "beta", "gamma", "error", "inference_ms", "switch_rate", "knee"]
    )
    for mode, r in by_mode.items():
        front = r.front()
        k = knee(r.error, r.inference_ms, front)
        for i in front:
            p = r.point(i)
            writer.writerow(
                [
                    mode,
                    repr(p["alpha"]),
                    repr(p["beta"]),
                    repr(p["gamma"]),
                    repr(p["error"]),
                    repr(p["inference_ms"]),
                    repr(p["switch_rate"]),
                    int(i == k),
                ]
            )
    return buf.getvalue()


def write_sweep(
    results, out_dir: str | os.PathLike, *, max_inference_ms: float | None = None
) -> dict:
    """Write ``sweep.json``, ``pareto_front.csv`` and ``pareto.png`` to ``out_dir``.

    Each file is written atomically (temp file in ``out_dir``, then ``os.replace``);
    ``sweep.json`` goes last, so its presence means the set is complete. The operating
    point is ``operating_point(results, max_inference_ms)``.

    Args:
        results: a ``SweepResult``, several (one per mode), or {mode: result}.
        out_dir: folder, created if needed.
        max_inference_ms: optional budget (ms per cycle) for the operating point.

    Returns:
        {"json", "csv", "png"}: the paths written.
    """
    by_mode = results_by_mode(results)
    out_dir = os.fspath(out_dir)
    os.makedirs(out_dir, exist_ok=True)
    op = operating_point(by_mode, max_inference_ms)
    paths = {
        "json": os.path.join(out_dir, SWEEP_FILE),
        "csv": os.path.join(out_dir, "pareto_front.csv"),
        "png": os.path.join(out_dir, "pareto.png"),
    }
    fig = plot_pareto(by_mode, op)
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=130)
    atomic_write_bytes(paths["png"], buf.getvalue())
    atomic_write_text(paths["csv"], _front_csv(by_mode))
    rule = (
        "knee of the front pooled over both modes"
        if max_inference_ms is None
        else f"lowest error with inference_ms <= {max_inference_ms:g}"
    )
    doc = {
        "operating_point": op,
        "operating_rule": rule,
        "modes": {m: _mode_summary(r) for m, r in by_mode.items()},
    }
    atomic_write_text(paths["json"], json.dumps(doc, indent=1) + "\n")
    return paths


def log_paths(items) -> list[str]:
    """The log files among ``items``: files as given, folders searched recursively.

    Raises:
        ArtifactError: an item that is neither a file nor a folder.
    """
    paths = []
    for item in items:
        if os.path.isdir(item):
            paths += sorted(glob.glob(os.path.join(item, "**", "*.npz"), recursive=True))
        elif os.path.exists(item):
            paths.append(item)
        else:
            raise ArtifactError(f"{item} is neither a log file nor a folder of logs")
    return paths


def load_sweep_logs(items) -> list[dict]:
    """The readable logs under ``items`` (see ``log_paths``), ready for ``sweep``.

    Raises:
        ArtifactError: no readable log, logs of different env settings, or logs without
            model latencies.
    """
    read = read_logs(log_paths(items), required=True)
    if not read:
        raise ArtifactError(
            f"no readable logs in {' '.join(map(str, items))}; record some with `ado-gym compare`"
        )
    for _, m in read:  # the settings below are keyed by env id: a log without one is refused
        where = f"of {m.get('selector', '?')!r} seed {m.get('seed', '?')} in {items[0]}"
        require_meta(m, where, "env_id")
    groups = sorted(
        {
            json.dumps([m["env_id"], m.get("env_kwargs", {}), m.get("options", {})], sort_keys=True)
            for _, m in read
        }
    )
    if len(groups) > 1:
        raise ArtifactError(
            "the logs come from different env settings (env id, kwargs, reset "
            f"options): {'; '.join(groups)}; sweep one setting at a time"
        )
    if any("budget" in arrays for arrays, _ in read):
        raise ArtifactError(
            "these logs come from a joint-action env (model, MPPI budget); the sweep "
            "replays ADO's choice of model at one budget: sweep logs of a model-only env"
        )
    logs = [with_replay_costs(arrays, meta) for arrays, meta in read]
    if any(not np.any(a["model_latency_ms"]) for a in logs):
        raise ArtifactError(
            "these logs record no model latencies (latency=measured or zero); "
            "record with latency=jetson or profile:PATH to sweep them"
        )
    return logs


#: Configurations per task of a sweep on Ray: the Table III grid is 8 tasks per mode, each
#: a few seconds on a 600-step log, so a cluster's start-up is worth it and chunks balance.
RAY_CHUNK = 40_000


def _sweep_chunk(shared: tuple, task: tuple) -> SweepResult:
    logs, names = shared
    mode, configs = task
    return sweep(logs, mode, configs, model_names=names)


def sweep_modes(
    logs,
    modes,
    names,
    backend: str = "local",
    address: str | None = None,
    workers: int = 2,
    grid=TABLE3_GRID,
    chunk: int = RAY_CHUNK,
) -> list[SweepResult]:
    """One ``SweepResult`` of ``grid`` (default the Table III grid) per mode.

    Locally the sweep runs in this process (it is vectorised; ``workers`` is unused). On
    Ray the grid goes out in chunks of ``chunk`` configurations, the logs once to
    the object store, and the chunks are joined in grid order (``SweepResult.concat``):
    the same result as the local sweep.
    """
    if backend == "local":
        return [sweep(logs, m, grid, model_names=names) for m in modes]
    grid = as_configs(grid)
    tasks = [(m, grid[s : s + chunk]) for m in modes for s in range(0, len(grid), chunk)]
    parts = run_tasks(
        _sweep_chunk,
        tasks,
        workers,
        backend=backend,
        address=address,
        what="sweep",
        resumable=False,
        shared=(logs, names),
    )
    return [
        SweepResult.concat([p for (m, _), p in zip(tasks, parts, strict=True) if m == mode])
        for mode in modes
    ]


def run_sweep(
    items,
    out_dir: str | os.PathLike,
    mode: str = "both",
    max_inference_ms: float | None = None,
    backend: str = "local",
    address: str | None = None,
    workers: int = 2,
) -> tuple[dict, int]:
    """``ado-gym sweep``: sweep the logs under ``items`` over the Table III grid, write the files.

    Args:
        items: log files or folders of logs. out_dir: output folder.
        mode: "both", "reactive" or "proactive".
        max_inference_ms: budget for the operating point (default: the knee).
        backend, address, workers: where the sweep runs (``sweep_modes``).

    Returns:
        (the paths of ``write_sweep``, the number of logs swept).
    """
    if mode not in ("both", *MODES):
        raise ConfigError(f"mode must be 'both' or one of {MODES}, got {mode!r}")
    check_backend(backend, address)
    logs = load_sweep_logs(items)
    modes = MODES if mode == "both" else (mode,)
    names = [str(n) for n in logs[0]["model_names"]]
    written = write_sweep(
        sweep_modes(logs, modes, names, backend, address, workers),
        out_dir,
        max_inference_ms=max_inference_ms,
    )
    return written, len(logs)
