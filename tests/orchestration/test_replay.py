import numpy as np
import pytest
import torch

from ado_gym.config import ResidualConfig
from ado_gym.dynamics.m1_bicycle import BicycleSE3
from ado_gym.dynamics.terrain_map import TerrainMap
from ado_gym.orchestration.counterfactual import CounterfactualReplay
from ado_gym.orchestration.history import History
from ado_gym.orchestration.residual import discounted_residual_error
from ado_gym.orchestration.windowing import interpolate_windows
from ado_gym.terrain.courses import make_course


def test_residual_error_by_hand():
    # N = 2, lambda = 0.5: weights 2/3, 1/3; errors 0.3 m then 0.6 m + 0.1 rad
    true = torch.zeros(1, 3, 12)
    pred = true.clone()
    pred[0, 1, 0] = 0.3
    pred[0, 2, 1] = 0.6
    pred[0, 2, 5] = 0.1
    e = discounted_residual_error(pred, true, 0.5)
    assert float(e) == pytest.approx(2 / 3 * 0.3 + 1 / 3 * 0.7, abs=1e-5)


def _log(seed):
    """A 3 s synthetic drive recorded at 50 Hz with a random smooth command."""
    rng = np.random.default_rng(seed)
    t = np.arange(150) * 0.02
    u = np.stack(
        [0.6 + 0.3 * np.sin(t * rng.uniform(1, 3)), 0.5 * np.sin(t * rng.uniform(1, 3))], 1
    )
    x0 = torch.zeros(1, 12)
    states = BicycleSE3().rollout(
        x0, torch.from_numpy(u[None]).float() * 1.0, TerrainMap.from_course(make_course("flat"))
    )
    return t, states[0, :-1].numpy() + rng.normal(0, 0.01, (150, 12)), u


class Shifted(BicycleSE3):
    name = "M1-biased"

    def rollout(self, x0, controls, terrain):
        out = super().rollout(x0, controls, terrain)
        out[:, 1:, 0] += 0.1
        return out


def test_replay_scores_the_latest_window_like_offline_windows():
    terrain = TerrainMap.from_course(make_course("flat"))
    library = [BicycleSE3(), Shifted()]
    replay = CounterfactualReplay(library, ResidualConfig(window=5, lam=0.9), dt=0.15)
    t, states, u = _log(0)
    hist = History(100, 2)
    for i in range(len(t)):
        hist.record(t[i], states[i], t[i], u[i], np.array([0.2, 0.8]))
    errors, resp = replay.evaluate(hist, [0, 1], terrain)
    np.testing.assert_allclose(resp, [0.2, 0.8])
    # the same window cut offline from the full log
    ht, hs, _, hu, _ = hist.arrays()
    s, c = interpolate_windows(ht, hs, ht, hu, np.array([ht[-1] - 0.75]), 5, 0.15)
    s, c = torch.from_numpy(s).float(), torch.from_numpy(c).float()
    for i, model in enumerate(library):
        expected = discounted_residual_error(model.rollout(s[:, 0], c, terrain), s, 0.9)
        assert errors[i] == pytest.approx(float(expected), abs=1e-6)
    assert errors[1] > errors[0]


def test_error_does_not_depend_on_who_drove():
    """Two logs, scored with every model: which model is 'active' changes only the schedule."""
    terrain = TerrainMap.from_course(make_course("flat"))
    library = [BicycleSE3(), Shifted()]
    replay = CounterfactualReplay(
        library, ResidualConfig(window=5, lam=0.9), dt=0.15, inactive_every=1
    )
    for seed in (1, 2):
        t, states, u = _log(seed)
        hist = History(100, 2)
        for i in range(len(t)):
            hist.record(t[i], states[i], t[i], u[i], np.ones(2) / 2)
        as_if_m1 = replay.evaluate(hist, replay.due(0, 7), terrain)[0]
        as_if_m2 = replay.evaluate(hist, replay.due(1, 7), terrain)[0]
        assert as_if_m1 == as_if_m2


def test_schedule_and_short_history():
    replay = CounterfactualReplay([BicycleSE3()] * 3, inactive_every=3)
    assert replay.due(1, 0) == [0, 1]
    assert replay.due(1, 1) == [1, 2]
    hist = History(10, 2)
    hist.record(0.0, np.zeros(12), 0.0, np.zeros(2), np.ones(2) / 2)
    assert replay.evaluate(hist, [0], None) == ({}, None)
    with pytest.raises(ValueError):
        CounterfactualReplay([BicycleSE3()], inactive_every=0)


def test_batched_windows_equal_one_by_one_replays():
    """evaluate_many over windows ending at earlier states = evaluate when each was newest."""
    terrain = TerrainMap.from_course(make_course("flat"))
    library = [BicycleSE3(), Shifted()]
    replay = CounterfactualReplay(
        library, ResidualConfig(window=5, lam=0.9), dt=0.15, inactive_every=2
    )
    t, states, u = _log(3)
    hist = History(200, 2)
    one_by_one, requests = [], []
    for i in range(len(t)):
        hist.record(t[i], states[i], t[i] + 0.005, u[i], np.array([i / 150, 1 - i / 150]))
        if replay.ready(hist) and i >= 130:
            due = replay.due(0, i)
            one_by_one.append(replay.evaluate(hist, due, terrain))
            requests.append((t[i], due))
    assert len(requests) == 20 and any(len(d) == 2 for _, d in requests)
    batched = replay.evaluate_many(hist, requests, terrain)
    for (e1, p1), (e2, p2) in zip(one_by_one, batched, strict=True):
        assert e1.keys() == e2.keys()
        for i in e1:
            assert e2[i] == pytest.approx(e1[i], abs=1e-6)
        np.testing.assert_array_equal(p1, p2)
