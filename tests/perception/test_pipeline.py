"""Perception (camera -> map -> now / ahead) and the privileged true-label mode."""

import dataclasses

import numpy as np
import pytest

from ado_gym.perception.classifier import PerceptionParamsError, TerrainGMM
from ado_gym.perception.encoder import OpenCVEncoder
from ado_gym.perception.pipeline import (
    Perception,
    PrivilegedPerception,
    TerrainContext,
    make_perception,
)
from ado_gym.terrain.classes import CLASS_NAMES, N_CLASSES
from ado_gym.terrain.courses import make_course, uniform

EXTENT = uniform("concrete").extent


@pytest.fixture(scope="module")
def shipped():
    return TerrainGMM.load()


def ahead_points(frame, near=0.4, far=1.5, n=12):
    """(n, 2) world points straight ahead of the camera on the ground, m."""
    forward = frame.pose[:3, 2][:2]
    forward = forward / np.linalg.norm(forward)
    return frame.pose[:2, 3] + np.linspace(near, far, n)[:, None] * forward


def test_each_class_is_mapped_to_its_own_cluster(class_frames, shipped):
    perception = Perception(classifier=shipped)
    assert isinstance(perception, TerrainContext) and perception.k == 5
    names = shipped.header["cluster_class"]
    assert sorted(names) == sorted(CLASS_NAMES)  # one cluster per class in the shipped fit
    for name in CLASS_NAMES:
        for frame in class_frames[name]:
            perception.reset(EXTENT)
            perception.update(frame)
            xi_future = perception.ahead(ahead_points(frame))
            assert xi_future.shape == (5,) and xi_future.sum() == pytest.approx(1.0)
            assert names[int(np.argmax(xi_future))] == name, (name, xi_future.round(2))
            assert xi_future.max() > 0.8
            assert perception.last_patches > 50 and perception.map.observed_fraction() > 0.01


def test_now_ahead_bookkeeping_and_unseen_ground(class_frames, shipped):
    perception = Perception(classifier=shipped)
    with pytest.raises(RuntimeError, match="reset"):
        perception.now(np.zeros(2))
    perception.reset(EXTENT)
    frame = class_frames["sand"][0]
    perception.update(frame)
    assert perception.n_updates == 1
    assert perception.last_update_s > 0  # recorded (its size: benchmarks/bench_perception.py)
    behind = frame.pose[:2, 3] - 1.0 * frame.pose[:3, 2][:2]
    np.testing.assert_allclose(perception.now(behind), 0.2)  # never seen: no knowledge
    seen = ahead_points(frame)[3]
    assert perception.map.observed(seen) and perception.now(np.r_[seen, 0.3]).max() > 0.8
    mixed = np.stack([behind, seen])
    np.testing.assert_allclose(
        perception.ahead(mixed), 0.5 * (perception.now(behind) + perception.now(seen))
    )
    np.testing.assert_allclose(perception.ahead(mixed, observed_only=True), perception.now(seen))
    np.testing.assert_allclose(perception.ahead(np.zeros((0, 2))), 0.2)
    for other in class_frames["sand"][1:]:
        perception.update(other)
    assert perception.n_updates == 3 and perception.total_update_s > perception.last_update_s
    perception.reset(EXTENT)
    assert perception.map.observed_fraction() == 0.0 and perception.n_updates == 0


def test_mismatched_or_missing_parameters_are_refused(shipped, tmp_path):
    with pytest.raises(ValueError, match="patches"):
        Perception(classifier=shipped, encoder=OpenCVEncoder(patch_px=6))
    other = dataclasses.replace(shipped, feature_names=tuple(f"x{i}" for i in range(6)))
    with pytest.raises(ValueError, match="features"):
        Perception(classifier=other)
    with pytest.raises(PerceptionParamsError, match="ado-gym train-perception"):
        Perception(params_path=str(tmp_path / "nope.npz"))


def test_privileged_mode_returns_one_hot_of_the_true_class():
    course = make_course("testbed")
    perception = PrivilegedPerception(course)
    assert isinstance(perception, TerrainContext) and perception.privileged
    perception.reset(course.extent)
    rng = np.random.default_rng(0)
    points = rng.uniform(-3.9, 3.9, size=(200, 2))
    truth = course.label_at(points)
    assert len(np.unique(truth)) == N_CLASSES  # the testbed has every class
    for xy, label in zip(points[:40], truth[:40], strict=True):
        np.testing.assert_array_equal(perception.now(xy), np.eye(N_CLASSES)[label])
    np.testing.assert_allclose(
        perception.ahead(points), np.bincount(truth, minlength=N_CLASSES) / len(points)
    )
    perception.update(None)
    assert perception.n_updates == 1 and perception.last_update_s >= 0
    with pytest.raises(ValueError, match="k must be 5"):
        PrivilegedPerception(course, k=4)
    with pytest.raises(ValueError, match="extent"):
        perception.reset((0.0, 1.0, 0.0, 1.0))
    flat = make_course("flat")
    perception.reset(flat.extent, course=flat)
    assert perception.course is flat


def test_make_perception_modes(shipped):
    course = uniform("grass")
    privileged = make_perception("privileged", course)
    np.testing.assert_array_equal(privileged.now(np.zeros(2)), np.eye(5)[1])
    camera = make_perception("camera", course, classifier=shipped)
    assert camera.map is not None and camera.map.extent == course.extent
    with pytest.raises(ValueError, match="valid modes"):
        make_perception("oracle", course)
