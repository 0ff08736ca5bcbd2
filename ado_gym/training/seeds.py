"""``ado-gym train-selector --seeds N``: one training run per seed, and which one ships.

Layout (each ``seed_<k>/`` a complete run folder of ``train_selector``)::

    OUT/
      seed_000/ ... seed_<N-1>/   one run per seed (model.zip, config.json, eval/, ...)
      seeds.json                  per seed: validation curve and final return; the choice
      model.zip                   the chosen seed's policy (a copy of its model.zip)

The runs go through ``backends.run_tasks`` (local processes or Ray tasks). Each task
trains in a temp folder of its own machine and returns the folder as a tar archive;
this process unpacks it next to ``seed_<k>`` and renames it into place, so a run that
was killed leaves nothing, a cluster needs no shared file system, and a rerun trains
only the seeds whose folder is missing.

**Which seed ships** (``SELECTION_RULE``): the seed with the highest validation return
at the last evaluation (ties: the lower seed). The validation env is the evaluation env
of every run: ``TrainConfig.eval_env_kwargs``, e.g. a replay env on held-out episodes;
the training return never enters the choice.
"""

from __future__ import annotations

import dataclasses
import io
import json
import os
import shutil
import tarfile
import tempfile

from ado_gym.artifacts import json_type, read_json
from ado_gym.backends import check_backend, run_tasks
from ado_gym.errors import ConfigError
from ado_gym.io import TMP_PREFIX, atomic_write_bytes, atomic_write_text, holds_out_lock

SELECTION_RULE = (
    "highest mean validation return at the last evaluation (ties: the lower seed); "
    "validation = the evaluation env (eval_env_kwargs)"
)
SEEDS_FILE = "seeds.json"


def seed_dir(out: str, seed: int) -> str:
    return os.path.join(out, f"seed_{seed:03d}")


def _train_task(task: tuple) -> tuple[dict, bytes]:
    """Train one seed in a temp folder; returns (its config.json content, the folder as
    tar bytes). Runs in a worker: local process or Ray task."""
    from ado_gym.training.train_selector import TrainConfig, train_selector

    fields, seed, command = task
    cfg = TrainConfig(**{**fields, "seed": seed, "progress_bar": False})
    with tempfile.TemporaryDirectory(prefix="ado-gym-train-") as tmp:
        run = os.path.join(tmp, "run")
        meta = train_selector(cfg, run, command=command)
        buf = io.BytesIO()
        with tarfile.open(fileobj=buf, mode="w:gz") as tar:
            tar.add(run, arcname=".")
        return meta, buf.getvalue()


def _install_run(out: str, seed: int, data: bytes) -> None:
    """Unpack a run's tar next to its final folder, then rename it into place."""
    dest = seed_dir(out, seed)
    tmp = tempfile.mkdtemp(dir=out, prefix=TMP_PREFIX, suffix=f"-seed_{seed:03d}")
    with tarfile.open(fileobj=io.BytesIO(data), mode="r:gz") as tar:
        if hasattr(tarfile, "data_filter"):  # refuses links and absolute paths (3.10.12+)
            tar.extractall(tmp, filter="data")
        else:
            tar.extractall(tmp)  # noqa: S202 - our own archive, made by _train_task
    if os.path.isdir(dest):  # a folder without config.json: an unfinished older run
        shutil.rmtree(dest)
    os.rename(tmp, dest)


def finished(out: str, seed: int) -> dict | None:
    """The ``config.json`` of seed ``seed``'s run under OUT, or None if it is not done."""
    path = os.path.join(seed_dir(out, seed), "config.json")
    if not os.path.exists(path):
        return None
    fix = f"delete {seed_dir(out, seed)} to train that seed again"
    doc = read_json(path, "run config", fix)  # regular file, bounded size and depth
    return json_type(doc, "the document", dict, path, "run config", fix)


def select_seed(metas: dict[int, dict]) -> int:
    """The seed ``SELECTION_RULE`` ships, from each seed's ``config.json``.

    Raises:
        ConfigError: a run without evaluations (train with --eval-freq > 0).
    """
    finals = {}
    for seed, meta in metas.items():
        if not meta.get("evaluations"):
            raise ConfigError(
                f"seed {seed} has no evaluations to choose by; train with --eval-freq > 0"
            )
        finals[seed] = meta["evaluations"][-1]["mean_return"]
    return max(sorted(finals), key=lambda s: finals[s])  # max keeps the first of ties


@holds_out_lock("another ado-gym train-selector --seeds")
def train_seeds(
    cfg,
    seeds: int,
    out: str,
    *,
    workers: int = 1,
    backend: str = "local",
    address: str | None = None,
    command: str | None = None,
) -> dict:
    """Train seeds ``cfg.seed`` .. ``cfg.seed + seeds - 1`` (the missing ones), choose one.

    Args:
        cfg: a ``TrainConfig``; its ``seed`` is the first seed.
        seeds: number of seeds (>= 1). workers: runs at once (local backend).
        backend, address: ``backends.run_tasks``.
        command: the command line, kept in every run's and in ``seeds.json``.

    Returns:
        The content of ``seeds.json``: rule, selected seed, and per seed the
        evaluation timesteps, the validation returns and the final one.
    """
    if isinstance(seeds, bool) or not isinstance(seeds, int) or seeds < 1:
        raise ConfigError(f"--seeds must be an int >= 1, got {seeds!r}")
    if not cfg.eval_freq:
        raise ConfigError("--seeds chooses a seed by its evaluations: give --eval-freq > 0")
    check_backend(backend, address)
    wanted = list(range(cfg.seed, cfg.seed + seeds))
    todo = [s for s in wanted if finished(out, s) is None]
    fields = {f.name: getattr(cfg, f.name) for f in dataclasses.fields(cfg)}
    run_tasks(
        _train_task,
        [(fields, s, command) for s in todo],
        workers,
        backend=backend,
        address=address,
        on_result=lambda i, r: _install_run(out, todo[i], r[1]),
        what="train-selector",
    )
    metas = {s: finished(out, s) for s in wanted}
    chosen = select_seed(metas)
    with open(os.path.join(seed_dir(out, chosen), "model.zip"), "rb") as fh:
        atomic_write_bytes(os.path.join(out, "model.zip"), fh.read())
    doc = {
        "command": command,
        "algo": cfg.algo,
        "env_id": cfg.env_id,
        "env_kwargs": cfg.env_kwargs,
        "eval_env_kwargs": cfg.eval_env_kwargs,
        "rule": SELECTION_RULE,
        "selected_seed": chosen,
        "seeds": {
            str(s): {
                "timesteps": [e["timesteps"] for e in m["evaluations"]],
                "validation_return": [e["mean_return"] for e in m["evaluations"]],
                "final_validation_return": m["evaluations"][-1]["mean_return"],
                "train_seconds": m["train_seconds"],
            }
            for s, m in metas.items()
        },
    }
    atomic_write_text(os.path.join(out, SEEDS_FILE), json.dumps(doc, indent=1) + "\n")
    return doc
