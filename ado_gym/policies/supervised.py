"""A supervised selector: which model gets through, learned from labelled training episodes.

``fit_supervised`` reads fixed-model episodes (each drove one model from start to end) and
labels every decision step of model k's episode 1, "strands", when the episode ended in a
failure (stuck, rollover, off the map) and the decision lies within ``horizon_s`` of the
failure, else 0; a stuck episode's failure is the onset of its stall, whose decisions are
left out (``stranding_labels`` says why). One logistic regression per model then gives
P(model k strands within ``horizon_s`` | features), with features

    x = [terrain_ahead (K), terrain_now (K), speed (m/s)]   (d = 2K + 1)

taken from the observation before the decision. ``SupervisedSelector`` plays the cheapest
model predicted safe: the lowest index whose P(strands) is below a threshold (the model
library is ordered cheapest first, M1 < M2 < M3 in inference per cycle), else the model of
lowest P.

The fitted parameters are plain arrays (``save_supervised`` writes them as an ``.npz``
without pickle); a model that never stranded in the training data has intercept -inf, so
P = 0 everywhere, and one whose every step is labelled stranding has +inf, so P = 1.
"""

from __future__ import annotations

import io
import json
import math
import os

import numpy as np

from ado_gym.artifacts import check_array, read_npz
from ado_gym.config import check_number
from ado_gym.envs.observation import VEHICLE_FIELDS
from ado_gym.errors import ArtifactError, ConfigError
from ado_gym.io import atomic_write_bytes

__all__ = [
    "SupervisedSelector",
    "fit_supervised",
    "load_supervised",
    "save_supervised",
    "stranding_labels",
]

#: The layout ``save_supervised`` writes (``format``).
SUPERVISED_FORMAT = 1
#: Progress (m) below which the env counts a stretch of driving as no progress (its
#: ``stuck`` rule: less than 0.2 m in ``stuck_seconds``).
STALL_M = 0.2
#: Column of the speed (m/s) in the ``vehicle`` observation.
SPEED = VEHICLE_FIELDS.index("speed_mps")
#: Arrays of a fitted selector: coef (n, d), intercept (n,), features (d,), models (n,),
#: and per model the positive and negative label counts and the number of episodes.
PARAM_KEYS = ("coef", "intercept", "features", "models", "positives", "negatives", "episodes")
_WHAT = "supervised-selector file"
_REBUILD = "fit it again with fit_supervised and save_supervised"


def feature_names(k: int) -> list[str]:
    """Names of the d = 2k + 1 features for k terrain clusters."""
    return (
        [f"terrain_ahead[{i}]" for i in range(k)]
        + [f"terrain_now[{i}]" for i in range(k)]
        + [VEHICLE_FIELDS[SPEED]]
    )


def features(terrain_ahead, terrain_now, vehicle) -> np.ndarray:
    """(T, 2K + 1) feature rows from (T, K), (T, K) and (T, 8) arrays (or one row from
    (K,), (K,), (8,), as (1, 2K + 1))."""
    ahead = np.atleast_2d(np.asarray(terrain_ahead, np.float64))
    now = np.atleast_2d(np.asarray(terrain_now, np.float64))
    speed = np.atleast_2d(np.asarray(vehicle, np.float64))[:, SPEED : SPEED + 1]
    return np.concatenate([ahead, now, speed], axis=1)


