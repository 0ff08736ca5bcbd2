"""The board's learned selector as a shippable pair: its file and its card under
``OUT/learned/``.

The selector that ships as ``learned`` (``policies.learned``) is chosen without the test
courses:

- a board without curves writes its supervised selector (``export_learned``): fitted to
  the recorded training episodes, its threshold tuned on the validation courses;
- a board with ``--curves`` (``all`` or ``last``) writes the learned row that did best on
  the validation courses at its training budget (``export_best``, the curves' ``best``:
  most successes, then least inference per cycle), replacing the supervised one; a later
  run keeps it (``chosen_on_curves``) until the curves choose again.

The file is the row's own, checked by building the selector on it before it is copied:
the ``save_supervised`` or carried-state ``.npz`` as it is, an SB3 policy as its slim
copy (description and weights, ``policy_file.slim_copy``); nothing pickled. The card
(``learned.json``) names the selector kind, its parameters, the env kwargs it is driven
with, the command that made it, its training data and validation results, and the
file's SHA-256; installing it replaces the package's pair (the file's name depends on
its kind):

    rm -f ado_gym/policies/trained/learned.* && cp OUT/learned/learned.* ado_gym/policies/trained/
"""

from __future__ import annotations

import glob
import hashlib
import json
import os

import numpy as np

from ado_gym import numerics
from ado_gym.artifacts import read_json
from ado_gym.errors import ArtifactError, ConfigError
from ado_gym.eval.leaderboard.protocol import RECORDED, Protocol
from ado_gym.io import atomic_write_bytes, atomic_write_text
from ado_gym.policies.learned import PATH_PARAMS, SB3_KINDS, WEIGHTS, build
from ado_gym.policies.supervised import load_supervised

#: The card's name under ``OUT/learned/``, the name ``policies.learned`` reads.
CARD = "learned.json"
#: Env kwargs of a board row that are the board's own observation settings (its prior and
#: ADO's eta), not something the selector needs of a user's env.
BOARD_KWARGS = ("competence_prior", "eta")


def chosen_on_curves(out: str) -> bool:
    """Whether ``OUT/learned/`` holds the curves' choice (``export_best``): a board keeps
    it when it runs again without ``--curves`` (delete ``OUT/learned`` to have the
    supervised selector written again)."""
    path = os.path.join(out, "learned", CARD)
    if not os.path.isfile(path):
        return False
    with open(path) as fh:
        try:
            card = json.load(fh)
        except ValueError:
            return False  # a broken card is written again
    return isinstance(card, dict) and "chosen_on" in card


def export_learned(p: Protocol, out: str, weights: str, threshold: float, tuning: dict) -> str:
    """Write the supervised selector (``weights``, ``train/supervised.npz``) at its tuned
    ``threshold`` to ``OUT/learned/``; returns the folder.

    Args:
        p: the protocol the board ran. out: the board's folder.
        tuning: ``tune/choices.json``'s ``supervised`` entry (candidates' successes).
    """
    params = load_supervised(weights)  # checked before it is copied anywhere
    fit = {
        "horizon_s": float(params["horizon_s"]),
        "seed": int(params["seed"]),
        "onset": bool(params["onset"]),
        "positives": np.asarray(params["positives"]).tolist(),
        "negatives": np.asarray(params["negatives"]).tolist(),
    }
    extra = {
        "learner": "supervised",
        "fit": fit,
        "models": [str(m) for m in params["models"]],
        "threshold": float(threshold),
        "tuned_on": {
            "validation_courses": [int(c) for c in p.validation],
            "validation_successes": tuning.get("validation_successes", {}),
        },
    }
    return _write(p, out, "supervised", weights, {"threshold": float(threshold)}, {}, extra)


