"""The model competence map: EMAs of each model's counterfactual error, globally and per cluster.

From the paper, for model i with new residual error e_i, learning rate eta, and
terrain responsibilities P(k | xi) recorded at the start of the window:

- ``E_i <- (1 - eta) E_i + eta e_i``, ``V_i <- (1 - eta) V_i + eta (e_i - E_i)^2``
- ``E_ik <- (1 - eta P_k) E_ik + eta P_k e_i``,
  ``V_ik <- (1 - eta P_k) V_ik + eta P_k (e_i - E_ik)^2``
- ``C_i``: average inference cost.

As in the paper's equations, V uses the freshly updated E. Documented choices
the paper leaves open:

- Before a model has any error estimate, E_i = V_i = 0 (nothing is known, so
  cost decides and the cheapest model goes first; counterfactual replay fills
  in every model within a few cycles).
- The first estimate of an entry is taken as is (E = e, V = 0) instead of being
  blended with the arbitrary initial value. A cluster entry gets it only from a
  window with P_k >= ``FIRST_RESPONSIBILITY`` (0.5), and is not updated before:
  otherwise the near-uniform P(k | xi) of the first windows (ground not yet seen)
  would copy their start-up errors into every cluster.
- A cluster never observed for a model (cumulative weight ``W_ik`` below
  ``min_weight``) has no estimate of its own: ``estimates()`` returns that
  model's global E_i, V_i there, so the proactive score falls back to the
  reactive one on unknown terrain.
- C_i is the inference latency as a fraction of the control period
  (dimensionless, so the paper's gamma grid 0..1 trades it against errors of
  about 0.1-1), averaged with the same eta.
"""

from __future__ import annotations

import io
import json
import os

import numpy as np

from ado_gym.artifacts import check_array, json_field, read_npz
from ado_gym.config import check_number
from ado_gym.errors import ArtifactError
from ado_gym.io import atomic_write_bytes

#: Responsibility a window needs to give a cluster its first estimate.
FIRST_RESPONSIBILITY = 0.5
#: Competence maps shipped with the package, by name (``competence_prior=NAME``); each
#: file's making is recorded in priors/metadata.json.
SHIPPED_PRIORS = {"hazards-train": "hazards-train.npz"}
#: Told to the user whenever a saved map cannot be used.
HOW_TO_REBUILD = (
    f"name a shipped prior ({', '.join(SHIPPED_PRIORS)}) or save a new map with the env "
    "option save_competence=PATH (or CompetenceMap.save)"
)
_ARRAYS = ("E", "V", "C", "count", "E_k", "V_k", "W_k")


def prior_path(spec: str) -> str:
    """The file of a competence prior: a shipped prior's name (``SHIPPED_PRIORS``) or a
    path, returned as given."""
    if spec in SHIPPED_PRIORS:
        return os.path.join(os.path.dirname(__file__), "priors", SHIPPED_PRIORS[spec])
    return spec


#: Most terrain clusters a map may have: the perception pipelines make 5; the per-cluster
#: arrays are allocated up front, so a crafted count (10**9) would take gigabytes.
MAX_CLUSTERS = 1024


