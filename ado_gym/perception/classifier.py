"""Terrain soft-clustering: standardise -> PCA to 3 dims -> Gaussian mixture -> P(k | xi).

Fitting uses scikit-learn (offline, ``fit_classifier``); the runtime
(``TerrainGMM.predict_proba``) is plain numpy on the exported arrays, so a
shipped parameter file does not depend on the scikit-learn version and is
loaded without pickle.

Parameter file (``.npz``, written atomically, read with ``allow_pickle=False``):

- ``feature_mean``, ``feature_std``: (F,) standardisation of the raw features;
- ``pca_mean``: (F,), ``pca_components``: (D, F) (rows are principal axes);
- ``weights``: (K,), ``means``: (K, D), ``precisions_cholesky``: (K, D, D) of the
  full-covariance mixture (scikit-learn's convention: ``precision = L @ L.T``
  with ``L`` upper triangular), ``covariances``: (K, D, D) for inspection;
- ``feature_names``: (F,) unicode;
- ``__header__``: a JSON string with ``format``, ``version``, ``k``,
  ``n_components``, ``n_features`` and provenance.
"""

from __future__ import annotations

import dataclasses
import io
import json
import os
import types

import numpy as np

from ado_gym.artifacts import json_field, read_npz
from ado_gym.errors import ArtifactError
from ado_gym.io import atomic_write_bytes

#: Where the shipped parameters live.
PARAMS_DIR = os.path.join(os.path.dirname(__file__), "params")
#: The shipped classifier.
DEFAULT_PARAMS_PATH = os.path.join(PARAMS_DIR, "terrain_gmm.npz")
#: Told to the user whenever a parameter file cannot be used.
HOW_TO_REBUILD = "rebuild it with `ado-gym train-perception`"

FORMAT = "ado-gym-terrain-gmm"
FORMAT_VERSION = 1
_ARRAYS = (
    "feature_mean",
    "feature_std",
    "pca_mean",
    "pca_components",
    "weights",
    "means",
    "precisions_cholesky",
    "covariances",
    "feature_names",
)


#: A perception parameter file is missing, corrupt or inconsistent (the name is kept for
#: callers; it is the project's ``ArtifactError``).
PerceptionParamsError = ArtifactError


