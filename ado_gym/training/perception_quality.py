"""How well the perception classifier's clusters match the terrain classes, and how fast
it runs: the measurements ``ado-gym train-perception`` writes to ``metadata.json``."""

from __future__ import annotations

import os
import platform
import time

import numpy as np

from ado_gym.perception.classifier import TerrainGMM
from ado_gym.terrain.classes import CLASS_NAMES, N_CLASSES
from ado_gym.training.perception_capture import PatchSet


def cluster_class_table(classifier: TerrainGMM, patches: PatchSet, min_share: float = 0.0) -> dict:
    """How well the clusters match the true terrain classes.

    Args:
        classifier: the fitted classifier.
        patches: labelled patches (held-out ones, to measure generalisation).
        min_share: use only patches whose majority label covers at least this share
            of their ground pixels (e.g. 0.9 leaves out class borders).

    Returns:
        JSON-friendly dict: ``confusion`` (K x C counts of hard assignments,
        rows clusters, columns classes in ``CLASS_NAMES`` order),
        ``soft_confusion`` (same, summed responsibilities), ``purity`` (share of
        patches in their cluster's majority class), ``soft_purity``,
        ``cluster_class`` (majority class name per cluster), ``cluster_purity``,
        ``cluster_share`` (share of patches per cluster), ``class_best_cluster``
        and ``class_best_share`` (per class: the cluster most of its patches go
        to, and that share), ``n_patches`` and ``min_share``.
    """
    sel = patches.select(patches.label_share >= min_share)
    if len(sel) == 0:
        raise ValueError(f"no patch has label share >= {min_share}")
    k = classifier.k
    probs = classifier.predict_proba(sel.features)
    hard = probs.argmax(axis=1)
    confusion = np.zeros((k, N_CLASSES), dtype=np.int64)
    np.add.at(confusion, (hard, sel.labels), 1)
    soft = np.zeros((k, N_CLASSES))
    for c in range(N_CLASSES):
        soft[:, c] = probs[sel.labels == c].sum(axis=0)
    n = len(sel)
    per_cluster = confusion.sum(axis=1)
    per_class = confusion.sum(axis=0)
    with np.errstate(invalid="ignore", divide="ignore"):
        cluster_purity = np.where(per_cluster > 0, confusion.max(axis=1) / per_cluster, np.nan)
        best_share = np.where(per_class > 0, confusion.max(axis=0) / per_class, np.nan)
    return {
        "n_patches": int(n),
        "min_share": float(min_share),
        "classes": list(CLASS_NAMES),
        "confusion": confusion.tolist(),
        "soft_confusion": np.round(soft, 3).tolist(),
        "purity": round(float(confusion.max(axis=1).sum() / n), 4),
        "soft_purity": round(float(soft.max(axis=1).sum() / n), 4),
        "cluster_class": [
            CLASS_NAMES[int(c)] if per_cluster[i] else None
            for i, c in enumerate(confusion.argmax(axis=1))
        ],
        "cluster_purity": [None if np.isnan(v) else round(float(v), 4) for v in cluster_purity],
        "cluster_share": np.round(per_cluster / n, 4).tolist(),
        "class_best_cluster": [
            int(c) if per_class[j] else None for j, c in enumerate(confusion.argmax(axis=0))
        ],
        "class_best_share": [None if np.isnan(v) else round(float(v), 4) for v in best_share],
    }


def format_table(table: dict) -> str:
    """The confusion matrix of ``cluster_class_table`` as aligned text."""
    names = table["classes"]
    head = "cluster  " + " ".join(f"{n[:10]:>10s}" for n in names) + "   purity  majority"
    lines = [head]
    for i, row in enumerate(table["confusion"]):
        purity = table["cluster_purity"][i]
        lines.append(
            f"{i:7d}  "
            + " ".join(f"{v:10d}" for v in row)
            + f"   {'-' if purity is None else f'{purity:.3f}':>6s}  "
            + f"{table['cluster_class'][i] or '-'}"
        )
    lines.append(
        f"purity {table['purity']:.3f} (soft {table['soft_purity']:.3f}) over "
        f"{table['n_patches']} patches"
    )
    return "\n".join(lines)


def frame_timing(classifier: TerrainGMM, patches: PatchSet) -> dict:
    """Median per-frame encoder and classifier wall time, ms (this machine)."""
    classify = []
    for f in np.unique(patches.frame):
        feats = patches.features[patches.frame == f]
        classifier.predict_proba(feats)  # warm caches: time the steady state
        start = time.perf_counter()
        classifier.predict_proba(feats)
        classify.append(time.perf_counter() - start)
    enc = np.median(patches.encode_s) * 1e3
    cls = float(np.median(classify)) * 1e3 if classify else float("nan")
    return {
        "features_ms_per_frame": round(float(enc), 3),
        "classify_ms_per_frame": round(cls, 3),
        "features_plus_classify_ms_per_frame": round(float(enc) + cls, 3),
        "patches_per_frame": round(len(patches) / max(1, len(np.unique(patches.frame))), 1),
        "cpu": platform.processor() or platform.machine(),
        "cpu_count": os.cpu_count(),
    }
