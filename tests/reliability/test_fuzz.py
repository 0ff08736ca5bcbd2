"""Property-based tests: whatever a user passes, the result is valid or a one-line AdoGymError.

Cheap targets only (no world is built): ``EnvConfig`` construction from env kwargs, the
env-kwargs check of the batch commands, the action check of ``env.step``, selector specs
``name:key=value`` and the counts of the library entry points.
"""

import json
import math

import numpy as np
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from ado_gym.envs.ado_offroad import ADOOffroadEnv
from ado_gym.envs.config import EnvConfig
from ado_gym.errors import AdoGymError, ConfigError
from ado_gym.eval.batch import check_env_kwargs
from ado_gym.policies.base import SELECTORS, make_selector, parameters, selector_names

FAST = settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])

#: Values a user (or a JSON file) might put anywhere.
ANY = st.one_of(
    st.none(),
    st.booleans(),
    st.integers(-(10**12), 10**12),
    st.floats(allow_nan=True, allow_infinity=True),
    st.text(max_size=12),
    st.sampled_from(
        ["testbed", "fast", "paper", "camera", "jetson", "profile:", "zero", "1", "nan", "no", ""]
    ),
    st.lists(st.integers(-3, 3), max_size=3),
    st.dictionaries(st.text(max_size=5), st.integers(), max_size=2),
)
FIELDS = [f for f in EnvConfig.__dataclass_fields__]
ENV_KWARGS = st.dictionaries(st.sampled_from(FIELDS + ["colour", "reward.time"]), ANY, max_size=4)


def _one_line(exc: Exception) -> None:
    assert str(exc) and "\n" not in str(exc)


def _valid(cfg: EnvConfig) -> None:
    """What every accepted config must satisfy (what the env relies on)."""
    for name in ("speed_limit_gain", "eta", "lam", "max_seconds", "stuck_seconds"):
        v = getattr(cfg, name)
        assert not isinstance(v, bool) and math.isfinite(v), name
    for name in ("decision_every", "inactive_every", "window"):
        v = getattr(cfg, name)
        assert isinstance(v, int) and not isinstance(v, bool) and v >= 1, name
    assert 0 < cfg.eta <= 1 and 0 < cfg.lam <= 1 and cfg.speed_limit_gain >= 0
    assert isinstance(cfg.image_obs, bool)
    for v in vars(cfg.reward).values():
        assert not isinstance(v, bool) and math.isfinite(v) and v >= 0


@FAST
@given(ENV_KWARGS)
def test_env_kwargs_give_a_valid_config_or_a_config_error(kwargs):
    try:
        cfg = EnvConfig.from_kwargs(**kwargs)
    except ConfigError as exc:
        _one_line(exc)
    else:
        _valid(cfg)


@FAST
@given(
    st.dictionaries(
        st.sampled_from(["progress", "time", "error", "compute", "failure", "goal", "gain"]),
        ANY,
        max_size=3,
    )
)
def test_reward_weights_are_checked_at_construction(reward):
    try:
        cfg = EnvConfig.from_kwargs(reward=reward)
    except ConfigError as exc:
        _one_line(exc)
        assert "reward" in str(exc)
    else:
        _valid(cfg)


JSON = st.recursive(
    st.one_of(st.none(), st.booleans(), st.integers(), st.floats(), st.text(max_size=6)),
    lambda inner: (
        st.lists(inner, max_size=3)
        | st.dictionaries(st.sampled_from(FIELDS + ["x"]), inner, max_size=3)
    ),
    max_leaves=6,
)


@FAST
@given(JSON, st.sampled_from(["ADOOffroadFast-v0", "ADOOffroad-v0", "CartPole-v1"]))
def test_env_kwargs_json_of_the_batch_commands(value, env_id):
    text = json.dumps(value)  # what --env-kwargs holds once parsed
    try:
        check_env_kwargs(env_id, json.loads(text))
    except ConfigError as exc:
        _one_line(exc)