class CompetenceMap:
    """E, V (n_models), C (n_models), E_k, V_k (n_models, K).

    Args:
        model_names: names of the library's models, in action order.
        n_clusters: K, number of terrain clusters.
        eta: learning rate in (0, 1].
        min_weight: cumulative responsibility below which a cluster entry is unknown.
    """

    def __init__(
        self, model_names, n_clusters: int, eta: float = 0.05, min_weight: float = 0.5
    ) -> None:
        eta = check_number("eta", eta, 0.0, 1.0, low_open=True)
        n_clusters = check_number("n_clusters", n_clusters, 1, MAX_CLUSTERS, integer=True)
        min_weight = check_number("min_weight", min_weight, 0.0)
        self.model_names = tuple(model_names)
        self.n = len(self.model_names)
        self.k = int(n_clusters)
        self.eta = float(eta)
        self.min_weight = float(min_weight)
        self.E = np.zeros(self.n)
        self.V = np.zeros(self.n)
        self.C = np.zeros(self.n)
        self.count = np.zeros(self.n, dtype=np.int64)
        self.E_k = np.zeros((self.n, self.k))
        self.V_k = np.zeros((self.n, self.k))
        self.W_k = np.zeros((self.n, self.k))  # cumulative responsibility seen per entry

    def update_error(self, i: int, e: float, p: np.ndarray) -> None:
        """Fold model ``i``'s residual error ``e`` in, with responsibilities ``p`` (K,)."""
        p = np.asarray(p, dtype=np.float64)
        if p.shape != (self.k,):
            raise ValueError(f"responsibilities must have shape ({self.k},), got {p.shape}")
        # the global entry is a cluster of responsibility 1 whose weight counts its updates
        E, V, _ = fold_error(self.E[i], self.V[i], float(self.count[i]), e, 1.0, self.eta)
        self.E[i], self.V[i] = E, V
        self.count[i] += 1
        self.E_k[i], self.V_k[i], self.W_k[i] = fold_error(
            self.E_k[i], self.V_k[i], self.W_k[i], e, p, self.eta
        )

    def update_cost(self, i: int, cost: float) -> None:
        """Fold in model ``i``'s inference cost (fraction of the control period)."""
        self.C[i] = fold_cost(self.C[i], cost, self.eta)

    def estimates(self) -> tuple[np.ndarray, np.ndarray]:
        """(E_k, V_k) with unknown entries replaced by the model's global E_i, V_i."""
        return fallback_estimates(self.E, self.V, self.E_k, self.V_k, self.W_k, self.min_weight)

    # -- persistence ----------------------------------------------------------------------

    def save(self, path: str) -> None:
        """Write the map as ``.npz`` (no pickle), atomically."""
        header = {
            "model_names": list(self.model_names),
            "n_clusters": self.k,
            "eta": self.eta,
            "min_weight": self.min_weight,
        }
        buf = io.BytesIO()
        np.savez_compressed(
            buf,
            E=self.E,
            V=self.V,
            C=self.C,
            count=self.count,
            E_k=self.E_k,
            V_k=self.V_k,
            W_k=self.W_k,
            header=np.array(json.dumps(header)),
        )
        atomic_write_bytes(path, buf.getvalue())

    @classmethod
    def load(cls, path: str, model_names=None, n_clusters: int | None = None) -> CompetenceMap:
        """Read a saved map; checks it was made for this library and K when given.

        Raises:
            ArtifactError: missing or unreadable file, wrong shapes, NaN or negative
                entries, or made for another library or K.
        """
        what, fix = "competence map", HOW_TO_REBUILD
        data = read_npz(path, what, fix, required=(*_ARRAYS, "header"))
        header = json_field(data, "header", path, what, fix)
        if (
            not isinstance(header, dict)
            or not isinstance(header.get("model_names"), list)
            or (not all(isinstance(m, str) for m in header["model_names"]))
        ):
            raise ArtifactError(f"{what} {path}: header needs model_names (a list of names); {fix}")
        names = tuple(header["model_names"])
        in_file = {"error": ArtifactError, "where": f"{what} {path}: ", "fix": fix}
        k = check_number(
            "header n_clusters", header.get("n_clusters"), 1, MAX_CLUSTERS, integer=True, **in_file
        )
        eta = check_number("header eta", header.get("eta"), 0, 1, **in_file)
        min_weight = check_number("header min_weight", header.get("min_weight"), 0, **in_file)
        if eta == 0:
            raise ArtifactError(f"{what} {path}: header eta must be > 0; {fix}")
        if model_names is not None and tuple(model_names) != names:
            raise ArtifactError(
                f"competence map {path} was made for models {list(names)}, "
                f"not {list(model_names)}; use a map saved by this library"
            )
        if n_clusters is not None and k != n_clusters:
            raise ArtifactError(
                f"competence map {path} has K={k} clusters, this run uses "
                f"K={n_clusters}; use a map saved with K={n_clusters}"
            )
        n = len(names)
        out = cls(names, k, eta, min_weight)
        for key in _ARRAYS:
            shape = (n, k) if key.endswith("_k") else (n,)
            kind = "iu" if key == "count" else "f"
            a = check_array(data[key], key, path, what, fix, shape, kind, low=0)
            setattr(out, key, a.astype(np.int64 if key == "count" else np.float64))
        return out

    def copy(self, eta: float | None = None) -> CompetenceMap:
        """A copy of the map; ``eta`` replaces its learning rate (None: keep it)."""
        out = CompetenceMap(
            self.model_names, self.k, self.eta if eta is None else eta, self.min_weight
        )
        for k in ("E", "V", "C", "count", "E_k", "V_k", "W_k"):
            setattr(out, k, getattr(self, k).copy())
        return out


def fold_error(E, V, W, e, p, eta: float):
    """One update of competence entries by a new residual error: the paper's EMAs.

    Elementwise over broadcastable arrays (scalars too), so ``CompetenceMap`` (one model's
    row) and the log-replay env (many entries and what-if starting states at once) run
    the same arithmetic. An entry with cumulative weight ``W`` = 0 has no estimate yet:
    it takes ``e`` as is (E = e, V = 0) from an update with ``p >= FIRST_RESPONSIBILITY``
    and is left alone by the others. A known entry moves with weight ``a = eta p``:
    ``E <- (1 - a) E + a e``, ``V <- (1 - a) V + a (e - E)^2`` (the new E).

    Args:
        E, V, W: estimates, variances and cumulative responsibilities of the entries.
        e: the residual error. p: responsibility of each entry (1 for a global entry).
        eta: learning rate in (0, 1].

    Returns:
        (E, V, W) after the update, float64 arrays of the broadcast shape.
    """
    seen = np.asarray(W) > 0
    # A cluster's first value comes only from a window that is mostly that cluster:
    # P(k | xi) is uniform before the semantic map has seen the ground, and soft
    # responsibilities never reach 0, so "p > 0" imprinted the start-up transient of
    # the first window on every cluster (measured: M2's E_k off by 0.09 on average).
    first = ~seen & (p >= FIRST_RESPONSIBILITY)
    a = eta * p
    E_new = np.where(first, e, np.where(seen, (1 - a) * E + a * e, E))
    V_new = np.where(first, 0.0, np.where(seen, (1 - a) * V + a * (e - E_new) ** 2, V))
    return E_new, V_new, W + np.where(seen | first, p, 0.0)


def fold_cost(C, cost, eta: float):
    """One update of inference costs C by a new ``cost`` (fraction of the control period):
    the first (C = 0) is taken as is, later ones averaged with ``eta``. Elementwise."""
    return np.where(C == 0, cost, (1 - eta) * C + eta * cost)


def fallback_estimates(E, V, E_k, V_k, W_k, min_weight: float):
    """(E_k, V_k) with the entries of weight below ``min_weight`` replaced by the model's
    global E, V: (n,) and (n, K) arrays (leading batch dimensions allowed)."""
    both = with_fallback(np.stack([E_k, V_k]), np.stack([E, V]), W_k, min_weight)
    return both[0], both[1]


def with_fallback(values_k, values, W_k, min_weight: float):
    """Per-cluster ``values_k`` (..., n, K) with the entries whose weight ``W_k`` (n, K)
    is below ``min_weight`` replaced by the model's global ``values`` (..., n)."""
    return np.where(W_k >= min_weight, values_k, values[..., None])
