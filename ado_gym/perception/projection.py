"""Project image patches through the depth image onto the ground.

Each kept patch is represented on the ground by the world points of its valid
(ground) pixels, not by its centre pixel alone: a distant 8-pixel patch
covers several 10 cm map cells, and splatting all of its pixels fills them
instead of leaving every other cell unseen. The centre pixel's own world
point (``patch_centres``) is the patch's summary location.
"""

from __future__ import annotations

import numpy as np

from ado_gym.perception.features import ground_mask
from ado_gym.sim.camera import Frame


def patch_index_image(shape: tuple[int, int], pixels: np.ndarray, patch_px: int) -> np.ndarray:
    """(H, W) int64 map from each pixel to the row of ``pixels`` whose patch holds it, or -1.

    Args:
        shape: (H, W) image size.
        pixels: (P, 2) patch centres ``(u, v)`` on a regular ``patch_px`` grid from (0, 0)
            (the ``PatchEncoder`` contract).
        patch_px: patch side, pixels.
    """
    h, w = int(shape[0]), int(shape[1])
    ny, nx = h // patch_px, w // patch_px
    pixels = np.asarray(pixels, dtype=np.float64).reshape(-1, 2)
    ix = np.floor(pixels[:, 0] / patch_px).astype(np.int64)
    iy = np.floor(pixels[:, 1] / patch_px).astype(np.int64)
    if len(pixels) and (ix.min() < 0 or iy.min() < 0 or ix.max() >= nx or iy.max() >= ny):
        raise ValueError(f"patch centres outside the {ny} x {nx} grid of a {h} x {w} image")
    grid = np.full((ny, nx), -1, dtype=np.int64)
    grid[iy, ix] = np.arange(len(pixels))
    out = np.full((h, w), -1, dtype=np.int64)
    out[: ny * patch_px, : nx * patch_px] = np.repeat(np.repeat(grid, patch_px, 0), patch_px, 1)
    return out


def pixel_rays(intrinsics: np.ndarray, u: np.ndarray, v: np.ndarray) -> np.ndarray:
    """(N, 3) camera-frame rays with unit z through image points ``(u, v)`` (continuous px)."""
    kinv = np.linalg.inv(np.asarray(intrinsics, dtype=np.float64))
    pix = np.stack([u, v, np.ones_like(u)], axis=-1).astype(np.float64)
    return pix @ kinv.T


def patch_ground_points(
    frame: Frame, pixels: np.ndarray, patch_px: int, far: float
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """World points of the ground pixels of each patch.

    Same geometry as ``ado_gym.sim.camera.unproject``: pixel (v, u) with depth z
    (along the optical axis) is ``pose @ [z * K^-1 (u + 0.5, v + 0.5, 1), 1]``.

    Args:
        frame: the capture the patches came from.
        pixels: (P, 2) patch centres ``(u, v)``.
        patch_px: patch side, pixels.
        far: the camera's far plane, m (pixels at ``features.FAR_FRACTION * far`` or
            beyond saw no ground and are skipped).

    Returns:
        points: (M, 3) world coordinates, m.
        patch: (M,) int64 row of ``pixels`` each point belongs to.
        distance: (M,) camera-to-point distance, m.
    """
    index = patch_index_image(frame.depth.shape, pixels, patch_px)
    use = (index >= 0) & ground_mask(frame.depth, far)
    v, u = np.nonzero(use)
    rays = pixel_rays(frame.intrinsics, u + 0.5, v + 0.5)
    cam = rays * frame.depth[v, u, None].astype(np.float64)
    points = cam @ frame.pose[:3, :3].T + frame.pose[:3, 3]
    return points, index[v, u], np.linalg.norm(cam, axis=1)


def patch_centres(frame: Frame, pixels: np.ndarray) -> np.ndarray:
    """(P, 3) world point seen at each patch centre (depth of the pixel holding it), m."""
    pixels = np.asarray(pixels, dtype=np.float64).reshape(-1, 2)
    h, w = frame.depth.shape
    col = np.clip(np.floor(pixels[:, 0]).astype(np.int64), 0, w - 1)
    row = np.clip(np.floor(pixels[:, 1]).astype(np.int64), 0, h - 1)
    cam = pixel_rays(frame.intrinsics, pixels[:, 0], pixels[:, 1])
    cam = cam * frame.depth[row, col, None].astype(np.float64)
    return cam @ frame.pose[:3, :3].T + frame.pose[:3, 3]