def stranding_labels(arrays: dict, meta: dict, horizon_s: float, onset: bool = True) -> np.ndarray:
    """(T,) labels of one episode's decisions: 1 where the episode ended in a failure and
    the decision was taken within ``horizon_s`` (s) of the failure, 0 where not, and -1
    (not a training row) for the decisions of a stall.

    A decision is taken at the start of its step: at ``start_time_s`` for the first, at the
    previous step's ``time_s`` for the others (``time_s`` is recorded after each step).
    The failure is at the last ``time_s`` (``onset=False``, and always for rollover and
    off the map). With ``onset``, a ``stuck`` episode's failure is the stall's onset
    instead: the end of the first step after which the robot gains less than
    ``STALL_M`` more progress. The env declares stuck only after ``stuck_seconds``
    (10 s by default) without progress, longer than a usual horizon, so measured from the
    end every positive label would be a decision of the robot already at rest, and the
    fit would learn "slow strands" rather than where each model strands. The stall's
    decisions are labelled -1 then: they show no choice that could still get through.
    """
    from ado_gym.envs.ado_offroad import FAILURES  # the env module is heavy; only here

    time_s = np.asarray(arrays["time_s"], np.float64)
    outcome = (meta.get("metrics") or {}).get("outcome")
    if not isinstance(outcome, str):
        raise ConfigError(
            f"fit_supervised: the log of {meta.get('selector')!r} seed {meta.get('seed')} "
            "has no metrics.outcome; give logs of eval.batch.read_logs"
        )
    if outcome not in FAILURES or len(time_s) == 0:
        return np.zeros(len(time_s), np.int64)
    start = float(np.asarray(arrays.get("start_time_s", 0.0)))
    decided = np.concatenate([[start], time_s[:-1]])
    last = len(time_s) - 1  # the step the failure ends
    if onset and outcome == "stuck":
        progress = np.asarray(arrays["progress_m"], np.float64)
        last = int(np.argmax(progress >= progress[-1] - STALL_M))
    labels = (time_s[last] - decided <= horizon_s).astype(np.int64)
    labels[last + 1 :] = -1
    return labels


def _episode_model(arrays: dict, meta: dict) -> int:
    """The one model an episode drove, else a ConfigError naming the log."""
    used = np.unique(np.asarray(arrays["action"]))
    if len(used) == 1 and not 0 <= used[0] < len(arrays["model_names"]):
        raise ConfigError(
            f"fit_supervised: the log of {meta.get('selector')!r} seed {meta.get('seed')} "
            f"used model {int(used[0])} of a library of {len(arrays['model_names'])}"
        )
    if len(used) != 1:
        raise ConfigError(
            f"fit_supervised: the log of {meta.get('selector')!r} seed {meta.get('seed')} "
            f"used models {used.tolist()}; it learns from fixed-model episodes (fixed-mN)"
        )
    return int(used[0])


