"""The terramechanics of ``terrain.soil``: Bekker's formulas and the dig-in state."""

import numpy as np
import pytest

from ado_gym.terrain.soil import (
    DRY_SAND,
    SANDY_LOAM,
    Soil,
    bulldozing_resistance,
    compaction_resistance,
    resistance,
    sinkage_step,
    slip_ratio,
    static_sinkage,
)

WIDTH, DIAMETER, LOAD = 0.045, 0.12, 6.03  # the crawler's tyre and a quarter of its weight


def test_static_sinkage_and_compaction_follow_bekker():
    # Wong eq. 2.53 by hand for dry sand: n 1.1, k_c + b k_phi = 990 + 0.045 * 1528430
    k = 990.0 + WIDTH * 1528430.0
    z0 = (3 * LOAD / ((3 - 1.1) * k * np.sqrt(DIAMETER))) ** (2 / 3.2)
    assert static_sinkage(DRY_SAND, LOAD, WIDTH, DIAMETER) == pytest.approx(z0)
    assert 0.005 < z0 < 0.01  # a few millimetres under a 6 N wheel
    assert compaction_resistance(DRY_SAND, z0, WIDTH) == pytest.approx(k * z0**2.1 / 2.1)
    # firmer soil, smaller sinkage; more load, more sinkage
    assert static_sinkage(SANDY_LOAM, LOAD, WIDTH, DIAMETER) < z0
    assert static_sinkage(DRY_SAND, 2 * LOAD, WIDTH, DIAMETER) > z0


def test_bulldozing_is_rankine_passive_pressure_and_zero_without_a_rut():
    k_p = np.tan(np.radians(45 + 28 / 2)) ** 2
    z = 0.03
    expected = WIDTH * (2 * 1040.0 * np.sqrt(k_p) * z + 0.5 * 15700.0 * k_p * z * z)
    assert bulldozing_resistance(DRY_SAND, z, WIDTH) == pytest.approx(expected)
    assert bulldozing_resistance(DRY_SAND, -0.01, WIDTH) == 0.0
    rest = static_sinkage(DRY_SAND, LOAD, WIDTH, DIAMETER)
    assert resistance(DRY_SAND, rest, rest, WIDTH) == pytest.approx(
        compaction_resistance(DRY_SAND, rest, WIDTH)
    )
    # a 4 cm rut resists more than the crawler's wheel can push (mu N = 0.55 * 6 N)
    assert resistance(DRY_SAND, rest + 0.04, rest, WIDTH) > 0.55 * LOAD


def test_slip_ratio():
    np.testing.assert_allclose(
        slip_ratio([1.0, 1.0, 1.0, 0.0, -1.0, 1.0], [1.0, 0.5, 0.0, 0.3, -0.5, 2.0]),
        [0.0, 0.5, 1.0, 0.0, 0.5, 0.0],
    )


def test_a_spinning_wheel_digs_in_and_a_rolling_one_climbs_out():
    rest = np.full(4, 0.007)
    dt = 1 / 240
    z = rest.copy()
    for _ in range(240):  # one second spinning in place at 1.6 m/s rim speed
        z = sinkage_step(DRY_SAND, z, rest, np.full(4, 1.6), np.zeros(4), dt)
    assert np.all(z > rest + 0.05) and np.all(z <= DRY_SAND.max_m)
    dug = z.copy()
    for _ in range(240):  # one second rolling at 1 m/s without slip: 3.3 relax lengths
        z = sinkage_step(DRY_SAND, z, rest, np.full(4, 1.0), np.full(4, 1.0), dt)
    np.testing.assert_allclose(z - rest, (dug - rest) * np.exp(-1.0 / DRY_SAND.relax_m), rtol=1e-6)
    # below the onset slip nothing digs; standing still keeps the rut
    still = sinkage_step(DRY_SAND, dug, rest, np.zeros(4), np.zeros(4), dt)
    np.testing.assert_array_equal(still, dug)
    moderate = sinkage_step(DRY_SAND, rest, rest, np.full(4, 1.0), np.full(4, 0.6), dt)
    np.testing.assert_array_equal(moderate, rest)


def test_soil_rejects_bad_parameters():
    good = dict(
        n=1.0,
        k_c=1.0,
        k_phi=1.0,
        cohesion=0.0,
        friction_deg=30.0,
        unit_weight=1.0,
        dig_rate=0.0,
        slip_onset=0.5,
        relax_m=0.1,
        max_m=0.05,
    )
    Soil(**good)
    for key, bad in (("n", 0.0), ("slip_onset", 1.0), ("dig_rate", -1.0), ("max_m", 0.0)):
        with pytest.raises(ValueError, match=key if key != "dig_rate" else "dig_rate"):
            Soil(**{**good, key: bad})