def export_best(p: Protocol, out: str, curves: dict, points: str) -> str:
    """Write the curves' best learned row (``curves["best"]``: its learner, spec and env
    kwargs) to ``OUT/learned/``; returns the folder.

    Args:
        curves: the curves' doc (``curves_table.curves_doc``) with a ``best``.
        points: the ``--curves`` setting that made it (``all`` or ``last``).

    Raises:
        ConfigError: the best row's selector has no file to ship (not one of
            ``policies.learned.PATH_PARAMS``).
    """
    from ado_gym.policies.base import spec_kwargs

    best = curves["best"]
    kind, _, kwargs = spec_kwargs(best["spec"])
    if kind not in PATH_PARAMS:
        raise ConfigError(f"the best learned row {best['learner']} ({kind}) has no file to ship")
    source = kwargs.pop(PATH_PARAMS[kind])
    env_kwargs = {k: v for k, v in best["env_kwargs"].items() if k not in BOARD_KWARGS}
    finals = {
        learner: max(c["points"], key=lambda x: x["budget"])
        for learner, c in curves["curves"].items()
    }
    extra = {
        "learner": best["learner"],
        "budget": {"n": best["budget"], "unit": best["unit"]},
        "validated_with": best["env_kwargs"],
        "chosen_on": {
            "validation_courses": [int(c) for c in p.validation],
            "rule": "most validation successes at the largest budget, then least "
            "inference per cycle (wall-clock ms on the machine that ran the curves)",
            "largest_budget": {
                k: {x: v[x] for x in ("budget", "successes", "courses", "inference_ms")}
                for k, v in finals.items()
            },
        },
    }
    if kind in SB3_KINDS:
        extra["training"] = training_run(source)
    return _write(p, out, kind, source, kwargs, env_kwargs, extra, f" --curves {points}")


#: What the card repeats of an SB3 run's ``config.json``: enough to train it again.
TRAINING_KEYS = (
    "algo",
    "env_id",
    "env_kwargs",
    "seed",
    "timesteps",
    "n_envs",
    "courses",
    "hyperparams",
)


def training_run(source: str) -> dict:
    """The training settings of the SB3 run whose checkpoint ``source`` is (``TRAINING_KEYS``
    of the ``config.json`` beside it, as ``sb3_runs.train_run`` writes it), its seed
    among them.

    Raises:
        ConfigError: the run folder's ``config.json`` is missing, unreadable (a folder, too
            large or deeply nested, not JSON) or not a JSON object.
    """
    folder = os.path.dirname(source)
    path = os.path.join(folder, "config.json")
    rerun = f"delete {folder} and rerun the board to train it again"
    try:
        config = read_json(path, "the SB3 run's config", rerun)
    except ArtifactError as exc:  # missing, a folder, too large or deep, not JSON
        raise ConfigError(str(exc)) from exc
    if not isinstance(config, dict):
        raise ConfigError(f"{path} is not a JSON object: {rerun}")
    return {k: config[k] for k in TRAINING_KEYS if k in config}


def _write(
    p: Protocol,
    out: str,
    kind: str,
    source: str,
    params: dict,
    env_kwargs: dict,
    extra: dict,
    flags: str = "",
) -> str:
    """Check ``source`` by building the ``kind`` selector on it, then write its shipped
    copy and the card under ``OUT/learned/`` (each atomically; the card last, so a card
    always names a finished file); returns the folder."""
    from ado_gym.policies import policy_file

    build(kind, params, source)
    folder = os.path.join(out, "learned")
    os.makedirs(folder, exist_ok=True)
    name = WEIGHTS[kind]
    dest = os.path.join(folder, name)
    if kind in SB3_KINDS:
        policy_file.slim_copy(source, kind, dest)
    else:
        with open(source, "rb") as fh:
            atomic_write_bytes(dest, fh.read())
    with open(dest, "rb") as fh:
        digest = hashlib.sha256(fh.read()).hexdigest()
    # the rollout path changes floating-point bits, so the command names it either way
    fused = f"ADO_GYM_FAST_ROLLOUTS={int(numerics.FAST_ROLLOUTS)} "
    card = {
        "selector": "learned",
        "kind": kind,
        "weights": name,
        "params": params,
        "env_kwargs": env_kwargs,
        "command": f"{fused}ado-gym leaderboard --protocol {p.name} --out {out}{flags}",
        "install": "rm -f ado_gym/policies/trained/learned.* && "
        f"cp {folder}/{name} {folder}/{CARD} ado_gym/policies/trained/",
        "protocol": p.name,
        "env_id": p.env_id,
        "protocol_env_kwargs": p.env_kwargs,
        "training_data": {
            # the supervised selector is fitted to them; every other learned row observes
            # the competence prior fitted to them (its own training: "training" or its state)
            "role": "fit" if kind == "supervised" else "competence prior",
            "selectors": list(RECORDED),
            "train_courses": [int(c) for c in p.train],
            "episode_seeds": [int(c) for c in p.train],  # the episode seed is the course seed
        },
        **extra,
        "sha256": digest,
    }
    atomic_write_text(os.path.join(folder, CARD), json.dumps(card, indent=1) + "\n")
    for stale in glob.glob(os.path.join(folder, "learned.*")):
        if os.path.basename(stale) not in (name, CARD):
            os.remove(stale)  # a file of the other kind, from an earlier export
    return folder
