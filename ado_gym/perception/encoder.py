"""Pluggable patch encoders: an RGB image in, one feature vector per ground patch out.

The orchestrator only needs P(k | xi), so any encoder works as long as the
classifier was fitted on its features: the paper used DINOv3 ViT-S/16 (a
16-pixel patch grid); the default here is the OpenCV colour-and-texture
encoder of ``features.py``, which is fast enough for every frame on a CPU.

Contract (``PatchEncoder``): patches tile the image on a regular grid of
``patch_px`` squares starting at pixel (0, 0); ``encode`` returns the
features of the patches it keeps and their centre pixels ``(u, v)`` (column,
row; pixel ``(v, u)`` spans ``[u, u + 1) x [v, v + 1)``). The semantic map
uses the grid to splat each patch's responsibilities onto the ground its
pixels see.
"""

from __future__ import annotations

import dataclasses
from typing import Protocol, runtime_checkable

import numpy as np

from ado_gym.perception.features import FEATURE_NAMES, patch_features


@runtime_checkable
class PatchEncoder(Protocol):
    """What ``Perception`` needs from an encoder.

    Attributes:
        feature_names: names of the F feature columns (checked against the
            classifier's, so a classifier fitted on another encoder is refused).
        patch_px: side of the square patch grid, pixels.
    """

    feature_names: tuple[str, ...]
    patch_px: int

    def encode(
        self, rgb: np.ndarray, valid: np.ndarray | None = None
    ) -> tuple[np.ndarray, np.ndarray]:
        """Features of the ground patches of one image.

        Args:
            rgb: (H, W, 3) uint8 RGB.
            valid: (H, W) bool ground mask, or None for every pixel.

        Returns:
            features (P, F) float32 and patch-centre pixels (P, 2) float32 ``(u, v)``.
        """
        ...


@dataclasses.dataclass(frozen=True)
class OpenCVEncoder:
    """Colour (Lab mean/std) and texture (Laplacian, gradient) statistics per patch.

    Attributes:
        patch_px: patch side, pixels (8: a 12 x 9 grid on the default 96 x 72 camera).
        min_valid: minimum fraction of ground pixels for a patch to be kept.
    """

    patch_px: int = 8
    min_valid: float = 0.75
    feature_names: tuple[str, ...] = FEATURE_NAMES

    def __post_init__(self) -> None:
        if not 0.0 < self.min_valid <= 1.0:
            raise ValueError(f"OpenCVEncoder.min_valid must be in (0, 1], got {self.min_valid}")
        if self.feature_names != FEATURE_NAMES:
            raise ValueError("OpenCVEncoder.feature_names is fixed by features.FEATURE_NAMES")

    def encode(
        self, rgb: np.ndarray, valid: np.ndarray | None = None
    ) -> tuple[np.ndarray, np.ndarray]:
        """See ``PatchEncoder.encode`` and ``features.patch_features``."""
        return patch_features(rgb, valid, self.patch_px, self.min_valid)


def default_encoder() -> OpenCVEncoder:
    """The encoder the shipped classifier was fitted on."""
    return OpenCVEncoder()
