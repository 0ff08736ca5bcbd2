"""Per-patch terrain features of an RGB frame, computed with OpenCV.

The image is tiled into square patches of ``patch_px`` pixels (8 by default:
a 96 x 72 frame gives a 12 x 9 grid). Patches that see mostly sky or ground
beyond the far plane are dropped; the rest get one feature vector each:

- colour: mean CIE L*a*b* (L* in 0..100, a*, b* centred on 0). Lab separates
  lightness from chroma, so the shading that TinyRenderer applies on slopes
  moves mostly L*, not the hue that tells grass from sand;
- texture: standard deviation of L* (contrast), log variance of the
  Laplacian of L* (grain and speckle energy) and log mean Sobel gradient
  magnitude of L* (edge density).

Why these six: on the project's own images (``train.py`` data) their
between-class / within-class variance ratios are 7, 37, 44, 1.7, 2.3 and 2.8,
while the spread of a* and b* inside a patch and the gradient's coefficient
of variation scored below 0.05 (they vary with class borders and distance,
not with the class). Fed to the 3-dim PCA they hurt: held-out cluster purity
fell from 0.96 to 0.89 with the a*/b* spread and to 0.78 with the gradient's
coefficient of variation. The chroma spread is still computed, by
``chroma_spread``: it flags patches that straddle a colour border.

Pixel coordinates follow ``ado_gym.sim.camera``: pixel ``(row v, column u)``
covers ``[u, u + 1) x [v, v + 1)``, so its centre is at ``(u + 0.5, v + 0.5)``
and the centre of a patch with top-left pixel ``(u0, v0)`` is at
``(u0 + patch_px / 2, v0 + patch_px / 2)``.
"""

from __future__ import annotations

import cv2
import numpy as np

#: Names of the feature columns, in order.
FEATURE_NAMES: tuple[str, ...] = (
    "lab_l_mean",
    "lab_a_mean",
    "lab_b_mean",
    "lab_l_std",
    "log_laplacian_var",
    "log_gradient_mean",
)
N_FEATURES = len(FEATURE_NAMES)

#: A pixel is ground if its depth is below this fraction of the far plane.
FAR_FRACTION = 0.99

# Floors inside the logs: far below any textured patch, so they only matter for
# perfectly flat synthetic images (tests) and keep those finite.
_EPS_VAR = 1e-2
_EPS_GRAD = 1e-2
#: OpenCV's 8-bit L (0..255) to CIE L* (0..100).
L_SCALE = 100.0 / 255.0


def ground_mask(depth: np.ndarray, far: float) -> np.ndarray:
    """(H, W) bool: pixels whose ray hit something nearer than ``FAR_FRACTION * far``.

    Args:
        depth: (H, W) metres along the optical axis (``Frame.depth``).
        far: the camera's far plane, m (``CameraConfig.far``).
    """
    return np.asarray(depth) < FAR_FRACTION * float(far)


def patch_grid(shape: tuple[int, int], patch_px: int) -> tuple[int, int]:
    """(rows, columns) of whole patches that fit an image of ``shape`` (H, W)."""
    h, w = int(shape[0]), int(shape[1])
    if patch_px < 2 or patch_px > min(h, w):
        raise ValueError(
            f"patch_px must be in [2, {min(h, w)}] for a {h} x {w} image, got {patch_px}"
        )
    return h // patch_px, w // patch_px


def _lab_and_mask(
    rgb: np.ndarray, valid: np.ndarray | None, patch_px: int
) -> tuple[np.ndarray, np.ndarray, int, int]:
    """Checked inputs cropped to whole patches.

    Returns ``(lab, mask, ny, nx)``: (h, w, 3) float32 8-bit Lab, *integer valued*
    (L* scaled to 0..255, a* and b* centred on 0; ``L_SCALE`` converts L* to CIE
    units), and the (h, w) float32 0/1 ground mask.
    """
    rgb = np.asarray(rgb)
    if rgb.ndim != 3 or rgb.shape[2] != 3 or rgb.dtype != np.uint8:
        raise ValueError(f"rgb must be (H, W, 3) uint8, got {rgb.shape} {rgb.dtype}")
    if valid is not None:
        valid = np.asarray(valid)
        if valid.shape != rgb.shape[:2]:
            raise ValueError(f"valid must be (H, W) = {rgb.shape[:2]}, got {valid.shape}")
    ny, nx = patch_grid(rgb.shape[:2], patch_px)
    h, w = ny * patch_px, nx * patch_px
    if valid is None:
        mask = np.ones((h, w), dtype=np.float32)
    else:
        mask = valid[:h, :w].astype(bool).astype(np.float32)
    # 8-bit Lab is the fast OpenCV path (integer arithmetic inside OpenCV).
    lab = cv2.cvtColor(np.ascontiguousarray(rgb[:h, :w]), cv2.COLOR_RGB2Lab).astype(np.float32)
    lab[..., 1:] -= 128.0
    return lab, mask, ny, nx


def _block_sums(stack: np.ndarray, ny: int, nx: int, patch_px: int) -> np.ndarray:
    """(ny * nx, C) sums of an (h, w, C) stack over each patch, row-major patch order."""
    c = stack.shape[2]
    return stack.reshape(ny, patch_px, nx, patch_px, c).sum(axis=(1, 3)).reshape(-1, c)


