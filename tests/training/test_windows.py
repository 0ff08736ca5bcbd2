import numpy as np
import pytest

from ado_gym.training.windows import make_windows


def synthetic_dataset(period=0.02, seconds=3.0):
    """One episode driving a circle at known speed with a step change of throttle."""
    t = np.arange(0, seconds, period)
    v, r = 1.0, 0.5
    yaw = r * t
    x, y = np.sin(yaw) * v / r, (1 - np.cos(yaw)) * v / r
    states = np.zeros((len(t), 12), np.float32)
    states[:, 0], states[:, 1] = x, y
    states[:, 5] = (yaw + np.pi) % (2 * np.pi) - np.pi
    controls = np.zeros((len(t), 2), np.float32)
    controls[:, 0] = np.where(t < 1.0, 0.2, 0.8)
    classes = np.where(t < 1.5, 0, 2).astype(np.uint8)
    return {
        "t": t.astype(np.float32),
        "states": states,
        "controls": controls,
        "classes": classes,
        "episode": np.zeros(len(t), np.int32),
        "episode_course": np.array([0], np.int32),
    }


def test_windows_interpolate_states_and_average_controls():
    data = synthetic_dataset()
    w = make_windows(data, window=4, dt=0.15, stride=1)
    assert w.states.shape[1:] == (5, 12) and w.controls.shape[1:] == (4, 2)
    # start at t = 0.9: the first step [0.9, 1.05) holds 0.2 for 0.1 s and 0.8 for 0.05 s
    i = int(np.argmin(np.abs(data["t"] - 0.9)))
    assert w.controls[i, 0, 0].item() == pytest.approx((0.2 * 0.1 + 0.8 * 0.05) / 0.15, abs=1e-4)
    assert w.controls[i, 1, 0].item() == pytest.approx(0.8, abs=1e-5)
    # states at t0 + 0.15 k on the circle (yaw wrapped correctly)
    t0 = float(data["t"][i])
    yaw = 0.5 * (t0 + 0.15 * np.arange(5))
    np.testing.assert_allclose(w.states[i, :, 0].numpy(), 2 * np.sin(yaw), atol=2e-3)
    np.testing.assert_allclose(np.cos(w.states[i, :, 5].numpy()), np.cos(yaw), atol=1e-3)


def test_windows_report_their_terrain_class():
    w = make_windows(synthetic_dataset(), window=4, dt=0.15, stride=1)
    assert w.majority_class[0] == 0 and w.purity[0] == pytest.approx(1.0)
    assert w.majority_class[-1] == 2
    assert ((w.purity > 0.4) & (w.purity <= 1.0)).all()
    assert len(w.subset(w.majority_class == 2)) > 0


def test_too_short_episodes_raise():
    with pytest.raises(ValueError, match="long enough"):
        make_windows(synthetic_dataset(seconds=0.5), window=10, dt=0.15)
