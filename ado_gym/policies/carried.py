"""Bandits whose statistics carry across episodes, saved to and loaded from a file.

The bandits of ``policies.bandits`` learn within an episode: ``reset`` forgets. On a world
where the wrong model strands the robot a failure ends the episode, so a bandit that
forgets can never learn which model gets through. ``CarriedSelector`` wraps one of them
and keeps its statistics from episode to episode: trained on training-split episodes,
saved with ``save_state``, and evaluated frozen (``learn=0``) or still learning.

A state file is an ``.npz`` without pickle: the inner bandit's learned arrays (those its
``reset`` and ``_allocate`` create, e.g. ``counts`` and ``sums``, LinUCB's ``A_inv`` and
``b``), its number of models ``n`` (-1 while not yet known) and a JSON ``__header__``
naming the inner spec and its parameters, so a file is only ever loaded into the same
bandit.
"""

from __future__ import annotations

import inspect
import io
import json
import os

import numpy as np

from ado_gym.artifacts import check_array, json_field, read_npz
from ado_gym.config import check_number
from ado_gym.errors import ArtifactError, ConfigError
from ado_gym.io import atomic_write_bytes
from ado_gym.policies.base import make_selector

__all__ = ["CARRIABLE", "CarriedSelector"]

#: The selectors ``CarriedSelector`` can wrap (the learning ones of ``policies.bandits``).
CARRIABLE = ("random", "egreedy", "ucb1", "thompson", "linucb", "linucb-ahead", "hedge")
#: The state file layout ``save_state`` writes.
STATE_FORMAT = 1
#: Attributes of a bandit that are neither hyperparameters nor learned statistics.
_NOT_STATE = ("rng", "_n_given")
_WHAT = "carried-selector state"
_REBUILD = "write it again with CarriedSelector.save_state after its training episodes"


def _hyperparameters(inner) -> dict:
    """{name: value} of the constructor parameters the bandit keeps as attributes (not n)."""
    names = inspect.signature(type(inner)).parameters
    return {k: getattr(inner, k) for k in names if k != "n" and k in vars(inner)}


def _identity(inner) -> dict:
    """What a state file must match: the bandit's name and hyperparameters (JSON-able)."""
    params = {k: v if isinstance(v, bool) else float(v) for k, v in _hyperparameters(inner).items()}
    return {"selector": inner.name, "params": params}


def _state_keys(inner) -> list[str]:
    """The learned attributes: every attribute but the rng, the given n and the
    hyperparameters (arrays, or None for LinUCB's lazily sized ones), ``n`` first."""
    skip = set(_NOT_STATE) | set(_hyperparameters(inner)) | {"n"}
    return ["n"] + sorted(k for k in vars(inner) if k not in skip)


