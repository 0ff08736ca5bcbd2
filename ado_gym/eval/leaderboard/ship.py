"""The board's learned selector as a shippable pair: ``OUT/learned/learned.npz`` and its card.

The selector that ships as ``learned`` (``policies.learned``) is the board's supervised
selector: fitted to the recorded training episodes, its threshold tuned on the validation
courses. It was named the shipped learned selector before any test episode ran: it is the
one learned row whose hyperparameters the protocol tunes on validation, so choosing it
looks at no test result. ``export_learned`` writes its weights (the ``save_supervised``
file, no pickle) and a card with the command that made them, the courses and seeds of its
training data, the tuned threshold and a SHA-256 of the weights; installing it is a copy:

    cp OUT/learned/learned.npz OUT/learned/learned.json ado_gym/policies/trained/
"""

from __future__ import annotations

import hashlib
import json
import os

import numpy as np

from ado_gym import numerics
from ado_gym.eval.leaderboard.protocol import RECORDED, Protocol
from ado_gym.io import atomic_write_bytes, atomic_write_text
from ado_gym.policies.supervised import load_supervised

#: Files under ``OUT/learned/``, the names ``policies.learned`` reads in the package.
WEIGHTS, CARD = "learned.npz", "learned.json"


def export_learned(p: Protocol, out: str, weights: str, threshold: float, tuning: dict) -> str:
    """Write ``OUT/learned/learned.npz`` (a copy of ``weights``) and ``learned.json``;
    returns the folder.

    Args:
        p: the protocol the board ran. out: the board's folder.
        weights: the supervised selector's file (``train/supervised.npz``).
        threshold: the threshold chosen on the validation courses.
        tuning: ``tune/choices.json``'s ``supervised`` entry (candidates' successes).
    """
    params = load_supervised(weights)  # checked before it is copied anywhere
    with open(weights, "rb") as fh:
        data = fh.read()
    folder = os.path.join(out, "learned")
    # the rollout path changes floating-point bits, so the command names it either way
    fused = f"ADO_GYM_FAST_ROLLOUTS={int(numerics.FAST_ROLLOUTS)} "
    os.makedirs(folder, exist_ok=True)
    card = {
        "selector": "learned",
        "kind": "supervised",
        "command": f"{fused}ado-gym leaderboard --protocol {p.name} --out {out}",
        "install": f"cp {folder}/{WEIGHTS} {folder}/{CARD} ado_gym/policies/trained/",
        "protocol": p.name,
        "env_id": p.env_id,
        "env_kwargs": p.env_kwargs,
        "training_data": {
            "selectors": list(RECORDED),
            "train_courses": [int(c) for c in p.train],
            "episode_seeds": [int(c) for c in p.train],  # the episode seed is the course seed
        },
        "fit": {
            "horizon_s": float(params["horizon_s"]),
            "seed": int(params["seed"]),
            "onset": bool(params["onset"]),
            "positives": np.asarray(params["positives"]).tolist(),
            "negatives": np.asarray(params["negatives"]).tolist(),
        },
        "models": [str(m) for m in params["models"]],
        "threshold": float(threshold),
        "tuned_on": {
            "validation_courses": [int(c) for c in p.validation],
            "validation_successes": tuning.get("validation_successes", {}),
        },
        "sha256": hashlib.sha256(data).hexdigest(),
    }
    atomic_write_bytes(os.path.join(folder, WEIGHTS), data)
    atomic_write_text(os.path.join(folder, CARD), json.dumps(card, indent=1) + "\n")
    return folder
