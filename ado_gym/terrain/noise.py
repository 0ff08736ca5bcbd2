"""Small numpy building blocks for procedural terrain: blur, smooth noise, bumps."""

from __future__ import annotations

import numpy as np


def gaussian_blur(field: np.ndarray, sigma: float) -> np.ndarray:
    """Separable Gaussian blur of a 2-D array with reflected borders.

    Args:
        field: (H, W) array.
        sigma: standard deviation in array cells; <= 0 returns a copy.
    """
    field = np.asarray(field, dtype=np.float64)
    if sigma <= 0:
        return field.copy()
    radius = max(1, int(3.0 * sigma))
    t = np.arange(-radius, radius + 1, dtype=np.float64)
    kernel = np.exp(-0.5 * (t / sigma) ** 2)
    kernel /= kernel.sum()
    out = field
    for axis in (0, 1):
        pad = [(0, 0), (0, 0)]
        pad[axis] = (radius, radius)
        padded = np.pad(out, pad, mode="reflect")
        out = np.apply_along_axis(np.convolve, axis, padded, kernel, mode="valid")
    return out


def smooth_noise(rng: np.random.Generator, shape: tuple[int, int], sigma: float) -> np.ndarray:
    """Blurred white noise rescaled to zero mean and unit standard deviation."""
    field = gaussian_blur(rng.standard_normal(shape), sigma)
    field -= field.mean()
    std = field.std()
    return field / std if std > 0 else field


def fractal_noise(
    rng: np.random.Generator,
    shape: tuple[int, int],
    sigmas: tuple[float, ...],
    gains: tuple[float, ...],
) -> np.ndarray:
    """Sum of ``smooth_noise`` octaves with the given blur sigmas (cells) and gains."""
    return sum(g * smooth_noise(rng, shape, s) for s, g in zip(sigmas, gains, strict=True))


def gaussian_bump(
    xx: np.ndarray, yy: np.ndarray, cx: float, cy: float, radius: float, height: float
) -> np.ndarray:
    """Isotropic Gaussian bump: ``height * exp(-r^2 / (2 radius^2))`` on the grid (xx, yy)."""
    return height * np.exp(-((xx - cx) ** 2 + (yy - cy) ** 2) / (2.0 * radius**2))