def _stub(budgets=None, reference_budget=None) -> ADOOffroadEnv:
    """An env with M1-M3 and ``budgets``, built without a world: enough to check actions."""
    env = ADOOffroadEnv.__new__(ADOOffroadEnv)
    env.n, env.model_names = 3, ("M1", "M2", "M3")
    env.budgets, env.reference_budget = budgets, reference_budget
    return env


_STUB = _stub()
#: The joint action (model, budget) over two budgets; a bare model index plays budget 1.
_JOINT = _stub(((64, 10), (128, 15)), 1)
ACTIONS = st.one_of(
    ANY,
    st.integers(-5, 8).map(np.int64),
    st.floats(width=32).map(np.float32),
    st.lists(st.integers(0, 2), min_size=0, max_size=3).map(np.array),
    st.integers(0, 2).map(lambda i: np.array([[i]])),
)


@settings(max_examples=300, deadline=None)
@given(ACTIONS)
def test_actions_are_a_model_index_or_an_error(action):
    try:
        a, budget = _STUB._check_action(action)
    except AdoGymError as exc:
        _one_line(exc)
    else:
        assert isinstance(a, int) and 0 <= a < 3 and budget is None


@settings(max_examples=300, deadline=None)
@given(st.one_of(ACTIONS, st.lists(st.integers(-2, 4), min_size=2, max_size=2).map(np.array)))
def test_joint_actions_are_a_model_and_budget_or_an_error(action):
    try:
        a, budget = _JOINT._check_action(action)
    except AdoGymError as exc:
        _one_line(exc)
    else:
        assert isinstance(a, int) and 0 <= a < 3 and budget in (0, 1)
        if np.size(action) == 2:
            assert (a, budget) == tuple(int(v) for v in np.asarray(action))
        else:
            assert budget == 1  # a bare model index: the reference budget


NAMES = [n for n in selector_names() if n not in ("ppo", "dqn")]  # ppo/dqn read files


@st.composite
def specs(draw):
    name = draw(st.sampled_from(NAMES + ["nope", ""]))
    keys = list(parameters(SELECTORS[name]) if name in SELECTORS else ()) + ["zzz"]
    items = draw(
        st.lists(
            st.tuples(
                st.sampled_from(keys),
                st.sampled_from(
                    ["0", "1", "-1", "0.5", "nan", "inf", "-inf", "1e400", "x", "", "2", "10"]
                ),
            ),
            max_size=3,
        )
    )
    sep = draw(st.sampled_from([":", ":", "::", ""]))
    return name + (sep + ",".join(f"{k}={v}" for k, v in items) if items else "")


@FAST
@given(specs())
def test_selector_specs_build_a_selector_or_a_config_error(spec):
    try:
        sel = make_selector(spec)
    except AdoGymError as exc:
        _one_line(exc)
    else:
        assert hasattr(sel, "select") and hasattr(sel, "name")


@FAST
@given(st.text(max_size=30))
def test_arbitrary_selector_text(text):
    try:
        make_selector(text)
    except AdoGymError as exc:
        _one_line(exc)


@FAST
@given(ANY, ANY, ANY)
def test_counts_of_the_entry_points_are_checked_first(seconds, seeds, px):
    """``collect``, ``drive-table`` and ``render-course`` refuse bad numbers before any
    episode is driven (their checks run first; valid numbers are not driven here)."""
    from ado_gym.config import check_number

    for name, value, kw in (
        ("--seconds", seconds, {"low": 0.0, "low_open": True}),
        ("--seeds", seeds, {"low": 1, "integer": True}),
        ("px_per_m", px, {"low": 0.0, "high": 1024, "low_open": True}),
    ):
        try:
            v = check_number(name, value, **kw)
        except ConfigError as exc:
            _one_line(exc)
            assert name in str(exc)
        else:
            assert not isinstance(v, bool) and math.isfinite(v)
