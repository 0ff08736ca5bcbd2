import gymnasium as gym
import numpy as np
import pytest

import ado_gym  # noqa: F401
from ado_gym.eval.runner import run_episode
from ado_gym.orchestration.competence import CompetenceMap, prior_path
from ado_gym.policies.base import make_selector


def test_ado_episode_scores_every_model_and_saves_the_competence_map(tmp_path):
    path = str(tmp_path / "cm.npz")
    env = gym.make("ADOOffroadFast-v0", save_competence=path, max_seconds=6.0)
    try:
        record = run_episode(env, make_selector("ado-proactive"), seed=0)
    finally:
        env.close()
    m = record.metrics
    assert m["outcome"] == "timeout" and m["traversal_s"] == pytest.approx(6.0, abs=0.25)
    assert (record.errors[-1] > 0).all()  # counterfactual replay scored all three models
    assert m["inference_ms"] > 0 and np.isfinite(m["error_mean"])
    cm = CompetenceMap.load(path, ("M1", "M2", "M3"), 5)
    assert (cm.count > 0).all()
    # a run started from that map sees it in the first observation
    env = gym.make("ADOOffroadFast-v0")
    try:
        obs, _ = env.reset(seed=0, options={"competence_prior": path})
        np.testing.assert_allclose(obs["competence"][:3], np.clip(cm.E, 0, 10), rtol=1e-6)
        with pytest.raises(ValueError, match="unknown reset option"):
            env.reset(options={"prior": path})
    finally:
        env.close()


def test_bad_prior_is_a_clear_error(tmp_path):
    with pytest.raises(ValueError, match="none.npz is missing"):
        gym.make("ADOOffroadFast-v0", competence_prior=str(tmp_path / "none.npz"))


def test_shipped_prior_by_name_starts_the_map_and_is_learned_on_at_the_envs_eta():
    shipped = CompetenceMap.load(prior_path("hazards-train"), ("M1", "M2", "M3"), 5)
    # what makes it a prior worth having: M1 and M2 far worse than M3 on the clusters of
    # sand (0) and rock (4), about as good on firm ground (concrete, 3)
    assert np.all(shipped.E_k[:2, [0, 4]] > 1.5 * shipped.E_k[2, [0, 4]])
    assert shipped.E_k[0, 3] < 2 * shipped.E_k[2, 3] + 0.05
    env = gym.make("ADOOffroadFast-v0", competence_prior="hazards-train", eta=0.002)
    try:
        obs, _ = env.reset(seed=0)
        np.testing.assert_allclose(obs["competence"][:3], shipped.E, rtol=1e-6)
        loop = env.unwrapped._loop
        assert loop.competence.eta == 0.002  # the run's rate, not the one it was saved at
        for _ in range(5):
            env.step(2)
        # a fifth of a percent per update: the prior is still almost all of the estimate
        assert np.abs(loop.competence.E_k - shipped.E_k).max() < 0.05
    finally:
        env.close()
    with pytest.raises(ValueError, match="hazards-tran is missing"):
        gym.make("ADOOffroadFast-v0", competence_prior="hazards-tran")
