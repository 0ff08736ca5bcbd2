"""Training data, purity tables, determinism, and the quality of the shipped classifier."""

import hashlib
import json
import os

import numpy as np
import pytest

from ado_gym.perception.classifier import DEFAULT_PARAMS_PATH, TerrainGMM, fit_classifier
from ado_gym.perception.features import FEATURE_NAMES
from ado_gym.terrain.classes import CLASS_NAMES
from ado_gym.training.perception_capture import Drive, PatchSet, collect_images, plan_drives
from ado_gym.training.perception_quality import cluster_class_table, format_table
from ado_gym.training.train_perception import train_perception

#: Held-out purity the shipped classifier must reach on frames it never saw.
#: Measured: 0.964 on the 108 held-out frames of the training plan (metadata.json)
#: and 0.991 on this test's 17 frames. One cluster for everything would score the
#: largest class share (0.45 here, mostly rock), and a fit that merges two classes
#: into one cluster scored 0.74-0.78 in development (without the chroma-spread
#: filter). 0.9 leaves margin for the small sample while catching both failures.
MIN_PURITY = 0.9


def _synthetic_patches(features, labels):
    n = len(labels)
    return PatchSet(
        features=features.astype(np.float32),
        labels=labels.astype(np.int64),
        label_share=np.ones(n, np.float32),
        distance=np.ones(n, np.float32),
        chroma_spread=np.zeros(n, np.float32),
        frame=np.arange(n) // 10,
        drive=np.zeros(n, np.int64),
        drives=(Drive("flat", None, 0, "heldout", 1),),
        feature_names=tuple(f"c{i}" for i in range(features.shape[1])),
        encode_s=np.zeros((n + 9) // 10),
    )


def test_cluster_class_table_counts():
    rng = np.random.default_rng(0)
    centres = np.array([[0.0, 0, 0, 0], [20, 0, 0, 0], [0, 20, 0, 0], [0, 0, 20, 0]])
    labels = np.repeat(np.arange(4), 100)
    features = centres[labels] + rng.normal(0, 1, size=(400, 4))
    clf, _, _ = fit_classifier(features, k=4, seed=0)
    table = cluster_class_table(clf, _synthetic_patches(features, labels))
    assert table["purity"] == 1.0 and table["n_patches"] == 400
    assert sorted(table["class_best_cluster"][:4]) == [0, 1, 2, 3]
    assert table["class_best_cluster"][4] is None  # class 4 (rock) absent
    mixed = labels.copy()
    mixed[:50] = 4  # half of blob 0 is now "rock": its cluster is 50 % pure
    table = cluster_class_table(clf, _synthetic_patches(features, mixed))
    assert table["purity"] == pytest.approx(350 / 400)
    assert np.asarray(table["confusion"]).sum() == 400
    assert "purity 0.875" in format_table(table)
    with pytest.raises(ValueError, match="label share"):
        cluster_class_table(clf, _synthetic_patches(features, labels), min_share=2.0)


def test_plan_drives_is_seeded_and_split():
    a, b, c = plan_drives(0), plan_drives(0), plan_drives(1)
    assert a == b and a != c
    assert {d.split for d in a} == {"train", "heldout"}
    train_courses = {(d.course, d.course_seed) for d in a if d.split == "train"}
    held = [d for d in a if d.split == "heldout"]
    # held-out uniform and procedural courses are never trained on; testbed drives differ
    assert all(
        (d.course, d.course_seed) not in train_courses for d in held if d.course != "testbed"
    )
    assert {d.seed for d in held}.isdisjoint({d.seed for d in a if d.split == "train"})


TINY = [
    Drive("uniform:grass", 5, 1, "train", 3),
    Drive("uniform:sand", 6, 2, "train", 3),
    Drive("procedural", 7, 3, "heldout", 2),
]


def test_training_is_deterministic_and_writes_params_and_metadata(tmp_path):
    metas, gmms = [], []
    for run in ("a", "b"):
        out = tmp_path / run / "gmm.npz"
        metas.append(train_perception(out, seed=3, k=2, drives=TINY, progress=False))
        gmms.append(TerrainGMM.load(out))
        assert (tmp_path / run / "metadata.json").exists()
    a, b = gmms
    for name in (
        "feature_mean",
        "feature_std",
        "pca_components",
        "weights",
        "means",
        "precisions_cholesky",
    ):
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name))
    meta = json.loads((tmp_path / "a" / "metadata.json").read_text())
    assert (
        meta["seed"] == 3
        and meta["k"] == 2
        and meta["command"].startswith("ado-gym train-perception")
    )
    assert meta["sizes"]["frames"] == {"train": 6, "heldout": 2}
    assert meta["evaluated_on"] == "heldout"
    assert (
        meta["params_sha256"]
        == hashlib.sha256((tmp_path / "a" / "gmm.npz").read_bytes()).hexdigest()
    )
    assert np.asarray(meta["cluster_vs_class"]["confusion"]).shape == (2, 5)
    assert a.header["encoder"]["patch_px"] == 8 and a.feature_names == FEATURE_NAMES


