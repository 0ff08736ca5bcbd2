"""``learned``: the learned selector that ships with the package.

It is the leaderboard's supervised selector (``policies.supervised``): one logistic
regression per model of P(model strands within 5 s | terrain ahead, terrain now, speed),
fitted to the fixed-model episodes the standard protocol records on its training
courses, playing the cheapest model predicted safe at the threshold tuned on the
validation courses. Its weights (``trained/learned.npz``, no pickle) and card
(``trained/learned.json``: the command and seeds that made it, the threshold, a SHA-256
of the weights) are written by ``ado-gym leaderboard`` under ``OUT/learned/``
(``eval.leaderboard.ship``).
"""

from __future__ import annotations

import hashlib
import os

from ado_gym.artifacts import json_type, read_json
from ado_gym.errors import ArtifactError
from ado_gym.policies.supervised import SupervisedSelector

#: The shipped weights and their card.
TRAINED = os.path.join(os.path.dirname(os.path.abspath(__file__)), "trained")
WEIGHTS = os.path.join(TRAINED, "learned.npz")
CARD = os.path.join(TRAINED, "learned.json")
_WHAT = "learned-selector card"
_REBUILD = (
    "reinstall ado-gym, or make it again with `ado-gym leaderboard` and copy "
    "OUT/learned/learned.* into ado_gym/policies/trained/"
)


def card() -> dict:
    """The shipped card, checked against the weights' SHA-256.

    Raises:
        ArtifactError: the card or the weights are missing, malformed or do not match.
    """
    doc = json_type(read_json(CARD, _WHAT, _REBUILD), "card", dict, CARD, _WHAT, _REBUILD)
    threshold = json_type(doc.get("threshold"), "threshold", (int, float), CARD, _WHAT, _REBUILD)
    digest = json_type(doc.get("sha256"), "sha256", str, CARD, _WHAT, _REBUILD)
    if not os.path.isfile(WEIGHTS):
        raise ArtifactError(f"the learned selector's weights {WEIGHTS} are missing; {_REBUILD}")
    with open(WEIGHTS, "rb") as fh:
        if hashlib.sha256(fh.read()).hexdigest() != digest:
            raise ArtifactError(
                f"the learned selector's weights {WEIGHTS} do not match the SHA-256 of "
                f"its card {CARD}; {_REBUILD}"
            )
    return dict(doc, threshold=float(threshold))


class LearnedSelector(SupervisedSelector):
    """The shipped supervised selector (``SupervisedSelector`` on ``trained/learned.npz``).

    Args:
        threshold: P(strands) below which a model counts as safe, in [0, 1]; default: the
            threshold tuned on the validation courses (the card's).
        name: label in tables and logs.
    """

    def __init__(self, threshold: float | None = None, name: str = "learned") -> None:
        chosen = card()["threshold"] if threshold is None else threshold
        super().__init__(WEIGHTS, chosen, name)
