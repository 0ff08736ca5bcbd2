"""``learned``: the learned selector that ships with the package.

It is one of the leaderboard's learned rows, named by its card (``trained/learned.json``):
the selector's registered name (``kind``: one of ``PATH_PARAMS``), its file (``weights``,
beside the card: an ``.npz`` or a slim policy zip, nothing pickled), the parameters it
is built with (``params``, JSON values; the file goes in as its ``PATH_PARAMS``
parameter), the env kwargs it must be driven with (``env_kwargs``, e.g. the joint
action's ``budgets``), the command and seeds that made it, its validation results and a
SHA-256 of the file. ``ado-gym leaderboard`` writes card and file under ``OUT/learned/``
(``eval.leaderboard.ship``): the supervised selector, or with ``--curves`` the learned
row that did best on the validation courses.

A card without ``params`` (the first format) is a supervised selector with
``learned.npz`` and its ``threshold``.
"""

from __future__ import annotations

import hashlib
import json
import os

from ado_gym.artifacts import json_type, read_json
from ado_gym.entry_points import load_entry_point
from ado_gym.errors import ArtifactError, ConfigError
from ado_gym.policies.base import SELECTORS, USER_ONLY_KEYS
from ado_gym.policies.policy_file import has_description

#: The shipped card; the file it names lives beside it.
TRAINED = os.path.join(os.path.dirname(os.path.abspath(__file__)), "trained")
CARD = os.path.join(TRAINED, "learned.json")
#: The selectors a card may name, and the parameter their file is passed as.
PATH_PARAMS = {"supervised": "path", "ppo": "path", "dqn": "path", "carried": "state"}
#: Each kind's file name (SB3 policies are zips); a card of the first format names none.
WEIGHTS = {"supervised": "learned.npz", "carried": "learned.npz", "ppo": "learned.zip"}
WEIGHTS["dqn"] = WEIGHTS["ppo"]
#: The SB3 kinds: their file must carry a policy description (read without unpickling).
SB3_KINDS = ("ppo", "dqn")
_WHAT = "learned-selector card"
_REBUILD = (
    "reinstall ado-gym, or make it again with `ado-gym leaderboard` and copy "
    "OUT/learned/learned.* into ado_gym/policies/trained/"
)


def _field(doc: dict, key: str, kind, default=None):
    """``doc[key]`` checked to be of ``kind`` (``default`` if absent and given)."""
    if key not in doc and default is not None:
        return default
    return json_type(doc.get(key), key, kind, CARD, _WHAT, _REBUILD)


def card() -> dict:
    """The shipped card, checked against its file's SHA-256, with ``kind``, ``params``,
    ``env_kwargs`` and ``weights`` (the file's absolute path) filled in for a card of the
    first format.

    Raises:
        ArtifactError: the card or its file is missing, malformed or does not match.
    """
    doc = json_type(read_json(CARD, _WHAT, _REBUILD), "card", dict, CARD, _WHAT, _REBUILD)
    kind = _field(doc, "kind", str, "supervised")
    if kind not in PATH_PARAMS:
        raise ArtifactError(
            f"{CARD} names selector kind {kind[:40]!r}; a learned card names one of "
            f"{', '.join(PATH_PARAMS)}; {_REBUILD}"
        )
    first = "params" not in doc  # the first format: a supervised card
    name = _field(doc, "weights", str, WEIGHTS[kind])
    if os.path.basename(name) != name or name in ("", ".", ".."):
        raise ArtifactError(f"{CARD} names weights {name[:60]!r}, not a file beside it; {_REBUILD}")
    params = dict(_field(doc, "params", dict, {}))
    if set(params) & {*USER_ONLY_KEYS, PATH_PARAMS[kind]}:
        # trust=1 would let SB3 unpickle the file; the file is always the card's own
        raise ArtifactError(f"{CARD}: params may not set trust or the file; {_REBUILD}")
    if first:
        if kind != "supervised":
            raise ArtifactError(f"{CARD} names kind {kind!r} without params; {_REBUILD}")
        params["threshold"] = _field(doc, "threshold", (int, float))
    digest = _field(doc, "sha256", str)
    weights = os.path.join(os.path.dirname(CARD), name)
    if not os.path.isfile(weights):
        raise ArtifactError(f"the learned selector's file {weights} is missing; {_REBUILD}")
    with open(weights, "rb") as fh:
        if hashlib.sha256(fh.read()).hexdigest() != digest:
            raise ArtifactError(
                f"the learned selector's file {weights} does not match the SHA-256 of "
                f"its card {CARD}; {_REBUILD}"
            )
    if kind in SB3_KINDS and not has_description(weights):
        # without a description only SB3's unpickling loader could read it (a user's
        # ADO_GYM_TRUST_PICKLE=1 would allow that), and this file is not the user's
        raise ArtifactError(f"{weights} is not a described {kind} policy file; {_REBUILD}")
    # the first format's env_kwargs were the protocol's, not what the selector needs
    env_kwargs = {} if first else _field(doc, "env_kwargs", dict, {})
    return dict(doc, kind=kind, params=params, env_kwargs=env_kwargs, weights=weights)


