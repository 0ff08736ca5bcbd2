"""Deferred counterfactual replays (one batch per decision) = replaying every cycle."""

import numpy as np
import pytest

from ado_gym import ENV_SPECS
from ado_gym.envs.ado_offroad import ADOOffroadEnv


def _run(defer: bool, cycles: int = 96, flush_every: int = 12):
    env = ADOOffroadEnv(**ENV_SPECS["ADOOffroadFast-v0"])
    env.reset(seed=2)
    loop = env._loop
    infos = []
    for c in range(cycles):
        model = (c // 7) % 3
        infos.append(loop.control_cycle(model, defer=defer))
        if defer and c % flush_every == flush_every - 1:
            assert all(not i.errors for i in infos[-flush_every:])  # still waiting
            loop.flush()
    loop.flush()
    comp = loop.competence
    env.close()
    return infos, comp


def test_deferred_replays_give_the_same_errors_and_competence():
    now, comp_now = _run(defer=False)
    later, comp_later = _run(defer=True)
    # the robot drove the same: replays never act on the world
    for a, b in zip(now, later, strict=True):
        np.testing.assert_array_equal(a.cycle.state, b.cycle.state)
        assert a.replayed == b.replayed
        assert a.errors.keys() == b.errors.keys()
        for i in a.errors:
            # batched matmuls round differently in the last bit, and the float32 geodesic
            # angle near zero (acos near 1) magnifies that to ~1e-6
            assert b.errors[i] == pytest.approx(a.errors[i], abs=2e-5)
        assert b.overhead_s == pytest.approx(a.overhead_s)
    scored = [i for i in now if i.errors]  # windows are complete 1.5 s (75 cycles) in
    assert len(scored) >= 15
    assert any(len(i.errors) > 1 for i in scored)  # the inactive models were scored too
    np.testing.assert_allclose(comp_later.E, comp_now.E, atol=2e-5)
    np.testing.assert_allclose(comp_later.E_k, comp_now.E_k, atol=2e-5)
    np.testing.assert_array_equal(comp_later.count, comp_now.count)