def fit_supervised(
    logs, horizon_s: float = 5.0, seed: int = 0, C: float = 1.0, onset: bool = True
) -> dict[str, np.ndarray]:
    """Fit one logistic regression of P(strands within ``horizon_s``) per model.

    Args:
        logs: (arrays, meta) pairs of ``eval.batch.read_logs``, each a fixed-model
            episode; every model of the library needs at least one.
        horizon_s: how close to a failure (s) a decision counts as stranding, > 0.
        seed: ``random_state`` of each regression.
        C: inverse L2 regularisation of scikit-learn's ``LogisticRegression``, > 0.
        onset: measure a stuck episode's horizon back from the stall's onset and leave
            the stall out (``stranding_labels``); False: from the episode's end, every
            decision a row.

    Returns:
        ``coef`` (n, d), ``intercept`` (n,), ``features`` (d,) names, ``models`` (n,)
        names, ``positives`` / ``negatives`` / ``episodes`` (n,) counts, ``horizon_s``,
        ``seed`` and ``onset`` (0-d): plain arrays, as ``save_supervised`` writes them.

    Raises:
        ConfigError: no logs, a log that switched models, logs of different libraries or
            terrain sizes, a model without episodes, or a bad ``horizon_s`` / ``C``.
    """
    from sklearn.linear_model import LogisticRegression

    horizon_s = check_number("fit_supervised parameter horizon_s", horizon_s, 0.0, low_open=True)
    C = check_number("fit_supervised parameter C", C, 0.0, low_open=True)
    seed = int(check_number("fit_supervised parameter seed", seed, 0, 2**32 - 1, integer=True))
    if not logs:
        raise ConfigError("fit_supervised: no logs; give fixed-model episodes of every model")
    models = [str(m) for m in logs[0][0]["model_names"]]
    k = int(np.asarray(logs[0][0]["terrain_now"]).shape[-1])
    rows: list[list[np.ndarray]] = [[] for _ in models]
    labels: list[list[np.ndarray]] = [[] for _ in models]
    for arrays, meta in logs:
        these = [str(m) for m in arrays["model_names"]]
        kk = int(np.asarray(arrays["terrain_now"]).shape[-1])
        if these != models or kk != k:
            raise ConfigError(
                f"fit_supervised: the log of {meta.get('selector')!r} seed {meta.get('seed')} "
                f"has models {these} and K = {kk}, the first log {models} and K = {k}"
            )
        if len(arrays["action"]) == 0:
            continue
        model = _episode_model(arrays, meta)
        y = stranding_labels(arrays, meta, horizon_s, onset)
        x = features(arrays["terrain_ahead"], arrays["terrain_now"], arrays["vehicle"])
        rows[model].append(x[y >= 0])
        labels[model].append(y[y >= 0])
    unseen = [m for m, r in zip(models, rows, strict=True) if not r]
    if unseen:
        raise ConfigError(
            f"fit_supervised: no episodes of {', '.join(unseen)}; record fixed-model "
            "episodes of every model of the library"
        )
    d = 2 * k + 1
    coef = np.zeros((len(models), d))
    intercept = np.zeros(len(models))
    pos = np.zeros(len(models), np.int64)
    neg = np.zeros(len(models), np.int64)
    for i in range(len(models)):
        x, y = np.concatenate(rows[i]), np.concatenate(labels[i])
        pos[i], neg[i] = int(y.sum()), int(len(y) - y.sum())
        if pos[i] == 0 or neg[i] == 0:  # one class: a constant P of 0 or 1
            intercept[i] = math.inf if neg[i] == 0 else -math.inf
            continue
        fit = LogisticRegression(C=C, random_state=seed, max_iter=1000).fit(x, y)
        coef[i], intercept[i] = fit.coef_[0], fit.intercept_[0]
    return {
        "coef": coef,
        "intercept": intercept,
        "features": np.asarray(feature_names(k)),
        "models": np.asarray(models),
        "positives": pos,
        "negatives": neg,
        "episodes": np.asarray([len(r) for r in rows], np.int64),
        "horizon_s": np.asarray(horizon_s),
        "seed": np.asarray(seed, np.int64),
        "onset": np.asarray(bool(onset)),
    }


def _checked(params: dict, path: str) -> dict[str, np.ndarray]:
    """``params`` if its arrays are consistent (shapes, kinds, no NaN), else ArtifactError."""
    missing = [key for key in PARAM_KEYS if key not in params]
    if missing:
        raise ArtifactError(f"{_WHAT} {path} lacks {', '.join(missing)}; {_REBUILD}")
    models = check_array(
        np.asarray(params["models"]), "models", path, _WHAT, _REBUILD, (None,), "U"
    )
    names = check_array(
        np.asarray(params["features"]), "features", path, _WHAT, _REBUILD, (None,), "U"
    )
    n, d = len(models), len(names)
    if n == 0 or d < 3 or d % 2 == 0:
        raise ArtifactError(
            f"{_WHAT} {path}: {n} models and {d} features; expected at least one model and "
            f"2K + 1 features; {_REBUILD}"
        )
    coef = check_array(np.asarray(params["coef"]), "coef", path, _WHAT, _REBUILD, (n, d))
    intercept = check_array(
        np.asarray(params["intercept"]), "intercept", path, _WHAT, _REBUILD, (n,), finite=False
    )
    if np.isnan(intercept).any():
        raise ArtifactError(f"{_WHAT} {path}: intercept has NaN values; {_REBUILD}")
    out = dict(params, models=models, features=names, coef=coef, intercept=intercept)
    for key in ("positives", "negatives", "episodes"):
        out[key] = check_array(
            np.asarray(params[key]), key, path, _WHAT, _REBUILD, (n,), "iu", low=0
        )
    return out


