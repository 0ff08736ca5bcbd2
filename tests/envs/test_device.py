"""The env's ``device``: where its planner runs, checked at make time.

The episode test runs reset and steps with torch's default device set to "meta", so any
tensor the planner, the models, the replays or the competence update create without an
explicit device lands there and the step fails (tests/planning/test_device.py has the
planner-level checks). The CUDA test runs only where torch sees a GPU.
"""

import gymnasium as gym
import numpy as np
import pytest
import torch

import ado_gym  # noqa: F401  (registers the ids)
from ado_gym.errors import ConfigError

#: Enough decisions of 5 cycles for the replays to start (a window is 1.5 s, 75 cycles).
ACTIONS = (0, 1, 2, 2, 1, 0, 2, 2, 1, 1, 0, 2)


def episode(env, seed, actions=ACTIONS):
    """Observations (flattened), rewards and world states of ``actions`` from a reset."""
    obs, _ = env.reset(seed=seed)
    out = [np.concatenate([np.ravel(v) for v in obs.values()])]
    for a in actions:
        obs, reward, term, trunc, _ = env.step(a)
        out += [np.concatenate([np.ravel(v) for v in obs.values()]), np.array([reward])]
        out.append(env.unwrapped._loop.world.state())
        assert not (term or trunc)
    return out


def test_an_episode_on_the_cpu_gives_every_tensor_its_device_and_is_the_default_one():
    kwargs = {"planner": "lite", "perception": "privileged", "course": "rocky"}
    plain = gym.make("ADOOffroadFast-v0", **kwargs)
    on_cpu = gym.make("ADOOffroadFast-v0", device="cpu", **kwargs)
    try:
        expected = episode(plain, 3)
        assert plain.unwrapped.config.device == "cpu"
        loop = on_cpu.unwrapped
        torch.set_default_device("meta")
        try:
            got = episode(on_cpu, 3)
        finally:
            torch.set_default_device(None)
        assert loop._loop.loop.planner_terrain is loop._loop.loop.terrain  # nothing copied
        assert loop._loop.competence.count.sum() > 0  # the replays ran under the trick
    finally:
        plain.close()
        on_cpu.close()
    assert len(expected) == len(got)
    for a, b in zip(expected, got, strict=True):
        np.testing.assert_array_equal(a, b)


@pytest.mark.parametrize(
    "device, says",
    [
        ("mps", "not supported"),
        ("cuda:x", "not a torch device name"),
        (["cuda"], "must be a torch device name"),
    ],
)
def test_a_device_the_planner_cannot_use_is_refused_at_make_time(device, says):
    with pytest.raises(ConfigError, match=says) as err:
        gym.make("ADOOffroadFast-v0", planner="lite", device=device)
    assert str(err.value).startswith("device:") or str(err.value).startswith("device must")
    assert "\n" not in str(err.value)


@pytest.mark.skipif(torch.cuda.is_available(), reason="this machine has a GPU")
def test_cuda_without_a_gpu_is_refused_with_what_to_do():
    with pytest.raises(ConfigError, match="install a CUDA build of torch.*device='cpu'"):
        gym.make("ADOOffroadFast-v0", device="cuda")


@pytest.mark.skipif(not torch.cuda.is_available(), reason="needs a CUDA GPU")
def test_an_episode_on_cuda_runs_and_repeats_with_its_seed():
    env = gym.make("ADOOffroadFast-v0", planner="lite", perception="privileged", device="cuda")
    try:
        loop = env.unwrapped
        first = episode(env, 3, ACTIONS[:6])
        again = episode(env, 3, ACTIONS[:6])
        assert loop._loop.loop.planner_terrain.device.type == "cuda"
        assert loop._loop.loop.terrain.device.type == "cpu"  # the replays' map
    finally:
        env.close()
    for a, b in zip(first, again, strict=True):
        assert np.isfinite(a).all()
        np.testing.assert_array_equal(a, b)