@dataclasses.dataclass(frozen=True, eq=False)
class TerrainGMM:
    """Runtime terrain classifier (numpy only).

    Attributes:
        feature_mean: (F,) mean of the raw training features.
        feature_std: (F,) their standard deviation (zeros replaced by 1).
        pca_mean: (F,) mean of the standardised features.
        pca_components: (D, F) principal axes.
        weights: (K,) mixture weights, summing to 1.
        means: (K, D) component means in PCA space.
        precisions_cholesky: (K, D, D) upper-triangular factors of the precisions.
        covariances: (K, D, D) component covariances.
        feature_names: (F,) names of the feature columns the classifier expects.
        header: JSON-friendly provenance (training command, seed, sizes, ...).
    """

    feature_mean: np.ndarray
    feature_std: np.ndarray
    pca_mean: np.ndarray
    pca_components: np.ndarray
    weights: np.ndarray
    means: np.ndarray
    precisions_cholesky: np.ndarray
    covariances: np.ndarray
    feature_names: tuple[str, ...]
    header: dict = dataclasses.field(default_factory=dict)

    def __post_init__(self) -> None:
        for name in _ARRAYS[:-1]:
            arr = np.array(getattr(self, name), dtype=np.float64)
            arr.setflags(write=False)
            object.__setattr__(self, name, arr)
        object.__setattr__(self, "feature_names", tuple(str(n) for n in self.feature_names))
        problems = _shape_problems(self)
        if problems:
            raise ValueError("inconsistent TerrainGMM: " + "; ".join(problems))
        # Log-normaliser of each component, computed once (it is the same for every patch).
        d = self.n_components
        diag = np.diagonal(self.precisions_cholesky, axis1=1, axis2=2)
        log_norm = np.log(self.weights) + np.log(diag).sum(axis=1) - 0.5 * d * np.log(2 * np.pi)
        object.__setattr__(self, "_log_norm", log_norm)

    @property
    def k(self) -> int:
        """Number of clusters K."""
        return int(self.weights.shape[0])

    @property
    def n_features(self) -> int:
        """Raw feature dimension F."""
        return int(self.feature_mean.shape[0])

    @property
    def n_components(self) -> int:
        """PCA dimension D."""
        return int(self.pca_components.shape[0])

    def project(self, features: np.ndarray) -> np.ndarray:
        """(P, F) raw features -> (P, D) PCA coordinates (float64)."""
        x = np.asarray(features, dtype=np.float64)
        if x.ndim != 2 or x.shape[1] != self.n_features:
            raise ValueError(f"features must be (P, {self.n_features}), got {x.shape}")
        return ((x - self.feature_mean) / self.feature_std - self.pca_mean) @ self.pca_components.T

    def log_joint(self, features: np.ndarray) -> np.ndarray:
        """(P, K) log p(xi, k) = log w_k + log N(z; mu_k, Sigma_k), z the PCA projection."""
        z = self.project(features)
        # y[p, k] = (z_p - mu_k) @ L_k: Mahalanobis distance is |y|^2 (scikit-learn's form).
        y = (
            np.einsum("pd,kde->pke", z, self.precisions_cholesky)
            - np.einsum("kd,kde->ke", self.means, self.precisions_cholesky)[None]
        )
        return self._log_norm[None] - 0.5 * np.einsum("pke,pke->pk", y, y)

    def predict_proba(self, features: np.ndarray) -> np.ndarray:
        """Responsibilities P(k | xi).

        Args:
            features: (P, F) raw features (``FEATURE_NAMES`` order of the encoder).

        Returns:
            (P, K) float64, rows sum to 1. An empty input gives (0, K).
        """
        lj = self.log_joint(features)
        lj -= lj.max(axis=1, keepdims=True)  # log-sum-exp shift: no overflow, no 0/0
        p = np.exp(lj)
        return p / p.sum(axis=1, keepdims=True)

    def predict(self, features: np.ndarray) -> np.ndarray:
        """(P,) most responsible cluster of each patch."""
        return np.argmax(self.log_joint(features), axis=1)

    # -- files ------------------------------------------------------------------------

    def to_bytes(self) -> bytes:
        """The ``.npz`` file contents (no pickled objects)."""
        header = dict(self.header)
        header.update(
            format=FORMAT,
            version=FORMAT_VERSION,
            k=self.k,
            n_components=self.n_components,
            n_features=self.n_features,
        )
        arrays = {name: getattr(self, name) for name in _ARRAYS[:-1]}
        arrays["feature_names"] = np.array(self.feature_names, dtype=np.str_)
        arrays["__header__"] = np.array(json.dumps(header, sort_keys=True))
        buf = io.BytesIO()
        np.savez_compressed(buf, **arrays)
        return buf.getvalue()

    def save(self, path: str | os.PathLike) -> None:
        """Write the parameter file (atomic)."""
        atomic_write_bytes(path, self.to_bytes())

    @classmethod
    def load(cls, path: str | os.PathLike = DEFAULT_PARAMS_PATH) -> TerrainGMM:
        """Read and validate a parameter file.

        Raises:
            PerceptionParamsError: the file is missing, unreadable, lacks an array,
                has arrays of inconsistent shapes or non-finite values; the message
                names the file and the command that rebuilds it.
        """
        path = os.fspath(path)
        what = "perception parameter file"
        data = read_npz(path, what, HOW_TO_REBUILD, required=(*_ARRAYS, "__header__"))
        header = json_field(data, "__header__", path, what, HOW_TO_REBUILD)
        arrays = {n: data[n] for n in _ARRAYS}
        if not isinstance(header, dict) or header.get("format") != FORMAT:
            raise PerceptionParamsError(
                f"perception parameter file {path} is not a {FORMAT} file; {HOW_TO_REBUILD}"
            )
        if header.get("version") != FORMAT_VERSION:
            raise PerceptionParamsError(
                f"perception parameter file {path} has format version "
                f"{header.get('version')!r}, this code reads {FORMAT_VERSION}; {HOW_TO_REBUILD}"
            )
        names = arrays.pop("feature_names")
        if names.dtype.kind != "U" or names.ndim != 1:
            raise PerceptionParamsError(
                f"perception parameter file {path}: feature_names must "
                f"be a 1-D string array; {HOW_TO_REBUILD}"
            )
        numeric = [n for n, a in arrays.items() if a.dtype.kind not in "fiu"]
        if numeric:
            raise PerceptionParamsError(
                f"perception parameter file {path}: non-numeric arrays "
                f"{', '.join(numeric)}; {HOW_TO_REBUILD}"
            )
        arrays = {n: a.astype(np.float64) for n, a in arrays.items()}
        probe = types.SimpleNamespace(feature_names=tuple(names.tolist()), **arrays)
        problems = _shape_problems(probe)
        if not problems and header.get("k") != probe.weights.shape[0]:
            problems = [f"header k={header.get('k')!r} but {probe.weights.shape[0]} weights"]
        if problems:
            raise PerceptionParamsError(
                f"perception parameter file {path} is inconsistent "
                f"({'; '.join(problems)}); {HOW_TO_REBUILD}"
            )
        return cls(feature_names=tuple(names.tolist()), header=header, **arrays)


