import numpy as np
import pytest

from ado_gym.errors import ArtifactError
from ado_gym.orchestration.competence import CompetenceMap
from ado_gym.orchestration.score import proactive_scores, reactive_scores, select

NAMES = ("M1", "M2", "M3")


def test_ema_updates_follow_the_paper():
    cm = CompetenceMap(NAMES, 2, eta=0.1)
    p = np.array([0.75, 0.25])
    cm.update_error(0, 0.4, p)  # first estimate taken as is
    assert cm.E[0] == pytest.approx(0.4) and cm.V[0] == 0.0
    # cluster 0 (P = .75) takes its first value; cluster 1 (P = .25 < .5) stays unseen
    np.testing.assert_allclose(cm.E_k[0], [0.4, 0.0])
    np.testing.assert_allclose(cm.W_k[0], [0.75, 0.0])
    cm.update_error(0, 0.2, p)
    E = 0.9 * 0.4 + 0.1 * 0.2
    V = 0.9 * 0.0 + 0.1 * (0.2 - E) ** 2
    assert cm.E[0] == pytest.approx(E) and cm.V[0] == pytest.approx(V)
    e_k = (1 - 0.1 * 0.75) * 0.4 + 0.1 * 0.75 * 0.2
    v_k = 0.1 * 0.75 * (0.2 - e_k) ** 2
    assert cm.E_k[0, 0] == pytest.approx(e_k) and cm.V_k[0, 0] == pytest.approx(v_k)
    assert cm.E_k[0, 1] == 0.0 and cm.W_k[0, 1] == 0.0
    # once seen, a cluster follows the paper's weighted EMA for any P_k
    cm.update_error(0, 0.6, np.array([0.4, 0.6]))
    e_k1 = 0.6  # first value of cluster 1 (P = .6)
    e_k0 = (1 - 0.1 * 0.4) * e_k + 0.1 * 0.4 * 0.6
    np.testing.assert_allclose(cm.E_k[0], [e_k0, e_k1])
    assert cm.count[0] == 3 and cm.count[1] == 0


def test_uniform_responsibilities_do_not_imprint_every_cluster():
    cm = CompetenceMap(NAMES, 5, eta=0.05)
    cm.update_error(1, 0.33, np.full(5, 0.2))  # ground not seen yet: a start-up transient
    assert (cm.W_k[1] == 0).all()
    E_k, _ = cm.estimates()
    np.testing.assert_allclose(E_k[1], cm.E[1])  # unknown everywhere: the global value


def test_unknown_clusters_fall_back_to_the_global_estimate():
    cm = CompetenceMap(NAMES, 3, eta=0.2)
    cm.update_error(1, 0.3, np.array([1.0, 0.0, 0.0]))
    E_k, V_k = cm.estimates()
    assert E_k[1, 0] == pytest.approx(0.3)
    assert E_k[1, 2] == pytest.approx(cm.E[1])  # never seen: global value
    with pytest.raises(ValueError, match="shape"):
        cm.update_error(0, 0.1, np.ones(2))


def test_save_load_round_trip_and_mismatch_errors(tmp_path):
    cm = CompetenceMap(NAMES, 2, eta=0.05)
    cm.update_error(2, 0.11, np.array([0.3, 0.7]))
    cm.update_cost(2, 0.87)
    path = str(tmp_path / "cm.npz")
    cm.save(path)
    back = CompetenceMap.load(path, NAMES, 2)
    for k in ("E", "V", "C", "E_k", "V_k", "W_k", "count"):
        np.testing.assert_array_equal(getattr(back, k), getattr(cm, k))
    with pytest.raises(ValueError, match="made for models"):
        CompetenceMap.load(path, ("A", "B"), 2)
    with pytest.raises(ValueError, match="K=2"):
        CompetenceMap.load(path, NAMES, 5)
    with pytest.raises(ArtifactError, match="nope.npz is missing"):
        CompetenceMap.load(str(tmp_path / "nope.npz"))
    (tmp_path / "bad.npz").write_bytes(b"garbage")
    with pytest.raises(ArtifactError, match="bad.npz is corrupt"):
        CompetenceMap.load(str(tmp_path / "bad.npz"))


def test_reactive_and_proactive_scores():
    E, V, C = np.array([0.5, 0.2, 0.1]), np.array([0.05, 0.01, 0.0]), np.array([0.1, 0.6, 0.9])
    J = reactive_scores(E, V, C, 1.0, 2.0, 0.5)
    np.testing.assert_allclose(J, E + 2 * V + 0.5 * C)
    assert select(J, C) == int(np.argmin(J))
    E_k = np.array([[0.1, 0.9], [0.1, 0.3], [0.1, 0.15]])
    V_k = np.zeros((3, 2))
    # flat ahead: the cheap model; rough ahead: the accurate one
    easy = proactive_scores(E_k, V_k, C, np.array([1.0, 0.0]), 1.0, 0.0, 0.5)
    hard = proactive_scores(E_k, V_k, C, np.array([0.0, 1.0]), 1.0, 0.0, 0.5)
    assert select(easy, C) == 0 and select(hard, C) == 1
    np.testing.assert_allclose(hard, E_k[:, 1] + 0.5 * C)
    # batched over parameter grids
    alphas = np.array([0.0, 1.0])
    Jb = reactive_scores(E, V, C, alphas, 0.0, 1.0)
    assert Jb.shape == (2, 3)
    np.testing.assert_array_equal(select(Jb, C), [0, 0])


def test_ties_go_to_the_cheaper_model():
    assert select(np.array([1.0, 1.0, 1.0]), np.array([0.9, 0.1, 0.5])) == 1
