"""ADO's scores pinned by values worked out by hand, every term non-zero, through
``orchestration.score`` and through ``ADOSelector`` from an observation.

alpha = 2, beta = 3, gamma = 0.5; three models, two clusters.

Reactive, ``J_i = alpha E_i + beta V_i + gamma C_i`` with E = (0.3, 0.2, 0.1),
V = (0.01, 0.05, 0.02), C = (0.1, 0.4, 0.9):

- J_0 = 0.6 + 0.03 + 0.05 = 0.68
- J_1 = 0.4 + 0.15 + 0.20 = 0.75
- J_2 = 0.2 + 0.06 + 0.45 = 0.71

argmin 0; without the beta term (0.65, 0.60, 0.65) it would be 1.

Proactive, ``J_i = sum_k p_k [alpha E_ik + beta V_ik + gamma C_i]`` with p = (0.25, 0.75),
E_k = ((0.1, 0.5), (0.2, 0.3), (0.2, 0.1)), V_k = ((0.02, 0.10), (0.04, 0.02), (0.01, 0.08)):

- model 0: alpha E + beta V per cluster (0.26, 1.30), weighted 0.065 + 0.975 = 1.04, + 0.05
  = 1.09
- model 1: (0.52, 0.66) -> 0.13 + 0.495 = 0.625, + 0.20 = 0.825
- model 2: (0.43, 0.44) -> 0.1075 + 0.33 = 0.4375, + 0.45 = 0.8875

argmin 1; without the beta term (0.85, 0.75, 0.70) it would be 2. With p = (0.5, 0.25),
which sums to 0.75, the cost term is gamma C_i x 0.75: model 0 scores 0.13 + 0.325 +
0.0375 = 0.4925.
"""

import numpy as np
import pytest

from ado_gym.envs.observation import pack_competence
from ado_gym.orchestration.score import proactive_scores, reactive_scores, select
from ado_gym.policies.ado import ADOSelector

ALPHA, BETA, GAMMA = 2.0, 3.0, 0.5
E = np.array([0.3, 0.2, 0.1])
V = np.array([0.01, 0.05, 0.02])
C = np.array([0.1, 0.4, 0.9])
E_K = np.array([[0.1, 0.5], [0.2, 0.3], [0.2, 0.1]])
V_K = np.array([[0.02, 0.10], [0.04, 0.02], [0.01, 0.08]])
P_FUTURE = np.array([0.25, 0.75])

REACTIVE = [0.68, 0.75, 0.71]
PROACTIVE = [1.09, 0.825, 0.8875]


def test_reactive_scores_by_hand():
    J = reactive_scores(E, V, C, ALPHA, BETA, GAMMA)
    np.testing.assert_allclose(J, REACTIVE, rtol=1e-12)
    assert select(J, C) == 0


def test_proactive_scores_by_hand():
    J = proactive_scores(E_K, V_K, C, P_FUTURE, ALPHA, BETA, GAMMA)
    np.testing.assert_allclose(J, PROACTIVE, rtol=1e-12)
    assert select(J, C) == 1
    partial = proactive_scores(E_K, V_K, C, np.array([0.5, 0.25]), ALPHA, BETA, GAMMA)
    assert partial[0] == pytest.approx(0.4925, rel=1e-12)


def test_the_selector_scores_and_picks_from_the_observation():
    obs = {**pack_competence(E, V, C, E_K, V_K), "terrain_ahead": P_FUTURE.astype(np.float32)}
    reactive = ADOSelector(False, ALPHA, BETA, GAMMA)
    proactive = ADOSelector(True, ALPHA, BETA, GAMMA)
    # the observation is float32: the hand values to its rounding
    np.testing.assert_allclose(reactive.scores(obs), REACTIVE, rtol=1e-6)
    np.testing.assert_allclose(proactive.scores(obs), PROACTIVE, rtol=1e-6)
    assert reactive.select(obs, {}) == 0 and proactive.select(obs, {}) == 1