def build(kind: str, params: dict, path: str):
    """The registered ``kind`` selector with ``params`` on its file ``path`` (passed as its
    ``PATH_PARAMS`` parameter): what a card describes, and what the board checks a file
    with before it ships it."""
    entry = SELECTORS[kind]
    factory = load_entry_point(entry.entry_point)
    return factory(**entry.bound, **params, **{PATH_PARAMS[kind]: path})


class LearnedSelector:
    """The shipped learned selector: the card's selector on the card's file, under the
    name ``learned``; every other attribute is the inner selector's.

    Args:
        threshold: the supervised selector's P(strands) below which a model counts as
            safe, in [0, 1]; default: the card's (tuned on the validation courses).
            Only a supervised ``learned`` has one.
        name: label in tables and logs.

    Raises:
        ConfigError: ``threshold`` for a ``learned`` that is not a supervised selector.
        ArtifactError: the card or its file (``card``).
    """

    def __init__(self, threshold: float | None = None, name: str = "learned") -> None:
        doc = card()
        params = dict(doc["params"])
        if threshold is not None:
            if doc["kind"] != "supervised":
                raise ConfigError(
                    f"learned is the board's {doc.get('learner', doc['kind'])} (a "
                    f"{doc['kind']} selector), which has no threshold; use plain 'learned'"
                )
            params["threshold"] = threshold
        try:
            inner = build(doc["kind"], params, doc["weights"])
        except TypeError as exc:  # a parameter the selector does not take
            raise ArtifactError(
                f"{CARD}: params do not fit {doc['kind']} ({exc}); {_REBUILD}"
            ) from exc
        self.inner = inner
        self.card = doc
        self.name = name

    def __getattr__(self, key: str):
        # only reached for attributes this object lacks: threshold, predict, path, ...
        if key == "inner":
            raise AttributeError(key)
        return getattr(self.inner, key)

    def reset(self, seed: int | None = None) -> None:
        self.inner.reset(seed)

    def select(self, obs: dict, info: dict):
        return self.inner.select(obs, info)

    def update(self, obs, action, reward, next_obs, info) -> None:
        self.inner.update(obs, action, reward, next_obs, info)

    def check_space(self, observation_space) -> None:
        """The inner selector's check (if it has one), its message naming the env
        kwargs the card says ``learned`` is driven with."""
        check = getattr(self.inner, "check_space", None)
        if check is None:
            return
        try:
            check(observation_space)
        except ConfigError as exc:
            needs = self.card["env_kwargs"]
            if not needs:
                raise
            python = ", ".join(f"{k}={v!r}" for k, v in needs.items())
            raise ConfigError(
                f"learned is driven with env kwargs {needs}: pass --env-kwargs "
                f"'{json.dumps(needs)}' to the command, gym.make(..., {python}) in Python; "
                f"{exc}"
            ) from exc
