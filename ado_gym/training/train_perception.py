"""``ado-gym train-perception``: drive, capture, fit the terrain GMM, measure it, ship it.

Data: the crawler drives ``Explorer`` commands on each planned course and
captures a frame every ``capture_interval_s`` of simulated time. Every kept
patch is stored with its features and the TRUE class of the ground it sees
(the majority label of its ground pixels, found through the depth image and
``Course.label_at``). The labels never reach the fit, which is unsupervised;
they only measure how well the clusters match terrain classes.

Splits: training drives use one-class ``uniform`` courses (so each class is
well represented), procedural courses and the testbed; held-out drives use
uniform courses with other texture seeds and slopes, a procedural course not
used in training and other drives on the testbed. Purity is measured on the
held-out frames only.

Everything is seeded: course seeds, start poses and commands come from
generators derived from ``seed``; the mixture is initialised from ``seed``;
PCA is an exact SVD. The same seed gives the same parameters.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import math
import os
import platform
import time

import numpy as np
from tqdm import tqdm

from ado_gym.config import CameraConfig, check_number
from ado_gym.io import check_install_target, check_writable, install_folder
from ado_gym.perception.classifier import DEFAULT_PARAMS_PATH, TerrainGMM, fit_classifier
from ado_gym.perception.encoder import PatchEncoder, default_encoder
from ado_gym.perception.features import chroma_spread, ground_mask
from ado_gym.perception.projection import patch_ground_points
from ado_gym.sim.world import World
from ado_gym.terrain.classes import CLASS_NAMES, N_CLASSES
from ado_gym.terrain.courses import make_course, uniform
from ado_gym.training.explore import Explorer

#: Where ``ado-gym train-perception`` writes unless told otherwise (``--install``: the
#: package's shipped parameters).
DEFAULT_OUT = os.path.join("runs", "perception", "terrain_gmm.npz")
#: Course seeds of held-out uniform and procedural courses are offset by this.
HELDOUT_SEED_BASE = 10_000
#: Default training-patch filter, Lab units (see ``train_perception``). On the
#: default data, 94 % of single-class patches (label share >= 0.9) stay below it
#: (rock, the most varied, 85 %), but only 17 % of class-border patches (median 13).
MAX_CHROMA_SPREAD = 3.0


@dataclasses.dataclass(frozen=True)
class Drive:
    """One capture run.

    Attributes:
        course: a ``make_course`` name, or ``uniform:<class name>``.
        course_seed: the course's seed (procedural layout; uniform texture noise).
        seed: seed of the start pose and the exploratory commands.
        split: ``"train"`` or ``"heldout"``.
        frames: frames to capture.
        slope_rad: uphill slope along +x of a uniform course, rad.
    """

    course: str
    course_seed: int | None
    seed: int
    split: str
    frames: int
    slope_rad: float = 0.0

    def build_course(self):
        """The ``Course`` this drive runs on."""

        if self.course.startswith("uniform:"):
            return uniform(
                self.course.split(":", 1)[1],
                slope_rad=self.slope_rad,
                seed=int(self.course_seed or 0),
            )
        return make_course(self.course, seed=self.course_seed)


def plan_drives(seed: int = 0, frames_per_drive: int = 12) -> list[Drive]:
    """The default capture plan: 19 training and 9 held-out drives.

    Training: two drives on a uniform course per class (flat and gently
    sloped), two on each of three procedural courses, three on the testbed.
    Held-out: one drive per class on uniform courses with new texture seeds,
    two on an unseen procedural course, two more on the testbed.
    """
    n = int(frames_per_drive)
    base = 1000 * int(seed)
    drives = []
    for c, name in enumerate(CLASS_NAMES):
        for r, slope in enumerate((0.0, 0.12)):
            drives.append(
                Drive(f"uniform:{name}", base + 10 * c + r, base + 10 * c + r, "train", n, slope)
            )
    for p in range(3):
        for r in range(2):
            drives.append(Drive("procedural", base + p, base + 100 + 10 * p + r, "train", n))
    for r in range(3):
        drives.append(Drive("testbed", None, base + 200 + r, "train", n))
    for c, name in enumerate(CLASS_NAMES):
        drives.append(
            Drive(
                f"uniform:{name}", HELDOUT_SEED_BASE + base + c, base + 300 + c, "heldout", n, 0.06
            )
        )
    for r in range(2):
        drives.append(Drive("procedural", HELDOUT_SEED_BASE + base, base + 400 + r, "heldout", n))
    for r in range(2):
        drives.append(Drive("testbed", None, base + 500 + r, "heldout", n))
    return drives


@dataclasses.dataclass(frozen=True, eq=False)
class PatchSet:
    """Patches captured on a list of drives.

    Attributes:
        features: (N, F) float32 encoder features.
        labels: (N,) int64 true class id of the ground the patch sees (majority of
            its ground pixels inside the course).
        label_share: (N,) float32 share of those pixels that carry the majority label
            (below 1 on class borders).
        distance: (N,) float32 mean camera-to-ground distance of the patch, m.
        chroma_spread: (N,) float32 colour spread inside the patch, Lab units
            (``features.chroma_spread``; large on class borders).
        frame: (N,) int64 running frame index over the whole collection.
        drive: (N,) int64 index into ``drives``.
        drives: the drives.
        feature_names: names of the feature columns.
        encode_s: (n_frames,) wall time the encoder took per captured frame, s.
    """

    features: np.ndarray
    labels: np.ndarray
    label_share: np.ndarray
    distance: np.ndarray
    chroma_spread: np.ndarray
    frame: np.ndarray
    drive: np.ndarray
    drives: tuple[Drive, ...]
    feature_names: tuple[str, ...]
    encode_s: np.ndarray

    def __len__(self) -> int:
        return len(self.labels)

    @property
    def n_frames(self) -> int:
        """Frames captured (including frames that kept no patch)."""
        return len(self.encode_s)

    def split(self, name: str) -> PatchSet:
        """The patches of the drives with ``split == name``."""
        ids = [i for i, d in enumerate(self.drives) if d.split == name]
        return self.select(np.isin(self.drive, ids))

    def select(self, mask: np.ndarray) -> PatchSet:
        """A subset of the patches (``encode_s`` is kept whole)."""
        return dataclasses.replace(
            self,
            features=self.features[mask],
            labels=self.labels[mask],
            label_share=self.label_share[mask],
            distance=self.distance[mask],
            chroma_spread=self.chroma_spread[mask],
            frame=self.frame[mask],
            drive=self.drive[mask],
        )


def label_patches(
    frame, pixels: np.ndarray, patch_px: int, course, far: float
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """True class of the ground each patch sees.

    Args:
        frame: a ``Frame``. pixels: (P, 2) patch centres. patch_px: patch side, px.
        course: the course the frame was captured on. far: camera far plane, m.

    Returns:
        labels: (P,) int64 majority class id of the patch's ground pixels inside
            the course (-1 if none is inside).
        share: (P,) float32 share of the majority class among those pixels.
        distance: (P,) float32 mean camera distance of the pixels, m (nan if none).
    """
    p = len(pixels)
    points, patch, dist = patch_ground_points(frame, pixels, patch_px, far)
    inside = course.contains(points[:, :2])
    patch, dist = patch[inside], dist[inside]
    cls = np.asarray(course.label_at(points[inside, :2]), dtype=np.int64)
    counts = np.bincount(patch * N_CLASSES + cls, minlength=p * N_CLASSES).reshape(p, N_CLASSES)
    total = counts.sum(axis=1)
    labels = np.where(total > 0, counts.argmax(axis=1), -1)
    share = counts.max(axis=1) / np.maximum(total, 1)
    mean_dist = np.bincount(patch, weights=dist, minlength=p) / np.where(total > 0, total, np.nan)
    return labels, share.astype(np.float32), mean_dist.astype(np.float32)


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


def _start_pose(
    course, rng: np.random.Generator, uniform_course: bool
) -> tuple[float, float, float]:
    """A random start: anywhere 1.5 m inside the edge, or on the route heading along it."""
    xmin, xmax, ymin, ymax = course.extent
    if uniform_course or rng.random() < 0.5:
        return (
            float(rng.uniform(xmin + 1.5, xmax - 1.5)),
            float(rng.uniform(ymin + 1.5, ymax - 1.5)),
            float(rng.uniform(-np.pi, np.pi)),
        )
    wp = course.waypoints
    i = int(rng.integers(0, max(1, len(wp) - 1)))
    d = wp[min(i + 1, len(wp) - 1)] - wp[max(min(i, len(wp) - 2), 0)]
    return float(wp[i, 0]), float(wp[i, 1]), float(np.arctan2(d[1], d[0]) + rng.normal(0, 0.4))


def collect_images(
    drives: list[Drive] | None = None,
    seed: int = 0,
    frames_per_drive: int = 12,
    capture_interval_s: float = 0.5,
    encoder: PatchEncoder | None = None,
    camera=None,
    progress: bool = True,
) -> PatchSet:
    """Drive the simulator, capture frames and record labelled patch features.

    Args:
        drives: capture plan (default ``plan_drives(seed, frames_per_drive)``).
        seed: seed of the default plan.
        frames_per_drive: frames per drive of the default plan.
        capture_interval_s: simulated seconds of driving between captures.
        encoder: patch encoder (default OpenCV).
        camera: ``CameraConfig`` (default: the package's).
        progress: show a tqdm bar (frames).

    Returns:
        The patches of all drives. A drive ends early if the vehicle rolls over
        or leaves the map.
    """

    drives = list(drives if drives is not None else plan_drives(seed, frames_per_drive))
    if not drives:
        raise ValueError("no drives to collect")
    encoder = encoder or default_encoder()
    camera = camera or CameraConfig()
    cols: dict[str, list] = {
        k: [] for k in ("features", "labels", "share", "dist", "chroma", "frame", "drive")
    }
    encode_s: list[float] = []
    bar = tqdm(
        total=sum(d.frames for d in drives),
        desc="perception frames",
        unit="frame",
        disable=not progress,
    )
    world = None
    try:
        for di, drive in enumerate(drives):
            course = drive.build_course()
            rng = np.random.default_rng(drive.seed)
            pose = _start_pose(course, rng, drive.course.startswith("uniform:"))
            if world is None:
                world = World(course, camera=camera)
            world.reset(course=course, pose=pose)
            period = world.sim_config.control_period
            explorer = Explorer(course, rng, period)
            steps = max(1, int(round(capture_interval_s / period)))
            for shot in range(drive.frames):
                for _ in range(steps):
                    world.apply(*explorer(world.state()))
                    world.simulate(period)
                if world.rolled_over() or world.out_of_map(margin=0.3):
                    bar.update(drive.frames - shot)  # the frames this drive will not take
                    break
                frame = world.capture()
                start = time.perf_counter()
                valid = ground_mask(frame.depth, camera.far)
                feats, pixels = encoder.encode(frame.rgb, valid)
                encode_s.append(time.perf_counter() - start)
                spread = chroma_spread(frame.rgb, valid, pixels, encoder.patch_px)
                labels, share, dist = label_patches(
                    frame, pixels, encoder.patch_px, course, camera.far
                )
                keep = labels >= 0
                cols["features"].append(feats[keep])
                cols["labels"].append(labels[keep])
                cols["share"].append(share[keep])
                cols["dist"].append(dist[keep])
                cols["chroma"].append(spread[keep])
                cols["frame"].append(np.full(int(keep.sum()), len(encode_s) - 1))
                cols["drive"].append(np.full(int(keep.sum()), di))
                bar.update(1)
    finally:
        bar.close()
        if world is not None:
            world.close()
    if not cols["features"]:
        raise RuntimeError("no frame was captured; check the drives")
    return PatchSet(
        features=np.concatenate(cols["features"]).astype(np.float32),
        labels=np.concatenate(cols["labels"]).astype(np.int64),
        label_share=np.concatenate(cols["share"]).astype(np.float32),
        distance=np.concatenate(cols["dist"]).astype(np.float32),
        chroma_spread=np.concatenate(cols["chroma"]).astype(np.float32),
        frame=np.concatenate(cols["frame"]).astype(np.int64),
        drive=np.concatenate(cols["drive"]).astype(np.int64),
        drives=tuple(drives),
        feature_names=tuple(encoder.feature_names),
        encode_s=np.asarray(encode_s),
    )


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


def _timing(classifier: TerrainGMM, patches: PatchSet) -> dict:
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
        "timing": _timing(clf, evaluation),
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