def test_collected_patches_carry_true_labels():
    patches = collect_images(TINY[:2], progress=False)
    assert patches.n_frames == 6 and patches.features.shape[1] == len(FEATURE_NAMES)
    grass = patches.drive == 0
    assert (patches.labels[grass] == CLASS_NAMES.index("grass")).all()
    assert (patches.labels[~grass] == CLASS_NAMES.index("sand")).all()
    assert (patches.label_share == 1.0).all()  # one class per course
    assert (patches.distance > 0.2).all() and (patches.distance < 7).all()
    assert np.median(patches.chroma_spread) < 3  # no colour borders on one-class courses


def test_shipped_classifier_is_pure_on_held_out_frames():
    """Frames from courses, texture seeds and drives the shipped fit never saw."""
    clf = TerrainGMM.load(DEFAULT_PARAMS_PATH)
    drives = [
        Drive(f"uniform:{name}", 30_000 + c, 30_100 + c, "heldout", 2, 0.05)
        for c, name in enumerate(CLASS_NAMES)
    ]
    drives += [
        Drive("testbed", None, 30_200, "heldout", 4),
        Drive("procedural", 30_300, 30_301, "heldout", 3),
    ]
    patches = collect_images(drives, progress=False)
    table = cluster_class_table(clf, patches)
    assert table["purity"] > MIN_PURITY, format_table(table)
    # on the one-class courses, each class goes mostly to its own, distinct cluster
    one_class = cluster_class_table(clf, patches.select(patches.drive < len(CLASS_NAMES)))
    assert len(set(one_class["class_best_cluster"])) == len(CLASS_NAMES), format_table(one_class)
    assert min(one_class["class_best_share"]) > 0.8, format_table(one_class)


def test_shipped_metadata_describes_the_shipped_file():
    path = os.path.join(os.path.dirname(DEFAULT_PARAMS_PATH), "metadata.json")
    meta = json.loads(open(path).read())
    with open(DEFAULT_PARAMS_PATH, "rb") as fh:
        assert meta["params_sha256"] == hashlib.sha256(fh.read()).hexdigest()
    assert meta["seed"] == 0 and meta["k"] == 5 and meta["params_bytes"] < 200_000
    assert meta["cluster_vs_class"]["purity"] > MIN_PURITY
    assert meta["timing"]["features_plus_classify_ms_per_frame"] < 2.0


def test_cli_parses_and_runs(monkeypatch, capsys, tmp_path):
    from ado_gym.cli import build_parser, main
    from ado_gym.training import perception_capture
    from ado_gym.training import train_perception as train

    args = build_parser().parse_args(["train-perception"])
    assert args.frames_per_drive == 12 and args.max_chroma_spread == train.MAX_CHROMA_SPREAD
    # Run on the tiny plan: the CLI path is exercised without 40 s of driving.
    monkeypatch.setattr(perception_capture, "plan_drives", lambda seed, frames: TINY)
    assert (
        main(["train-perception", "--seed", "2", "--k", "2", "--out", str(tmp_path / "g.npz")]) == 0
    )
    assert "purity" in capsys.readouterr().out
    meta = json.loads((tmp_path / "metadata.json").read_text())
    assert meta["seed"] == 2 and meta["command"].startswith("ado-gym train-perception --seed 2")
