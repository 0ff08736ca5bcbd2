"""Per-patch OpenCV features: shapes, sky handling, class separation, speed."""

import numpy as np
import pytest

from ado_gym.config import CameraConfig
from ado_gym.perception.encoder import OpenCVEncoder, PatchEncoder, default_encoder
from ado_gym.perception.features import (
    FEATURE_NAMES,
    N_FEATURES,
    chroma_spread,
    ground_mask,
    patch_features,
)
from ado_gym.terrain.classes import CLASS_NAMES

FAR = CameraConfig().far


def test_shapes_dtypes_and_patch_centres(class_frames):
    frame = class_frames["grass"][0]
    feats, pixels = patch_features(frame.rgb, ground_mask(frame.depth, FAR))
    assert feats.dtype == np.float32 and pixels.dtype == np.float32
    assert feats.shape[1] == N_FEATURES == len(FEATURE_NAMES)
    assert pixels.shape == (feats.shape[0], 2)
    assert 50 <= len(feats) <= 12 * 9  # the lower part of a 96 x 72 frame sees ground
    assert np.isfinite(feats).all()
    # centres sit on the 8-pixel grid: (ix + 0.5) * 8
    np.testing.assert_array_equal(pixels % 8, np.full_like(pixels, 4.0))
    assert pixels[:, 0].max() < 96 and pixels[:, 1].max() < 72


def test_sky_patches_are_dropped(class_frames):
    frame = class_frames["sand"][0]
    valid = ground_mask(frame.depth, FAR)
    assert not valid[0].any() and valid[-1].all()  # the camera sees sky at the top
    _, pixels = patch_features(frame.rgb, valid, min_valid=1.0)
    rows = (pixels[:, 1] // 8).astype(int)
    cols = (pixels[:, 0] // 8).astype(int)
    for r, c in zip(rows, cols, strict=True):
        assert valid[r * 8 : (r + 1) * 8, c * 8 : (c + 1) * 8].all()
    all_feats, _ = patch_features(frame.rgb, None)
    assert len(all_feats) == 12 * 9 > len(pixels)
    nothing, none_px = patch_features(frame.rgb, np.zeros_like(valid))
    assert nothing.shape == (0, N_FEATURES) and none_px.shape == (0, 2)


def test_sky_pixels_do_not_change_the_features_of_ground_pixels():
    rng = np.random.default_rng(1)
    rgb = rng.integers(60, 200, size=(16, 16, 3), dtype=np.uint8)
    valid = np.ones((16, 16), bool)
    valid[:3] = False  # top rows of the first patch row are "sky"
    a, _ = patch_features(rgb, valid, patch_px=8, min_valid=0.5)
    rgb2 = rgb.copy()
    rgb2[:3] = 255  # paint the sky white: the ground statistics must not move
    b, _ = patch_features(rgb2, valid, patch_px=8, min_valid=0.5)
    np.testing.assert_allclose(a, b, rtol=0, atol=1e-4)


def test_flat_and_textured_images():
    flat = np.full((16, 24, 3), (120, 130, 90), np.uint8)
    feats, _ = patch_features(flat, patch_px=8)
    assert feats.shape == (6, N_FEATURES)
    np.testing.assert_allclose(feats[:, 3], 0.0, atol=1e-3)  # no L* spread
    noisy = np.random.default_rng(0).integers(0, 255, size=(16, 24, 3), dtype=np.uint8)
    nfeats, _ = patch_features(noisy, patch_px=8)
    assert (nfeats[:, 3:] > feats[:, 3:] + 1.0).all()  # more contrast, grain and edges


def test_bad_inputs_are_refused():
    with pytest.raises(ValueError, match="uint8"):
        patch_features(np.zeros((72, 96, 3), np.float32))
    with pytest.raises(ValueError, match="valid"):
        patch_features(np.zeros((72, 96, 3), np.uint8), np.ones((72, 95), bool))
    with pytest.raises(ValueError, match="patch_px"):
        patch_features(np.zeros((72, 96, 3), np.uint8), patch_px=100)


def test_classes_differ(class_frames):
    """Per-class mean features are far apart relative to the spread inside a class."""
    stats = {}
    for name in CLASS_NAMES:
        feats = np.concatenate(
            [patch_features(f.rgb, ground_mask(f.depth, FAR))[0] for f in class_frames[name]]
        )
        stats[name] = (feats.mean(0), feats.std(0))
    for i, a in enumerate(CLASS_NAMES):
        for b in CLASS_NAMES[i + 1 :]:
            (ma, sa), (mb, sb) = stats[a], stats[b]
            separation = np.abs(ma - mb) / np.sqrt(0.5 * (sa**2 + sb**2))
            assert separation.max() > 3.0, (a, b, separation.round(2))  # measured min 5.2


def test_chroma_spread_flags_colour_borders():
    rgb = np.empty((8, 16, 3), np.uint8)
    rgb[:, :8] = (70, 125, 50)  # grass-green patch
    rgb[:, 8:12] = (70, 125, 50)
    rgb[:, 12:] = (226, 192, 112)  # second patch: half green, half sand
    _, pixels = patch_features(rgb, patch_px=8)
    spread = chroma_spread(rgb, None, pixels, patch_px=8)
    assert spread.shape == (2,) and spread[0] < 0.5 and spread[1] > 10


def test_encoder_protocol():
    enc = default_encoder()
    assert isinstance(enc, PatchEncoder) and enc.feature_names == FEATURE_NAMES
    rgb = np.random.default_rng(0).integers(0, 255, size=(72, 96, 3), dtype=np.uint8)
    np.testing.assert_array_equal(enc.encode(rgb)[0], patch_features(rgb)[0])
    with pytest.raises(ValueError, match="min_valid"):
        OpenCVEncoder(min_valid=0.0)