class CarriedSelector:
    """A bandit of ``policies.bandits`` whose statistics survive ``reset``.

    The first ``reset(seed)`` resets the inner bandit (unless a state was loaded); later
    resets only reseed its rng, so counts, sums and weights accumulate over episodes.

    Args:
        inner: spec of the wrapped bandit, one of ``CARRIABLE`` and its parameters
            (``"thompson:prior_var=2,noise_var=3"``). Within a ``carried:`` spec the inner
            takes at most one (``carried:inner=ucb1:c=2,learn=0``): commas separate the
            carried selector's own parameters.
        state: a file written by ``save_state`` to start from; refused if it was saved
            for another inner bandit or other parameters.
        learn: 1 to keep learning in ``update``, 0 to freeze the statistics.
        name: label in tables and logs (default ``carried-<inner name>``).

    Raises:
        ConfigError: an inner that is not a carriable bandit, a bad ``learn`` or ``name``.
        ArtifactError: a state file that is missing, corrupt or for another bandit.
    """

    def __init__(
        self,
        inner: str = "ucb1",
        state: str | None = None,
        learn: bool = True,
        name: str | None = None,
    ) -> None:
        if not isinstance(inner, str) or inner.partition(":")[0] not in CARRIABLE:
            raise ConfigError(
                f"carried parameter inner must be one of {', '.join(CARRIABLE)}, got {inner!r}"
            )
        if name is not None and not isinstance(name, str):
            raise ConfigError(f"carried parameter name must be a string, got {name!r}")
        if state is not None and not isinstance(state, (str, os.PathLike)):
            raise ConfigError(f"carried parameter state must be a file path, got {state!r}")
        if not isinstance(learn, bool):
            learn = bool(check_number("carried parameter learn", learn, 0, 1, integer=True))
        self.inner_spec = inner
        self.inner = make_selector(inner)
        self.learn = learn
        self.name = name or f"carried-{self.inner.name}"
        self._started = False
        #: The state file loaded (``eval.batch.selector_identity`` hashes it), or None.
        self.path: str | None = None
        if state is not None:
            self.load_state(state)

    # -- the Selector protocol ------------------------------------------------------------

    def reset(self, seed: int | None = None) -> None:
        if self._started:
            self.inner.rng = np.random.default_rng(seed)  # the statistics stay
        else:
            self.inner.reset(seed)
            self._started = True

    def select(self, obs: dict, info: dict):
        return self.inner.select(obs, info)

    def update(self, obs, action, reward, next_obs, info) -> None:
        if self.learn:
            self.inner.update(obs, action, reward, next_obs, info)

    # -- the state file -------------------------------------------------------------------

    def state(self) -> dict[str, np.ndarray]:
        """{attribute: array} of the inner bandit's learned statistics; ``n`` is -1 while
        the number of models is unknown, and lazily sized arrays not yet made are absent."""
        out = {}
        for key in _state_keys(self.inner):
            value = getattr(self.inner, key)
            if key == "n":
                out["n"] = np.asarray(-1 if value is None else value, np.int64)
            elif value is not None:
                out[key] = np.array(value, copy=True)
        return out

    def save_state(self, path: str | os.PathLike) -> None:
        """Write the learned statistics and the inner spec to ``path`` (.npz, atomic)."""
        header = {
            "format": STATE_FORMAT,
            "inner": self.inner_spec,
            **_identity(self.inner),
        }
        buf = io.BytesIO()
        np.savez_compressed(buf, __header__=np.asarray(json.dumps(header)), **self.state())
        atomic_write_bytes(path, buf.getvalue())

    def load_state(self, path: str | os.PathLike) -> None:
        """Replace the inner bandit's statistics by those saved in ``path``.

        Raises:
            ArtifactError: the file is missing or corrupt, was saved for another inner
                bandit or other parameters, or holds arrays of the wrong names or shapes.
        """
        path = os.fspath(path)
        arrays = read_npz(path, _WHAT, _REBUILD, required=("__header__", "n"))
        header = json_field(arrays, "__header__", path, _WHAT, _REBUILD)
        if not isinstance(header, dict) or header.get("format") != STATE_FORMAT:
            raise ArtifactError(f"{_WHAT} {path} is not of format {STATE_FORMAT}; {_REBUILD}")
        mine = _identity(self.inner)
        theirs = {"selector": header.get("selector"), "params": header.get("params")}
        if theirs != mine:
            raise ArtifactError(
                f"{_WHAT} {path} was saved for inner {header.get('inner')!r} "
                f"({json.dumps(theirs, sort_keys=True)}), this selector wraps "
                f"{self.inner_spec!r} ({json.dumps(mine, sort_keys=True)}); "
                "load it into the same inner bandit"
            )
        self.inner = self._restored(path, arrays)
        self._started = True
        self.path = path

    def _restored(self, path: str, arrays: dict[str, np.ndarray]):
        """A new inner bandit holding the statistics of ``arrays``, each checked against what
        its ``_allocate`` makes for the saved n (lazily sized ones: n rows, one common width).
        Built aside, so that a refused file leaves this selector as it was."""
        inner = make_selector(self.inner_spec)
        n = int(check_array(arrays["n"], "n", path, _WHAT, _REBUILD, shape=(), kind="iu", low=-1))
        given = inner._n_given
        if n == 0 or (given is not None and n != given):
            want = "at least 1" if given is None else str(given)
            raise ArtifactError(f"{_WHAT} {path}: n is {n}, expected {want} (or -1); {_REBUILD}")
        if n > 0:
            inner.n = n
            inner._allocate()
        keys = _state_keys(inner)  # after _allocate: the arrays it makes for this n
        unknown = sorted(set(arrays) - set(keys) - {"__header__"})
        if unknown:
            raise ArtifactError(
                f"{_WHAT} {path} holds {', '.join(unknown)}, which {inner.name} does not "
                f"learn for n = {n}; {_REBUILD}"
            )
        lazy_widths = set()
        for key in keys[1:]:
            fresh = getattr(inner, key)
            if key not in arrays:
                if fresh is not None:
                    raise ArtifactError(f"{_WHAT} {path} lacks {key}; {_REBUILD}")
                continue
            if isinstance(fresh, np.ndarray):
                a = check_array(
                    arrays[key], key, path, _WHAT, _REBUILD, fresh.shape, fresh.dtype.kind
                )
            else:
                a = check_array(arrays[key], key, path, _WHAT, _REBUILD, kind="f")
                if n < 0 or a.ndim < 2 or a.shape[0] != n:
                    raise ArtifactError(
                        f"{_WHAT} {path}: {key} has shape {a.shape}, expected n = {n} rows "
                        f"of a context; {_REBUILD}"
                    )
                lazy_widths.update(a.shape[1:])
            setattr(inner, key, a.astype(a.dtype if fresh is None else fresh.dtype))
        if len(lazy_widths) > 1:
            raise ArtifactError(
                f"{_WHAT} {path}: the context arrays disagree on their width "
                f"({sorted(lazy_widths)}); {_REBUILD}"
            )
        return inner
