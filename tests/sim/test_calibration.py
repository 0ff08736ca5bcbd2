"""M1's bicycle constants are the simulator's measured step responses."""

import numpy as np
import pytest

from ado_gym.config import DynamicsConfig
from ado_gym.sim.calibration import fit_time_constant, step_response


def test_fit_time_constant_recovers_a_known_lag():
    t = np.arange(1, 51) * 0.02
    assert fit_time_constant(t, 2.0 * (1 - np.exp(-t / 0.12)), 2.0) == pytest.approx(0.12, abs=1e-3)


def test_dynamics_config_matches_the_measured_step_responses():
    """If the vehicle's physics changes, this says DynamicsConfig's lags are stale."""
    measured = step_response()
    cfg = DynamicsConfig()
    assert measured["speed_lag_s"] == pytest.approx(cfg.speed_lag, abs=0.01)
    assert measured["steer_lag_s"] == pytest.approx(cfg.steer_lag, abs=0.01)
    # the kinematic bicycle at the chassis centre predicts the sideslip within 10 %
    assert measured["sideslip_rad"] == pytest.approx(measured["bicycle_sideslip_rad"], rel=0.1)
    assert measured["sideslip_rad"] > 0.15  # a real slip, not noise
