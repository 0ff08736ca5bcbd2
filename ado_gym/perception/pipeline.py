"""Terrain context for the orchestrator: camera perception and its privileged counterpart.

``Perception`` is the paper's visual-semantic pipeline: every camera frame is
encoded into per-patch features, soft-clustered into P(k | xi) and projected
through the depth image into a world-fixed ``SemanticMap``. The orchestrator
then reads

- ``now(xy)``: the responsibilities at the robot's position, the visual
  context recorded at the start of an evaluation window (the paper's
  per-cluster error update), and
- ``ahead(points)``: the mean responsibilities along the planner's nominal
  trajectory, the paper's ``xi_future`` for the predictive score ``J_i``.

The camera looks ahead, so the ground under the robot was mapped a few frames
before the robot reached it; right after ``reset`` nothing is known and both
return the uniform distribution.

``PrivilegedPerception`` has the same interface but reads the course's true
class labels (one-hot, K = 5): an upper bound on what perception can deliver,
and a cheap stand-in for training.
"""

from __future__ import annotations

import time
from typing import Protocol, runtime_checkable

import numpy as np

from ado_gym.config import CameraConfig
from ado_gym.perception.classifier import DEFAULT_PARAMS_PATH, HOW_TO_REBUILD, TerrainGMM
from ado_gym.perception.encoder import PatchEncoder, default_encoder
from ado_gym.perception.features import ground_mask
from ado_gym.perception.projection import patch_ground_points
from ado_gym.perception.semantic_map import SemanticMap
from ado_gym.sim.camera import Frame
from ado_gym.terrain.classes import N_CLASSES
from ado_gym.terrain.course import Course

Extent = tuple[float, float, float, float]


@runtime_checkable
class TerrainContext(Protocol):
    """What the orchestrator reads: K-cluster responsibilities now and ahead.

    Attributes:
        k: number of clusters K.
        last_update_s: wall time the last ``update`` took, s (for cost accounting).
    """

    k: int
    last_update_s: float

    def reset(self, course_extent: Extent, course: Course | None = None) -> None:
        """Forget the map; start a new episode on the area ``course_extent``."""
        ...

    def update(self, frame: Frame) -> None:
        """Take in one camera frame."""
        ...

    def now(self, xy: np.ndarray) -> np.ndarray:
        """(K,) responsibilities at world point ``xy`` (2,)."""
        ...

    def ahead(self, xy_points: np.ndarray) -> np.ndarray:
        """(K,) mean responsibilities over world points (N, 2)."""
        ...


def _as_point(xy: np.ndarray) -> np.ndarray:
    xy = np.asarray(xy, dtype=np.float64).ravel()
    if xy.shape[0] < 2:
        raise ValueError(f"xy must hold at least (x, y), got {xy.shape}")
    return xy[:2]


def _as_points(xy_points: np.ndarray) -> np.ndarray:
    pts = np.asarray(xy_points, dtype=np.float64)
    if pts.ndim != 2 or pts.shape[1] < 2:
        raise ValueError(f"xy_points must be (N, 2) (extra columns ignored), got {pts.shape}")
    return pts[:, :2]