def _shape_problems(m) -> list[str]:
    """What is wrong with a parameter set (a ``TerrainGMM`` or the same fields on any
    object, checked before construction); empty if nothing."""
    problems = []
    if np.ndim(m.pca_components) != 2:
        return [f"pca_components must be 2-D (D, F), got shape {np.shape(m.pca_components)}"]
    d, f = np.shape(m.pca_components)
    k = np.shape(m.weights)[0] if np.ndim(m.weights) == 1 else -1
    expect = {
        "feature_mean": (f,),
        "feature_std": (f,),
        "pca_mean": (f,),
        "weights": (k,),
        "means": (k, d),
        "precisions_cholesky": (k, d, d),
        "covariances": (k, d, d),
    }
    if k < 1:
        problems.append(f"weights must be 1-D (K,), got shape {np.shape(m.weights)}")
    for name, shape in expect.items():
        if np.shape(getattr(m, name)) != shape:
            problems.append(f"{name} has shape {np.shape(getattr(m, name))}, expected {shape}")
    if len(m.feature_names) != f:
        problems.append(f"{len(m.feature_names)} feature names for {f} features")
    if problems:
        return problems
    for name in _ARRAYS[:-1]:
        if not np.isfinite(getattr(m, name)).all():
            problems.append(f"{name} has non-finite values")
    if problems:
        return problems
    if (m.feature_std <= 0).any():
        problems.append("feature_std must be > 0")
    if (m.weights <= 0).any() or abs(float(np.sum(m.weights)) - 1.0) > 1e-6:
        problems.append("weights must be > 0 and sum to 1")
    diag = np.diagonal(m.precisions_cholesky, axis1=1, axis2=2)
    if (diag <= 0).any():
        problems.append("precisions_cholesky must have a positive diagonal")
    return problems


def fit_classifier(
    features: np.ndarray,
    k: int = 5,
    seed: int = 0,
    n_components: int = 3,
    feature_names: tuple[str, ...] | None = None,
    n_init: int = 4,
    max_iter: int = 500,
    header: dict | None = None,
):
    """Fit standardisation, PCA and a full-covariance Gaussian mixture (scikit-learn).

    Args:
        features: (N, F) raw training features.
        k: number of clusters K.
        seed: seeds the mixture's initialisation (PCA uses the exact full SVD).
        n_components: PCA dimension D (3, the paper's choice).
        feature_names: column names (default ``f0, f1, ...``).
        n_init: mixture restarts; the best likelihood wins (robust to a bad start).
        max_iter: EM iterations per restart.
        header: provenance stored in the classifier.

    Returns:
        ``(classifier, pca, gmm)``: the numpy ``TerrainGMM`` and the fitted
        scikit-learn objects (for checking the export against them).
    """
    from sklearn.decomposition import PCA
    from sklearn.mixture import GaussianMixture

    x = np.asarray(features, dtype=np.float64)
    if x.ndim != 2 or len(x) < max(10 * k, n_components + 1):
        raise ValueError(
            f"need (N >= {max(10 * k, n_components + 1)}, F) features to fit "
            f"K={k} clusters, got {x.shape}"
        )
    if not np.isfinite(x).all():
        raise ValueError("training features contain non-finite values")
    mean = x.mean(axis=0)
    std = x.std(axis=0)
    std = np.where(std > 1e-12, std, 1.0)  # a constant column carries no information
    xs = (x - mean) / std
    pca = PCA(n_components=n_components, svd_solver="full").fit(xs)
    z = pca.transform(xs)
    gmm = GaussianMixture(
        n_components=k,
        covariance_type="full",
        n_init=n_init,
        max_iter=max_iter,
        random_state=seed,
        reg_covar=1e-6,
    ).fit(z)
    names = (
        tuple(feature_names)
        if feature_names is not None
        else tuple(f"f{i}" for i in range(x.shape[1]))
    )
    info = dict(header or {})
    info.update(
        pca_explained_variance_ratio=[round(float(v), 6) for v in pca.explained_variance_ratio_],
        gmm_converged=bool(gmm.converged_),
        gmm_lower_bound=float(gmm.lower_bound_),
    )
    clf = TerrainGMM(
        feature_mean=mean,
        feature_std=std,
        pca_mean=pca.mean_,
        pca_components=pca.components_,
        weights=gmm.weights_,
        means=gmm.means_,
        precisions_cholesky=gmm.precisions_cholesky_,
        covariances=gmm.covariances_,
        feature_names=names,
        header=info,
    )
    return clf, pca, gmm
