"""Procedural terrain textures painted from a label grid.

The texture is what the front camera sees, so the classes must differ in the
statistics the perception features measure: colour (mean, spread), grain
(high-frequency energy), stripes (ripples, grass rows) and speckle.
"""

from __future__ import annotations

import numpy as np

from ado_gym.terrain.classes import TERRAIN_CLASSES, TextureRecipe


def _blur(image: np.ndarray, sigma: float) -> np.ndarray:
    import cv2

    return cv2.GaussianBlur(image, (0, 0), sigmaX=max(sigma, 0.3), borderType=cv2.BORDER_REFLECT)


def _normalised(field: np.ndarray) -> np.ndarray:
    std = field.std()
    return (field - field.mean()) / std if std > 0 else field


def paint_class(
    recipe: TextureRecipe, shape: tuple[int, int], rng: np.random.Generator
) -> np.ndarray:
    """(H, W, 3) float32 RGB in 0..255 for one class over the whole image."""
    h, w = shape
    img = np.empty((h, w, 3), dtype=np.float32)
    img[:] = recipe.base_rgb
    blotch = _normalised(
        _blur(rng.standard_normal(shape).astype(np.float32), recipe.blotch_scale_px)
    )
    tint = rng.normal(1.0, 0.08, size=3).astype(np.float32)  # blotches shift hue a little
    img += recipe.blotch * blotch[..., None] * tint
    img += recipe.grain * rng.standard_normal(shape).astype(np.float32)[..., None]
    if recipe.ripple:
        yy, xx = np.mgrid[0:h, 0:w].astype(np.float32)
        angle = rng.uniform(0, np.pi)
        warp = 2.0 * _blur(rng.standard_normal(shape).astype(np.float32), 8.0) * 8.0
        phase = (np.cos(angle) * xx + np.sin(angle) * yy + warp) * 2 * np.pi
        img += recipe.ripple * np.sin(phase / recipe.ripple_period_px)[..., None]
    if recipe.speckle:
        dots = _blur((rng.random(shape) < recipe.speckle).astype(np.float32), 0.6) > 0.25
        img[dots] = 0.35 * img[dots] + 0.65 * np.asarray(recipe.speckle_rgb, np.float32)
    return img


def paint_texture(labels: np.ndarray, px_per_cell: int = 4, seed: int = 0) -> np.ndarray:
    """Paint a texture for a label grid.

    Args:
        labels: (ny, nx) class ids.
        px_per_cell: texture pixels per grid sample along each axis.
        seed: texture noise seed (textures are part of the course's look, not of
            an episode's randomness).

    Returns:
        (ny * px, nx * px, 3) uint8 RGB, in grid orientation: row index follows
        the label grid's first axis (+y), column index its second (+x).
    """
    rng = np.random.default_rng(seed)
    ny, nx = labels.shape
    shape = (ny * px_per_cell, nx * px_per_cell)
    big = np.repeat(np.repeat(labels, px_per_cell, axis=0), px_per_cell, axis=1)
    out = np.zeros(shape + (3,), dtype=np.float32)
    weight = np.zeros(shape, dtype=np.float32)
    for cls in TERRAIN_CLASSES:
        mask = big == cls.id
        if not mask.any():
            continue
        # Soft masks blend neighbouring classes over about one grid cell.
        soft = _blur(mask.astype(np.float32), px_per_cell * 0.5)
        out += soft[..., None] * paint_class(cls.texture, shape, rng)
        weight += soft
    out /= np.maximum(weight, 1e-6)[..., None]
    return np.clip(out, 0, 255).astype(np.uint8)