class Perception:
    """Camera -> encoder -> GMM responsibilities -> semantic map.

    Args:
        classifier: the fitted classifier (default: loaded from ``params_path``).
        encoder: the patch encoder the classifier was fitted on (default OpenCV).
        params_path: parameter file read when ``classifier`` is None (default:
            the shipped ``params/terrain_gmm.npz``).
        resolution: semantic map cell side, m.
        far: the camera's far plane, m (depth at or beyond 99 % of it is sky).
        range_scale_m: a point at camera distance r gets weight
            ``1 / (1 + (r / range_scale_m)^2)``: distant patches are small,
            aliased and more sensitive to pose error, so the nearer views the
            robot gets on approach dominate the map.
        max_count: ``SemanticMap`` confidence cap.
        extent: optional map area; otherwise given by ``reset``.

    Attributes:
        k: number of clusters K.
        last_update_s: wall time of the last ``update``, s (0 before the first).
        total_update_s: summed wall time of all updates since ``reset``, s.
        n_updates: frames taken in since ``reset``.
        last_patches: patches classified in the last update.
        map: the ``SemanticMap`` (None before ``reset``).

    Raises:
        PerceptionParamsError: the parameter file is missing or unusable.
        ValueError: the classifier was fitted on different features or patches.
    """

    def __init__(
        self,
        classifier: TerrainGMM | None = None,
        encoder: PatchEncoder | None = None,
        params_path: str | None = None,
        resolution: float = 0.1,
        far: float = CameraConfig().far,
        range_scale_m: float = 2.0,
        max_count: float = 20.0,
        extent: Extent | None = None,
    ) -> None:
        self.classifier = (
            classifier
            if classifier is not None
            else TerrainGMM.load(params_path or DEFAULT_PARAMS_PATH)
        )
        self.encoder = encoder if encoder is not None else default_encoder()
        names = tuple(self.encoder.feature_names)
        if names != self.classifier.feature_names:
            raise ValueError(
                f"classifier expects features {self.classifier.feature_names}, "
                f"the encoder gives {names}; {HOW_TO_REBUILD} for this encoder"
            )
        fitted = self.classifier.header.get("encoder")
        fitted_px = fitted.get("patch_px") if isinstance(fitted, dict) else None
        if fitted_px is not None and fitted_px != self.encoder.patch_px:
            raise ValueError(
                f"classifier was fitted on {fitted_px}-pixel patches, the encoder "
                f"uses {self.encoder.patch_px}; {HOW_TO_REBUILD} for this encoder"
            )
        if not range_scale_m > 0:
            raise ValueError(f"range_scale_m must be > 0, got {range_scale_m}")
        self.k = self.classifier.k
        self.resolution = float(resolution)
        self.far = float(far)
        self.range_scale_m = float(range_scale_m)
        self.max_count = float(max_count)
        self.map: SemanticMap | None = None
        self.last_update_s = 0.0
        self.total_update_s = 0.0
        self.n_updates = 0
        self.last_patches = 0
        if extent is not None:
            self.reset(extent)

    def reset(self, course_extent: Extent, course: Course | None = None) -> None:
        """Start a new, empty map over ``course_extent`` (xmin, xmax, ymin, ymax), m.

        ``course`` is accepted for interface parity with ``PrivilegedPerception``
        and ignored: the camera pipeline never reads the true labels.
        """
        self.map = SemanticMap(course_extent, self.resolution, self.k, self.max_count)
        self.last_update_s = 0.0
        self.total_update_s = 0.0
        self.n_updates = 0
        self.last_patches = 0

    def get_state(self) -> dict:
        """The semantic map's state and the update counters (the map must exist)."""
        return {
            "map": self._require_map().get_state(),
            "counters": (self.last_update_s, self.total_update_s, self.n_updates),
            "last_patches": self.last_patches,
        }

    def set_state(self, state: dict) -> None:
        """Back to a ``get_state`` reading taken in this episode (same map grid)."""
        self._require_map().set_state(state["map"])
        self.last_update_s, self.total_update_s, self.n_updates = state["counters"]
        self.last_patches = state["last_patches"]

    def _require_map(self) -> SemanticMap:
        if self.map is None:
            raise RuntimeError("Perception has no map yet; call reset(course.extent) first")
        return self.map

    def classify(self, frame: Frame) -> tuple[np.ndarray, np.ndarray]:
        """Responsibilities of one frame's ground patches, without touching the map.

        Returns:
            probs: (P, K) P(k | xi) per patch.
            pixels: (P, 2) patch centres ``(u, v)``, pixels.
        """
        features, pixels = self.encoder.encode(frame.rgb, ground_mask(frame.depth, self.far))
        return self.classifier.predict_proba(features), pixels

    def update(self, frame: Frame) -> None:
        """Classify a frame's patches and splat them onto the map through the depth image."""
        semantic_map = self._require_map()
        start = time.perf_counter()
        probs, pixels = self.classify(frame)
        if len(pixels):
            points, patch, distance = patch_ground_points(
                frame, pixels, self.encoder.patch_px, self.far
            )
            weights = 1.0 / (1.0 + (distance / self.range_scale_m) ** 2)
            semantic_map.update(points[:, :2], probs[patch], weights)
        self.last_patches = len(pixels)
        self.last_update_s = time.perf_counter() - start
        self.total_update_s += self.last_update_s
        self.n_updates += 1

    def now(self, xy: np.ndarray) -> np.ndarray:
        """(K,) responsibilities at the world point ``xy`` (x, y[, ...]), from the map."""
        return self._require_map().sample(_as_point(xy))

    def ahead(self, xy_points: np.ndarray, observed_only: bool = False) -> np.ndarray:
        """(K,) mean responsibilities sampled at world points (N, 2): ``xi_future``.

        Args:
            xy_points: (N, 2) points along a trajectory (extra columns ignored).
            observed_only: average only over points in observed cells (uniform if
                none is); by default unseen points contribute "no knowledge".
        """
        semantic_map = self._require_map()
        pts = _as_points(xy_points)
        if len(pts) == 0:
            return np.full(self.k, 1.0 / self.k)
        probs = semantic_map.sample(pts)
        if observed_only:
            seen = semantic_map.observed(pts)
            if not seen.any():
                return np.full(self.k, 1.0 / self.k)
            probs = probs[seen]
        return probs.mean(axis=0)


