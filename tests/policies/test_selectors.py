import numpy as np
import pytest

from ado_gym.errors import ConfigError
from ado_gym.orchestration.competence import CompetenceMap
from ado_gym.orchestration.score import proactive_scores, reactive_scores, select
from ado_gym.policies.base import make_selector, selector_names


def obs_from(cm: CompetenceMap, p_ahead):
    e_k, v_k = cm.estimates()
    return {
        "competence": np.concatenate([cm.E, cm.V, cm.C]).astype(np.float32),
        "competence_map": np.concatenate([e_k.ravel(), v_k.ravel()]).astype(np.float32),
        "terrain_ahead": np.asarray(p_ahead, np.float32),
    }


def test_ado_selectors_reproduce_the_orchestrator_argmin():
    rng = np.random.default_rng(0)
    cm = CompetenceMap(("M1", "M2", "M3"), 5, eta=0.3)
    for _ in range(50):
        i = int(rng.integers(3))
        cm.update_error(i, float(rng.uniform(0.05, 0.8)), rng.dirichlet(np.ones(5)))
    cm.C[:] = [0.135, 0.625, 0.87]
    for _ in range(20):
        p = rng.dirichlet(np.ones(5))
        a, b, g = rng.uniform(0, 1), rng.uniform(0, 3), rng.uniform(0, 1)
        obs = obs_from(cm, p)
        reactive = make_selector(f"ado-reactive:alpha={a},beta={b},gamma={g}")
        proactive = make_selector(f"ado-proactive:alpha={a},beta={b},gamma={g}")
        e_k, v_k = cm.estimates()
        # float32 observations: compare with the orchestrator on the same rounded inputs
        E, V, C = (x.astype(np.float32).astype(np.float64) for x in (cm.E, cm.V, cm.C))
        assert reactive.select(obs, {}) == select(reactive_scores(E, V, C, a, b, g), C)
        Ek = e_k.astype(np.float32).astype(np.float64)
        Vk = v_k.astype(np.float32).astype(np.float64)
        pf = p.astype(np.float32).astype(np.float64)
        assert proactive.select(obs, {}) == select(proactive_scores(Ek, Vk, C, pf, a, b, g), C)


def test_fixed_selectors():
    for i, name in enumerate(("fixed-m1", "fixed-m2", "fixed-m3")):
        assert make_selector(name).select({}, {}) == i


def test_a_fixed_arm_plays_its_model_and_budget_on_the_joint_env():
    joint = {"active_model": np.zeros(3, np.float32), "active_budget": np.zeros(8, np.float32)}
    action = make_selector("fixed-m3:budget=4").select(joint, {})
    assert action.tolist() == [2, 4] and action.dtype == np.int64
    assert make_selector("fixed-m3").select(joint, {}) == 2  # bare: the reference budget
    with pytest.raises(ConfigError, match="needs a joint-action env .* this env has 0"):
        make_selector("fixed-m3:budget=4").select({"active_model": np.zeros(3)}, {})
    with pytest.raises(ConfigError, match="at least 9 budgets"):
        make_selector("fixed-m3:budget=8").select(joint, {})
    for bad in ("-1", "1.5", "x"):
        with pytest.raises(ConfigError, match="budget is an index"):
            make_selector(f"fixed-m3:budget={bad}")


def test_bad_names_and_parameters_list_the_valid_ones():
    with pytest.raises(ValueError, match="valid selectors: ado-proactive, ado-reactive"):
        make_selector("genius")
    with pytest.raises(ValueError, match="no parameter 'delta'; valid: alpha, beta, gamma"):
        make_selector("ado-proactive:delta=1")
    with pytest.raises(ValueError, match="key=value"):
        make_selector("ado-reactive:alpha")
    with pytest.raises(ValueError, match="alpha must be a finite number >= 0"):
        make_selector("ado-reactive:alpha=-1")
    assert "fixed-m2" in selector_names()


def test_registry_has_every_selector_of_the_benchmark():
    assert set(selector_names()) >= {
        "fixed-m1",
        "fixed-m2",
        "fixed-m3",
        "ado-reactive",
        "ado-proactive",
        "egreedy",
        "ucb1",
        "thompson",
        "linucb",
        "hedge",
        "ppo",
        "dqn",
        "random",
        "oracle",
    }


def test_shipped_ppo_selector_loads():
    sel = make_selector("ppo")
    assert sel.name == "ppo" and sel.observation_space["competence"].shape == (9,)


