"""``ado-gym train-perception``: drive, capture, fit the terrain GMM, measure it, ship it.

The capture (``training.perception_capture``) records labelled patch features on a plan
of training and held-out drives; the GMM is fitted on the training patches, unsupervised;
its purity against the true classes is measured on the held-out frames only
(``training.perception_quality``); the parameters and their ``metadata.json`` are
installed as one folder.

Everything is seeded: course seeds, start poses and commands come from generators
derived from ``seed``; the mixture is initialised from ``seed``; PCA is an exact SVD.
The same seed gives the same parameters.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import math
import os
import time

import numpy as np

from ado_gym.config import check_number
from ado_gym.io import check_install_target, check_writable, install_folder
from ado_gym.perception.classifier import DEFAULT_PARAMS_PATH, fit_classifier
from ado_gym.perception.encoder import PatchEncoder, default_encoder
from ado_gym.training.perception_capture import Drive, PatchSet, collect_images
from ado_gym.training.perception_quality import cluster_class_table, frame_timing

#: Where ``ado-gym train-perception`` writes unless told otherwise (``--install``: the
#: package's shipped parameters).
DEFAULT_OUT = os.path.join("runs", "perception", "terrain_gmm.npz")
#: Default training-patch filter, Lab units (see ``train_perception``). On the
#: default data, 94 % of single-class patches (label share >= 0.9) stay below it
#: (rock, the most varied, 85 %), but only 17 % of class-border patches (median 13).
MAX_CHROMA_SPREAD = 3.0


def encoder_info(encoder: PatchEncoder) -> dict:
    """JSON-friendly description of an encoder, stored in the parameter header."""
    info = {"name": type(encoder).__name__, "patch_px": int(encoder.patch_px)}
    if dataclasses.is_dataclass(encoder):
        info.update(
            {
                f.name: getattr(encoder, f.name)
                for f in dataclasses.fields(encoder)
                if f.name != "feature_names"
            }
        )
    return info


def train_perception(
    out_path: str | os.PathLike,
    seed: int = 0,
    k: int = 5,
    frames_per_drive: int = 12,
    drives: list[Drive] | None = None,
    patches: PatchSet | None = None,
    encoder: PatchEncoder | None = None,
    max_chroma_spread: float = MAX_CHROMA_SPREAD,
    command: str | None = None,
    progress: bool = True,
) -> dict:
    """Collect images, fit the classifier on the training drives, measure it, write it.

    Args:
        out_path: parameter file to write (``DEFAULT_PARAMS_PATH`` replaces the shipped
            one). It and ``metadata.json`` next to it are installed as one unit
            (``io.install_folder``), so its folder must be new, empty or an earlier
            parameter folder.
        seed: seed of the capture plan and of the mixture initialisation.
        k: number of clusters K.
        frames_per_drive: frames per drive of the default plan.
        drives: capture plan (default ``plan_drives(seed, frames_per_drive)``); needs
            at least one ``train`` drive.
        patches: already collected patches (skips the driving; they must come from
            ``encoder``).
        encoder: patch encoder (default OpenCV).
        max_chroma_spread: fit only on training patches whose colour spread
            (``features.chroma_spread``, Lab units) is below this: patches on a
            class border are mixtures, and fitting them can make the mixture
            spend a component on "border" instead of on a terrain. Measured on
            the default data: without the filter held-out purity was 0.92 for
            mixture seed 0 but 0.78 for three of four other seeds (rock and
            stone dust merged); with it 0.96 for every seed tried. Label-free;
            ``inf`` disables it. Evaluation uses every patch.
        command: command line recorded in the metadata (default: the equivalent
            ``ado-gym train-perception`` call).
        progress: show progress bars.

    Returns:
        The metadata written to ``metadata.json``.
    """
    out_path = os.fspath(out_path)
    check_train_options(k, frames_per_drive, max_chroma_spread)
    check_writable(out_path, "--out")
    check_install_target(
        os.path.dirname(os.path.abspath(out_path)), (os.path.basename(out_path), "metadata.json")
    )
    encoder = encoder or default_encoder()
    start = time.perf_counter()
    if patches is None:
        patches = collect_images(
            drives, seed=seed, frames_per_drive=frames_per_drive, encoder=encoder, progress=progress
        )
    train, heldout = patches.split("train"), patches.split("heldout")
    if len(train) == 0:
        raise ValueError("the capture plan has no training patches")
    fit = train.select(train.chroma_spread < max_chroma_spread)
    if len(fit) == 0:
        raise ValueError(f"no training patch has chroma spread < {max_chroma_spread}")
    if command is None:  # the equivalent CLI call
        shipped = os.path.abspath(out_path) == os.path.abspath(DEFAULT_PARAMS_PATH)
        command = (
            "ado-gym train-perception"
            + (" --install" if shipped else f" --out {out_path}")
            + f" --seed {seed} --k {k} --frames-per-drive {frames_per_drive}"
        )
    header = {
        "command": command,
        "seed": int(seed),
        "encoder": encoder_info(encoder),
        "n_fit_patches": len(fit),
        "max_chroma_spread": float(max_chroma_spread),
    }
    clf, _, _ = fit_classifier(
        fit.features, k=k, seed=seed, feature_names=patches.feature_names, header=header
    )
    evaluation = heldout if len(heldout) else train
    table = cluster_class_table(clf, evaluation)
    table_clean = cluster_class_table(clf, evaluation, min_share=0.9)
    # The majority class per cluster is only a display name: the orchestrator uses
    # cluster indices, and nothing guarantees one class per cluster.
    clf = dataclasses.replace(clf, header={**clf.header, "cluster_class": table["cluster_class"]})
    params = clf.to_bytes()
    size = len(params)
    digest = hashlib.sha256(params).hexdigest()
    frames = {s: len(np.unique(patches.split(s).frame)) for s in ("train", "heldout")}
    meta = {
        "command": command,
        "seed": int(seed),
        "k": int(k),
        "params_file": os.path.basename(out_path),
        "params_bytes": int(size),
        "params_sha256": digest,
        "encoder": header["encoder"],
        "feature_names": list(patches.feature_names),
        "pca_explained_variance_ratio": clf.header["pca_explained_variance_ratio"],
        "gmm_converged": clf.header["gmm_converged"],
        "sizes": {
            "drives": {s: sum(d.split == s for d in patches.drives) for s in ("train", "heldout")},
            "frames": frames,
            "patches": {"train": len(train), "fit": len(fit), "heldout": len(heldout)},
        },
        "max_chroma_spread": float(max_chroma_spread),
        "evaluated_on": "heldout" if len(heldout) else "train",
        "cluster_vs_class": table,
        "cluster_vs_class_clean": table_clean,
        "timing": frame_timing(clf, evaluation),
        "drives": [dataclasses.asdict(d) for d in patches.drives],
        "train_seconds": round(time.perf_counter() - start, 1),
    }
    install_folder(
        os.path.dirname(os.path.abspath(out_path)),
        {
            os.path.basename(out_path): params,
            "metadata.json": (json.dumps(meta, indent=2) + "\n").encode(),
        },
    )
    return meta


def check_train_options(k, frames_per_drive, max_chroma_spread) -> None:
    """``train-perception``'s numbers, checked before ~30 s of capture.

    Raises:
        ConfigError: naming the option.
    """
    check_number("k", k, 1, integer=True)
    check_number("frames_per_drive", frames_per_drive, 1, integer=True)
    if max_chroma_spread != math.inf:  # inf: no filter
        check_number("max_chroma_spread", max_chroma_spread, 0.0, low_open=True)