def patch_features(
    rgb: np.ndarray, valid: np.ndarray | None = None, patch_px: int = 8, min_valid: float = 0.75
) -> tuple[np.ndarray, np.ndarray]:
    """Colour and texture features of every ground patch of an image.

    Pixels outside ``valid`` are excluded from every statistic; the filter-based
    texture statistics also skip pixels next to an invalid one, because a filter
    straddling the horizon responds to the sky edge, not to the ground.

    Args:
        rgb: (H, W, 3) uint8 RGB image. Pixels right of or below the last whole
            patch are ignored.
        valid: (H, W) bool, True where the pixel sees ground (see ``ground_mask``);
            None means every pixel.
        patch_px: patch side, pixels.
        min_valid: keep a patch only if at least this fraction of its pixels is
            valid (and at least one texture pixel remains).

    Returns:
        features: (P, N_FEATURES) float32, columns as in ``FEATURE_NAMES``.
        pixels: (P, 2) float32 patch centres ``(u, v)`` in pixels (column, row),
            patches in row-major order of the grid.
    """
    lab, mask, ny, nx = _lab_and_mask(rgb, valid, patch_px)
    # Bit-for-bit reproducibility: the filters run on the integer-valued 8-bit L*, so
    # the Laplacian, the Sobel derivatives and gx^2 + gy^2 are exact integers whatever
    # code path (SIMD, IPP, threads) OpenCV picks; CIE scaling is applied to the
    # patch statistics at the end.
    light = np.ascontiguousarray(lab[..., 0])
    lap = cv2.Laplacian(light, cv2.CV_32F, ksize=1, borderType=cv2.BORDER_REPLICATE)
    gx = cv2.Sobel(light, cv2.CV_32F, 1, 0, ksize=3, borderType=cv2.BORDER_REPLICATE)
    gy = cv2.Sobel(light, cv2.CV_32F, 0, 1, ksize=3, borderType=cv2.BORDER_REPLICATE)
    # Not cv2.magnitude: its fast square root is approximate, and on this build the
    # result changed between calls on identical input (1 ulp, a few pixels per
    # frame), which broke "same seed, same parameters". numpy's sqrt is exact.
    grad = np.sqrt(gx * gx + gy * gy)
    # Texture pixels: valid and with all 8 neighbours valid (3 x 3 filter support).
    tmask = cv2.erode(mask, np.ones((3, 3), np.uint8), borderType=cv2.BORDER_REPLICATE)

    # One (h, w, C) stack and one reshape-sum gives every block sum at once; float64
    # keeps the integer sums (up to 64 * 2040^2 for the Laplacian) exact.
    stack = np.empty(mask.shape + (9,), dtype=np.float64)
    stack[..., 0] = mask
    stack[..., 1:4] = lab * mask[..., None]
    stack[..., 4] = light * stack[..., 1]
    stack[..., 5] = tmask
    stack[..., 6] = lap * tmask
    stack[..., 7] = lap * stack[..., 6]
    stack[..., 8] = grad * tmask
    sums = _block_sums(stack, ny, nx, patch_px)

    n, nt = sums[:, 0], sums[:, 5]
    keep = (n >= min_valid * patch_px * patch_px) & (nt > 0)
    sums, n, nt = sums[keep], n[keep], nt[keep]
    mean = sums[:, 1:4] / n[:, None]
    lap_mean = sums[:, 6] / nt

    features = np.empty((len(n), N_FEATURES), dtype=np.float32)
    features[:, 0] = mean[:, 0] * L_SCALE
    features[:, 1:3] = mean[:, 1:3]
    features[:, 3] = np.sqrt(np.maximum(sums[:, 4] / n - mean[:, 0] ** 2, 0.0)) * L_SCALE
    lap_var = np.maximum(sums[:, 7] / nt - lap_mean**2, 0.0) * L_SCALE**2
    features[:, 4] = np.log(lap_var + _EPS_VAR)
    features[:, 5] = np.log(sums[:, 8] / nt * L_SCALE + _EPS_GRAD)

    iy, ix = np.divmod(np.flatnonzero(keep), nx)
    pixels = np.stack([(ix + 0.5) * patch_px, (iy + 0.5) * patch_px], axis=1)
    return features, pixels.astype(np.float32)


def chroma_spread(
    rgb: np.ndarray, valid: np.ndarray | None, pixels: np.ndarray, patch_px: int = 8
) -> np.ndarray:
    """Spread of the colour inside each patch: ``sqrt(var a* + var b*)`` over its valid pixels.

    Lighting changes L*, not a* and b*, so a large spread means the patch
    straddles a border between differently coloured terrains. ``train.py``
    uses it to keep such mixtures out of the fit; it is not a classifier input.

    Args:
        rgb, valid, patch_px: as for ``patch_features``.
        pixels: (P, 2) patch centres ``(u, v)`` on the ``patch_px`` grid.

    Returns:
        (P,) float32 spread in Lab units (0 for a patch without valid pixels).
    """
    lab, mask, ny, nx = _lab_and_mask(rgb, valid, patch_px)
    ab = lab[..., 1:] * mask[..., None]
    stack = np.concatenate([mask[..., None], ab, ab * lab[..., 1:]], axis=2).astype(np.float64)
    sums = _block_sums(stack, ny, nx, patch_px)
    pixels = np.asarray(pixels, dtype=np.float64).reshape(-1, 2)
    idx = np.floor(pixels[:, 1] / patch_px) * nx + np.floor(pixels[:, 0] / patch_px)
    sums = sums[idx.astype(np.int64)]
    n = np.maximum(sums[:, 0], 1.0)
    var = np.maximum(sums[:, 3:5] / n[:, None] - (sums[:, 1:3] / n[:, None]) ** 2, 0.0)
    return np.sqrt(var.sum(axis=1)).astype(np.float32)