class PrivilegedPerception:
    """PRIVILEGED terrain context: the course's TRUE class labels, no camera.

    Responsibilities are one-hot over the five terrain classes (cluster k is
    class id k), so K must equal ``N_CLASSES``. Same interface as
    ``Perception``; ``update`` ignores the frame. Use it as the upper bound of
    what perception can deliver and for fast training, never as a result
    about the camera pipeline.

    Args:
        course: the course whose labels are read.
        k: must be ``N_CLASSES`` (5).
    """

    privileged = True

    def __init__(self, course: Course, k: int = N_CLASSES) -> None:
        if k != N_CLASSES:
            raise ValueError(
                f"PrivilegedPerception reports the {N_CLASSES} true classes, so "
                f"k must be {N_CLASSES}, got {k}"
            )
        self.k = N_CLASSES
        self.course = course
        self.last_update_s = 0.0
        self.total_update_s = 0.0
        self.n_updates = 0

    def reset(self, course_extent: Extent, course: Course | None = None) -> None:
        """New episode; ``course`` (if given) replaces the labelled course.

        Raises:
            ValueError: ``course_extent`` is not the extent of the course in use.
        """
        if course is not None:
            self.course = course
        if not np.allclose(course_extent, self.course.extent):
            raise ValueError(
                f"extent {course_extent} is not that of course "
                f"{self.course.name!r} {self.course.extent}; pass course="
            )
        self.last_update_s = 0.0
        self.total_update_s = 0.0
        self.n_updates = 0

    def get_state(self) -> dict:
        """The update counters (the labels are the course's)."""
        return {"counters": (self.last_update_s, self.total_update_s, self.n_updates)}

    def set_state(self, state: dict) -> None:
        """Back to a ``get_state`` reading."""
        self.last_update_s, self.total_update_s, self.n_updates = state["counters"]

    def update(self, frame: Frame) -> None:
        """Count the frame (nothing to compute: the labels are known)."""
        start = time.perf_counter()
        self.n_updates += 1
        self.last_update_s = time.perf_counter() - start
        self.total_update_s += self.last_update_s

    def _one_hot(self, xy: np.ndarray) -> np.ndarray:
        labels = np.asarray(self.course.label_at(xy), dtype=np.int64)
        return np.eye(N_CLASSES)[labels]

    def now(self, xy: np.ndarray) -> np.ndarray:
        """(5,) one-hot of the true class at ``xy`` (nearest label sample)."""
        return self._one_hot(_as_point(xy))

    def ahead(self, xy_points: np.ndarray, observed_only: bool = False) -> np.ndarray:
        """(5,) share of each true class among the points (N, 2); uniform if N = 0.

        ``observed_only`` is accepted for interface parity (every point is known).
        """
        pts = _as_points(xy_points)
        if len(pts) == 0:
            return np.full(self.k, 1.0 / self.k)
        return self._one_hot(pts).mean(axis=0)


def perception_clusters(mode: str, params_path: str | None = None) -> int:
    """The number of terrain clusters K that ``make_perception(mode)`` will have: the
    fitted classifier's (``params_path``, default the shipped file) for ``"camera"``,
    ``N_CLASSES`` for ``"privileged"``."""
    if mode == "camera":
        return TerrainGMM.load(params_path or DEFAULT_PARAMS_PATH).k
    if mode == "privileged":
        return N_CLASSES
    raise ValueError(f"unknown perception mode {mode!r}; valid modes: camera, privileged")


def make_perception(mode: str, course: Course, **kwargs) -> Perception | PrivilegedPerception:
    """A reset terrain context by name: ``"camera"`` (``Perception``) or ``"privileged"``.

    Keyword arguments go to the chosen class.
    """
    if mode == "camera":
        perception: Perception | PrivilegedPerception = Perception(**kwargs)
    elif mode == "privileged":
        perception = PrivilegedPerception(course, **kwargs)
    else:
        raise ValueError(f"unknown perception mode {mode!r}; valid modes: camera, privileged")
    perception.reset(course.extent, course=course)
    return perception