class AlwaysLast:
    """A selector of a user's own, built from its entry point."""

    def __init__(self, n: int = 3, label: str = "last") -> None:
        self.n, self.name = n, label

    def reset(self, seed=None):
        pass

    def select(self, obs, info):
        return self.n - 1

    def update(self, obs, action, reward, next_obs, info):
        pass


def test_user_entry_points_build_selectors_with_parameters():
    sel = make_selector("tests.policies.test_selectors:AlwaysLast:n=2,label=mine")
    assert sel.select({}, {}) == 1 and sel.name == "mine"
    assert make_selector("tests.policies.test_selectors:AlwaysLast").select({}, {}) == 2
    with pytest.raises(ValueError, match="no parameter 'k'; valid: n, label"):
        make_selector("tests.policies.test_selectors:AlwaysLast:k=1")
    with pytest.raises(ValueError, match="cannot import no_such_pkg"):
        make_selector("no_such_pkg.mod:Cls")
    with pytest.raises(ValueError, match="has no attribute 'Nope'"):
        make_selector("tests.policies.test_selectors:Nope")


def test_the_registry_imports_no_selector_module_until_one_is_built():
    import subprocess
    import sys

    code = (
        "import sys; from ado_gym.policies.base import SELECTORS, selector_names; "
        "selector_names(); "
        "print(sorted(m for m in sys.modules if m.startswith('ado_gym.policies.')))"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "['ado_gym.policies.base']"
    from ado_gym.policies.base import SELECTORS, load_entry_point

    for name, entry in SELECTORS.items():  # every entry point resolves
        assert callable(load_entry_point(entry.entry_point)), name


def test_ado_weights_from_a_sweep_file(tmp_path):
    import json

    doc = {
        "operating_point": {"mode": "reactive", "alpha": 0.29, "beta": 0.0, "gamma": 0.08},
        "modes": {"proactive": {"knee": {"alpha": 0.7, "beta": 0.0, "gamma": 0.19}}},
    }
    (tmp_path / "sweep.json").write_text(json.dumps(doc))
    reactive = make_selector(f"ado-reactive:from={tmp_path}")
    proactive = make_selector(f"ado-proactive:from={tmp_path / 'sweep.json'}")
    assert (reactive.alpha, reactive.beta, reactive.gamma) == (0.29, 0.0, 0.08)
    assert (proactive.alpha, proactive.gamma) == (0.7, 0.19)
    assert reactive.name == f"ado-reactive:from={tmp_path}"
    del doc["modes"]
    (tmp_path / "sweep.json").write_text(json.dumps(doc))
    with pytest.raises(ValueError, match="has no proactive sweep"):
        make_selector(f"ado-proactive:from={tmp_path}")


def test_ado_on_the_joint_action_scores_model_budget_pairs():
    """J_ib = alpha E_i + beta V_i + gamma C_ib: the pair argmin; competence is shared by a
    model's budgets, so with gamma > 0 each model's cheapest budget wins."""
    rng = np.random.default_rng(1)
    cm = CompetenceMap(("M1", "M2", "M3"), 5, eta=0.3)
    for _ in range(50):
        cm.update_error(
            int(rng.integers(3)), float(rng.uniform(0.05, 0.8)), rng.dirichlet(np.ones(5))
        )
    cm.C[:] = [0.135, 0.625, 0.87]
    # C_ib for two budgets: half and the full reference latency
    cost = np.stack([0.5 * cm.C, cm.C], axis=1)  # (n, B)
    for mode in ("reactive", "proactive"):
        obs = obs_from(cm, rng.dirichlet(np.ones(5)))
        obs["active_model"] = np.zeros(3, np.float32)
        obs["budget_cost"] = cost.ravel().astype(np.float32)
        sel = make_selector(f"ado-{mode}:alpha=1,beta=0,gamma=0.5")
        J = sel.scores(obs, cost)
        assert J.shape == (3, 2)
        i, b = sel.select(obs, {})
        assert (i, b) == np.unravel_index(np.argmin(J), J.shape) and b == 0
        # the model ADO picks at the cheap budget is the model-only argmin at those costs
        cheap = {**obs, "competence": np.concatenate([cm.E, cm.V, 0.5 * cm.C]).astype(np.float32)}
        cheap.pop("budget_cost")
        assert i == sel.select(cheap, {})
        fixed = make_selector(f"ado-{mode}:alpha=1,beta=0,gamma=0.5,budget=1")
        assert fixed.select(obs, {})[1] == 1
        with pytest.raises(ValueError, match="the env has 2 budgets"):
            make_selector(f"ado-{mode}:budget=2").select(obs, {})
