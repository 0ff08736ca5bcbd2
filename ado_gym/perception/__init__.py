"""Visual-semantic perception (the paper's "Vision and Semantic Pipeline").

Front RGB-D frame -> per-patch OpenCV features (``features``, ``encoder``) ->
standardise, PCA to 3 dims, Gaussian mixture -> responsibilities P(k | xi)
(``classifier``; fitted offline by ``training.train_perception``, shipped in
``params/``) ->
projected through the depth image into a world-fixed ``SemanticMap``
(``projection``, ``semantic_map``) -> ``Perception.now`` / ``Perception.ahead``
for the orchestrator (``pipeline``). ``PrivilegedPerception`` reads the true
labels instead: an upper bound, clearly named. May import layers 0-2 (``config``, ``io``,
``terrain``, ``sim`` for the camera frame); nothing above.
"""

from ado_gym.perception.classifier import (
    DEFAULT_PARAMS_PATH,
    PerceptionParamsError,
    TerrainGMM,
    fit_classifier,
)
from ado_gym.perception.encoder import OpenCVEncoder, PatchEncoder, default_encoder
from ado_gym.perception.features import FEATURE_NAMES, ground_mask, patch_features
from ado_gym.perception.pipeline import (
    Perception,
    PrivilegedPerception,
    TerrainContext,
    make_perception,
)
from ado_gym.perception.semantic_map import SemanticMap

__all__ = [
    "DEFAULT_PARAMS_PATH",
    "FEATURE_NAMES",
    "OpenCVEncoder",
    "PatchEncoder",
    "Perception",
    "PerceptionParamsError",
    "PrivilegedPerception",
    "SemanticMap",
    "TerrainContext",
    "TerrainGMM",
    "default_encoder",
    "fit_classifier",
    "ground_mask",
    "make_perception",
    "patch_features",
]
