"""The capture plan and the capture of ``ado-gym train-perception``: labelled patches.

The crawler drives ``Explorer`` commands on each planned course and captures a frame
every ``capture_interval_s`` of simulated time. Every kept patch is stored with its
features and the TRUE class of the ground it sees (the majority label of its ground
pixels, found through the depth image and ``Course.label_at``). The labels never reach
the fit, which is unsupervised; they only measure how well the clusters match terrain
classes (``training.perception_quality``).

Splits: training drives use one-class ``uniform`` courses (so each class is well
represented), procedural courses and the testbed; held-out drives use uniform courses
with other texture seeds and slopes, a procedural course not used in training and other
drives on the testbed.

Course seeds, start poses and commands come from generators derived from the plan's
``seed``: the same seed gives the same patches.
"""

from __future__ import annotations

import dataclasses
import time

import numpy as np
from tqdm import tqdm

from ado_gym.config import CameraConfig
from ado_gym.perception.encoder import PatchEncoder, default_encoder
from ado_gym.perception.features import chroma_spread, ground_mask
from ado_gym.perception.projection import patch_ground_points
from ado_gym.sim.world import World
from ado_gym.terrain.classes import CLASS_NAMES, N_CLASSES
from ado_gym.terrain.courses import make_course, uniform
from ado_gym.training.explore import Explorer

#: Course seeds of held-out uniform and procedural courses are offset by this.
HELDOUT_SEED_BASE = 10_000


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