def save_supervised(path: str | os.PathLike, params: dict) -> None:
    """Write ``fit_supervised``'s arrays to ``path`` (.npz without pickle, atomic)."""
    path = os.fspath(path)
    arrays = _checked(params, path)
    buf = io.BytesIO()
    header = json.dumps({"format": SUPERVISED_FORMAT})
    np.savez_compressed(buf, __header__=np.asarray(header), **arrays)
    atomic_write_bytes(path, buf.getvalue())


def load_supervised(path: str | os.PathLike) -> dict[str, np.ndarray]:
    """The arrays ``save_supervised`` wrote, checked.

    Raises:
        ArtifactError: the file is missing, corrupt, of another format or inconsistent.
    """
    path = os.fspath(path)
    arrays = read_npz(path, _WHAT, _REBUILD, required=("__header__",) + PARAM_KEYS)
    try:
        header = json.loads(str(arrays.pop("__header__")))
    except ValueError:
        header = None
    if not isinstance(header, dict) or header.get("format") != SUPERVISED_FORMAT:
        raise ArtifactError(f"{_WHAT} {path} is not of format {SUPERVISED_FORMAT}; {_REBUILD}")
    return _checked(arrays, path)


class SupervisedSelector:
    """The cheapest model predicted to get through, from a ``save_supervised`` file.

    At each decision: the lowest model index (the library is cheapest first) whose
    predicted P(strands within the file's horizon) is below ``threshold``; if none is,
    the model of lowest P. Deterministic; it does not learn online.

    Args:
        path: the file ``save_supervised`` wrote.
        threshold: P(strands) below which a model counts as safe, in [0, 1] (0: always
            the model of lowest P; 1: the cheapest model that does not strand for sure).
        name: label in tables and logs.

    Raises:
        ConfigError: no path, or a bad threshold.
        ArtifactError: the file is missing, corrupt or inconsistent.
    """

    def __init__(
        self, path: str | None = None, threshold: float = 0.2, name: str = "supervised"
    ) -> None:
        if not isinstance(path, (str, os.PathLike)) or not os.fspath(path):
            raise ConfigError(
                f"supervised needs path=FILE.npz (written by save_supervised), got {path!r}"
            )
        self.threshold = check_number("supervised parameter threshold", threshold, 0.0, 1.0)
        self.name = str(name)
        self.path = os.fspath(path)
        params = load_supervised(self.path)
        self.coef, self.intercept = params["coef"], params["intercept"]
        self.models = [str(m) for m in params["models"]]
        self.k = (self.coef.shape[1] - 1) // 2

    def reset(self, seed: int | None = None) -> None:
        pass  # deterministic, nothing learned online

    def predict(self, obs: dict) -> np.ndarray:
        """(n,) P(model i strands within the horizon) in the observation ``obs``.

        Raises:
            ConfigError: ``obs`` lacks a key or has other sizes than the file's.
        """
        from scipy.special import expit

        sizes = {"terrain_ahead": self.k, "terrain_now": self.k, "vehicle": len(VEHICLE_FIELDS)}
        for key, size in sizes.items():
            if key not in obs:
                raise ConfigError(f"supervised: the observation has no {key!r}")
            got = np.asarray(obs[key]).size
            if got != size:
                raise ConfigError(
                    f"supervised: observation {key} has {got} values, the file {self.path} "
                    f"was fitted on {size}"
                )
        n = np.asarray(obs.get("active_model", np.zeros(len(self.models)))).shape[-1]
        if n != len(self.models):
            raise ConfigError(
                f"supervised: the env has {n} models, the file {self.path} was fitted on "
                f"{len(self.models)} ({', '.join(self.models)})"
            )
        x = features(obs["terrain_ahead"], obs["terrain_now"], obs["vehicle"])[0]
        return expit(self.coef @ x + self.intercept)

    def select(self, obs: dict, info: dict) -> int:
        p = self.predict(obs)
        safe = np.flatnonzero(p < self.threshold)
        return int(safe[0] if len(safe) else np.argmin(p))  # argmin: ties to the cheaper

    def update(self, obs, action, reward, next_obs, info) -> None:
        pass
