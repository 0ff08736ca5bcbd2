"""Numpy GMM runtime vs scikit-learn, pickle-free files, clear errors on bad files."""

import io
import json
import os
import zipfile

import numpy as np
import pytest

from ado_gym.perception.classifier import (
    DEFAULT_PARAMS_PATH,
    PerceptionParamsError,
    TerrainGMM,
    fit_classifier,
)


def blobs(n=600, f=6, seed=0):
    """Four well-separated Gaussian blobs in f dims: (n, f) features and (n,) blob ids."""
    rng = np.random.default_rng(seed)
    centres = rng.normal(0.0, 5.0, size=(4, f))
    scales = rng.uniform(0.5, 3.0, size=f)  # unequal column scales: standardisation matters
    ids = rng.integers(0, 4, size=n)
    return (centres[ids] + rng.normal(0.0, 1.0, size=(n, f))) * scales + 10.0, ids


@pytest.fixture(scope="module")
def fitted():
    x, _ = blobs()
    return (x,) + fit_classifier(x, k=4, seed=0, feature_names=[f"c{i}" for i in range(6)])


def test_numpy_predict_proba_matches_sklearn(fitted):
    x, clf, pca, gmm = fitted
    test, _ = blobs(n=300, seed=1)
    # Borderline points too, where responsibilities are not all 0 or 1.
    test = np.concatenate([test, 0.5 * (test[:150] + test[150:])])
    xs = (test - clf.feature_mean) / clf.feature_std
    expected = gmm.predict_proba(pca.transform(xs))
    got = clf.predict_proba(test)
    assert got.shape == (450, 4)
    np.testing.assert_allclose(got, expected, rtol=0, atol=1e-6)
    np.testing.assert_allclose(got.sum(axis=1), 1.0, atol=1e-12)
    assert ((got > 0.01) & (got < 0.99)).any()  # the comparison covered soft assignments
    np.testing.assert_array_equal(clf.predict(test), gmm.predict(pca.transform(xs)))
    np.testing.assert_allclose(clf.project(test), pca.transform(xs), atol=1e-9)
    assert clf.predict_proba(np.zeros((0, 6))).shape == (0, 4)


def test_far_outliers_stay_finite(fitted):
    _, clf, _, _ = fitted
    p = clf.predict_proba(np.full((2, 6), 1e6))
    assert np.isfinite(p).all() and np.allclose(p.sum(axis=1), 1.0)


def test_save_load_round_trip_without_pickle(fitted, tmp_path):
    _, clf, _, _ = fitted
    path = tmp_path / "gmm.npz"
    clf.save(path)
    with np.load(path, allow_pickle=False) as data:  # nothing in the file needs pickle
        assert all(data[name].dtype != object for name in data.files)
        header = json.loads(str(data["__header__"]))
    assert header["k"] == 4 and header["n_components"] == 3 and header["n_features"] == 6
    back = TerrainGMM.load(path)
    for name in (
        "feature_mean",
        "feature_std",
        "pca_mean",
        "pca_components",
        "weights",
        "means",
        "precisions_cholesky",
        "covariances",
    ):
        np.testing.assert_array_equal(getattr(back, name), getattr(clf, name))
    assert back.feature_names == clf.feature_names and back.k == 4
    x, _ = blobs(n=50, seed=3)
    np.testing.assert_array_equal(back.predict_proba(x), clf.predict_proba(x))
    assert not list(tmp_path.glob(".tmp-*"))  # atomic write left no temp file


def _rewrite(src, dst, **changes):
    """Copy an npz, replacing (value) or dropping (None) entries."""
    with np.load(src, allow_pickle=False) as data:
        arrays = {k: data[k] for k in data.files}
    for key, value in changes.items():
        if value is None:
            arrays.pop(key)
        else:
            arrays[key] = value
    buf = io.BytesIO()
    np.savez(buf, **arrays)
    dst.write_bytes(buf.getvalue())


def test_bad_parameter_files_raise_clear_errors(fitted, tmp_path):
    _, clf, _, _ = fitted
    good = tmp_path / "good.npz"
    clf.save(good)
    header = json.loads(str(np.load(good)["__header__"]))

    def expect(path, fragment):
        with pytest.raises(PerceptionParamsError) as info:
            TerrainGMM.load(path)
        message = str(info.value)
        assert str(path) in message and "ado-gym train-perception" in message
        assert fragment in message, message

    expect(tmp_path / "missing.npz", "missing")
    garbage = tmp_path / "garbage.npz"
    garbage.write_bytes(b"not a zip file at all")
    expect(garbage, "corrupt")
    truncated = tmp_path / "truncated.npz"
    truncated.write_bytes(good.read_bytes()[:200])
    expect(truncated, "corrupt")
    cases = {
        "no_means": ({"means": None}, "lacks means"),
        "wrong_shape": ({"means": np.zeros((4, 2))}, "means has shape (4, 2)"),
        "nan": ({"weights": np.array([0.25, np.nan, 0.25, 0.25])}, "non-finite"),
        "bad_weights": ({"weights": np.array([0.5, 0.5, 0.5, 0.5])}, "sum to 1"),
        "names": ({"feature_names": np.array(["a", "b"])}, "2 feature names"),
        "format": (
            {"__header__": np.array(json.dumps({**header, "format": "x"}))},
            "not a ado-gym-terrain-gmm",
        ),
        "version": (
            {"__header__": np.array(json.dumps({**header, "version": 99}))},
            "format version 99",
        ),
        "k": ({"__header__": np.array(json.dumps({**header, "k": 3}))}, "header k=3"),
    }
    for name, (changes, fragment) in cases.items():
        path = tmp_path / f"{name}.npz"
        _rewrite(good, path, **changes)
        expect(path, fragment)
    pickled = tmp_path / "pickled.npz"
    _rewrite(good, pickled, weights=np.array([object()], dtype=object))
    expect(pickled, "corrupt")


def test_fit_refuses_too_little_or_bad_data():
    with pytest.raises(ValueError, match="need"):
        fit_classifier(np.zeros((10, 6)), k=5)
    x, _ = blobs()
    x[3, 2] = np.nan
    with pytest.raises(ValueError, match="non-finite"):
        fit_classifier(x, k=4)


def test_shipped_params_load_and_are_small():
    clf = TerrainGMM.load(DEFAULT_PARAMS_PATH)
    assert clf.k == 5 and clf.n_components == 3
    assert zipfile.is_zipfile(DEFAULT_PARAMS_PATH)
    assert os.path.getsize(DEFAULT_PARAMS_PATH) < 200_000
