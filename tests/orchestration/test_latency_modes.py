"""Latency modes are ``LatencyMode`` classes in ``LATENCY_MODES``: a mode registered there
is accepted by the spec check, charged by ``LatencyModel`` and used by the env."""

import gymnasium as gym
import pytest

import ado_gym  # noqa: F401  (registers the env ids)
from ado_gym.errors import ConfigError
from ado_gym.orchestration.latency import (
    JETSON_MS,
    LATENCY_MODES,
    JetsonLatency,
    LatencyModel,
    check_latency_spec,
    latency_mode,
)


class ScaledJetson(JetsonLatency):
    """The Jetson figures times ``scaled:FACTOR``, and no overhead."""

    argument = "FACTOR"
    charges_overhead = False

    def plan_s(self, nominal_s: float, measured_s: float) -> float:
        return nominal_s * float(self.value)

    def overhead_s(self, charged_s: float, measured_s: float) -> float:
        return 0.0


@pytest.fixture
def scaled(monkeypatch):
    monkeypatch.setitem(LATENCY_MODES, "scaled", ScaledJetson)


def test_a_registered_mode_is_checked_built_and_charged(scaled):
    assert check_latency_spec("scaled:0.5") == "scaled:0.5"
    mode = latency_mode("scaled:0.5")
    assert isinstance(mode, ScaledJetson) and mode.value == "0.5"
    latency = LatencyModel("scaled:0.5", ["M1", "M2", "M3"])
    assert latency.mode.value == "0.5"
    assert latency.of(2, measured_s=0.123) == pytest.approx(JETSON_MS["M3"] / 1000 * 0.5)
    assert latency.nominal(0) == pytest.approx(JETSON_MS["M1"] / 1000)  # the expected figure
    assert latency.overhead(1, [0, 1, 2], measured_s=0.1) == 0.0
    # the list of valid specs in the error names it, with its argument
    with pytest.raises(
        ConfigError, match=r"valid: jetson, measured, zero, profile:PATH, scaled:FACTOR"
    ):
        check_latency_spec("scaled")  # the mode takes an argument
    with pytest.raises(ConfigError, match="unknown latency model 'jetson:2'"):
        check_latency_spec("jetson:2")  # and jetson takes none


def test_the_env_charges_a_registered_mode(scaled):
    env = gym.make("ADOOffroadFast-v0", latency="scaled:0.25", planner="lite", max_seconds=2.0)
    try:
        env.reset(seed=0)
        _, _, _, _, info = env.step(2)
        assert info["latency_ms"] == pytest.approx(JETSON_MS["M3"] * 0.25)
        assert info["overhead_ms"] == 0.0
    finally:
        env.close()


def test_unregistered_modes_are_refused_and_the_shipped_ones_keep_their_charges():
    with pytest.raises(ConfigError, match="valid: jetson, measured, zero, profile:PATH$"):
        check_latency_spec("scaled:0.5")
    for bad in ("", "profile:", 3, None):
        with pytest.raises(ConfigError, match="unknown latency model"):
            check_latency_spec(bad)
    names = ["M1", "M2", "M3"]
    zero, measured, jetson = (LatencyModel(s, names) for s in ("zero", "measured", "jetson"))
    assert zero.of(1, 0.2) == 0.0 and zero.overhead(1, [0], 0.2) == 0.0
    assert measured.of(1, 0.2) == 0.2 and measured.overhead(1, [0], 0.3) == 0.3
    assert measured.nominal(1) == 0.0 and not measured.mode.reproducible
    assert jetson.of(1, 0.2) == pytest.approx(JETSON_MS["M2"] / 1000)
    charged = jetson.perception_frame_s + jetson.replay_s[0] + jetson.replay_s[2]
    assert jetson.overhead(1, [0, 2], 5.0) == charged > 0
    assert not zero.mode.charges_overhead and jetson.mode.charges_overhead


class Jittered(JetsonLatency):
    """A mode that is not reproducible (as ``measured``)."""

    reproducible = False


def test_a_registered_modes_reproducibility_is_what_branches_check(monkeypatch):
    from ado_gym.eval.branches import make_env

    monkeypatch.setitem(LATENCY_MODES, "jittered", Jittered)
    with pytest.raises(ConfigError, match="latency='jittered' does not reproduce"):
        make_env(env_kwargs={"latency": "jittered"})  # refused before the world is built
    with pytest.raises(ConfigError, match="latency='measured'"):
        make_env(env_kwargs={"latency": "measured"})
