"""Terramechanics of a rigid wheel on deformable soil (Bekker, Wong), per wheel and pure numpy.

What a soft class does to a wheel, every physics substep (``sim.wheel_terrain`` applies it;
this module is the physics, pure numpy):

- **static sinkage** under the wheel's normal load ``W`` (Bekker's rigid-wheel formula,
  Wong, *Theory of Ground Vehicles*, 4th ed., eq. 2.53)::

      z0 = (3 W / ((3 - n) (k_c + b k_phi) sqrt(D))) ** (2 / (2 n + 1))

- **slip sinkage** (dig-in): a driven wheel that slips excavates the soil under it, so its
  sinkage grows with the slipped distance, ``dz/dt = dig_rate * f(i) * (omega r - v)``,
  with ``f(i) = ((i - slip_onset) / (1 - slip_onset))^2`` above the onset slip: slow at
  the moderate slip of driving on loose ground, fast when the wheel spins in place. A
  wheel that rolls climbs back out of its rut toward ``z0``: the excess decays by 1/e
  every ``relax_m`` of travel. Sinkage is capped at the depth of the loose layer,
  ``max_m``. This is the positive feedback that strands vehicles in sand: on a slope or
  out of a pit the wheels slip, the ruts deepen, the resistance grows, the vehicle slows
  and the ruts stop relaxing, until the chassis rests on the surface (belly contact);

- **resistance**: Bekker's compaction resistance at the static sinkage,
  ``R_c = (k_c + b k_phi) z0^(n + 1) / (n + 1)`` (Wong eq. 2.55 with the pressure-sinkage
  law ``p = (k_c / b + k_phi) z^n``), plus the passive earth pressure of the soil the sunk
  wheel pushes ahead in its rut, of depth ``z - z0`` (Rankine, the bulldozing term of
  Wong section 2.4): ``R_b = b (2 c sqrt(K_p) z_r + gamma K_p z_r^2 / 2)`` with
  ``K_p = tan^2(45 deg + phi / 2)``.

Parameters come from Wong's table of measured soil values (Table 2.3): the sand is "dry
sand" of the Land Locomotion Laboratory, the stone dust "sandy loam" (Michigan); unit
weights are those of dry sand and compacted fines. The dig-in rate, the onset slip and
the relaxation length are not in that table; they are chosen so that a 1/10-scale crawler
spinning its wheels in dry sand sinks about a wheel radius within a second or two, which
is what such crawlers do, while driving across level sand only slows it.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from ado_gym.config import check_number


@dataclasses.dataclass(frozen=True)
class Soil:
    """Bekker pressure-sinkage and dig-in parameters of a deformable class.

    Attributes:
        n: sinkage exponent (dimensionless).
        k_c: cohesive modulus, N / m^(n + 1).
        k_phi: frictional modulus, N / m^(n + 2).
        cohesion: c, Pa. friction_deg: internal friction angle phi, degrees.
        unit_weight: gamma, N / m^3.
        dig_rate: sinkage per metre of slipped rim travel at full slip, m / m.
        slip_onset: slip ratio below which the wheel does not dig, in [0, 1).
        relax_m: rolling travel over which a rut's extra sinkage decays by 1/e, m.
        max_m: depth of the loose layer: the sinkage cap, m.
    """

    n: float
    k_c: float
    k_phi: float
    cohesion: float
    friction_deg: float
    unit_weight: float
    dig_rate: float
    slip_onset: float
    relax_m: float
    max_m: float

    def __post_init__(self) -> None:
        for name in ("n", "k_c", "k_phi", "friction_deg", "unit_weight", "relax_m", "max_m"):
            check_number(f"Soil.{name}", getattr(self, name), 0.0, low_open=True)
        for name in ("dig_rate", "cohesion"):
            check_number(f"Soil.{name}", getattr(self, name), 0.0)
        check_number("Soil.slip_onset", self.slip_onset, 0.0, 1.0, high_open=True)


#: Dry sand (Land Locomotion Laboratory; Wong Table 2.3: n 1.1, k_c 0.99 kN/m^(n+1),
#: k_phi 1528.43 kN/m^(n+2), c 1.04 kPa, phi 28 deg; dry sand weighs about 15.7 kN/m^3).
#: Loose and deep enough to strand the crawler.
DRY_SAND = Soil(
    n=1.1,
    k_c=0.99e3,
    k_phi=1528.43e3,
    cohesion=1.04e3,
    friction_deg=28.0,
    unit_weight=15.7e3,
    dig_rate=0.05,
    slip_onset=0.5,
    relax_m=0.3,
    max_m=0.09,
)
#: Sandy loam (Michigan; Wong Table 2.3: n 0.7, k_c 5.27, k_phi 1515.04, c 1.72 kPa,
#: phi 29 deg; about 17 kN/m^3 compacted): firm stone dust that ruts a little under a
#: spinning wheel.
SANDY_LOAM = Soil(
    n=0.7,
    k_c=5.27e3,
    k_phi=1515.04e3,
    cohesion=1.72e3,
    friction_deg=29.0,
    unit_weight=17.0e3,
    dig_rate=0.01,
    slip_onset=0.5,
    relax_m=0.2,
    max_m=0.008,
)


def static_sinkage(soil: Soil, load: np.ndarray, width: float, diameter: float) -> np.ndarray:
    """Bekker's rigid-wheel sinkage (m) under normal loads ``load`` (N), any shape.

    Args:
        width: tyre width b, m. diameter: wheel diameter D, m.
    """
    n = soil.n
    w = np.maximum(np.asarray(load, dtype=np.float64), 0.0)
    base = 3.0 * w / ((3.0 - n) * (soil.k_c + width * soil.k_phi) * np.sqrt(diameter))
    return base ** (2.0 / (2.0 * n + 1.0))


def compaction_resistance(soil: Soil, sinkage: np.ndarray, width: float) -> np.ndarray:
    """Bekker's compaction resistance (N) of a wheel sunk ``sinkage`` m (any shape)."""
    z = np.maximum(np.asarray(sinkage, dtype=np.float64), 0.0)
    return (soil.k_c + width * soil.k_phi) * z ** (soil.n + 1.0) / (soil.n + 1.0)


def bulldozing_resistance(soil: Soil, rut: np.ndarray, width: float) -> np.ndarray:
    """Passive earth pressure (N) on the soil a wheel pushes in a rut ``rut`` m deep."""
    z = np.maximum(np.asarray(rut, dtype=np.float64), 0.0)
    k_p = np.tan(np.radians(45.0 + soil.friction_deg / 2.0)) ** 2
    return width * (2.0 * soil.cohesion * np.sqrt(k_p) * z + 0.5 * soil.unit_weight * k_p * z * z)


def resistance(soil: Soil, sinkage: np.ndarray, rest: float, width: float) -> np.ndarray:
    """Total soil resistance (N) of wheels sunk ``sinkage`` m where the static sinkage is
    ``rest`` m: compaction at the static sinkage plus bulldozing in the rut beyond it."""
    z = np.asarray(sinkage, dtype=np.float64)
    return compaction_resistance(soil, np.minimum(z, rest), width) + bulldozing_resistance(
        soil, z - rest, width
    )


def slip_ratio(rim_speed: np.ndarray, ground_speed: np.ndarray) -> np.ndarray:
    """Driving slip ``i = (omega r - v) / (omega r)`` in [0, 1] (0 when braking or still).

    Args:
        rim_speed: omega r, m/s (signed, forward positive). ground_speed: the wheel centre's
            velocity along the wheel's heading, m/s.
    """
    rim = np.asarray(rim_speed, dtype=np.float64)
    v = np.asarray(ground_speed, dtype=np.float64)
    mag = np.abs(rim)
    # drive in the rim's direction: slip is how much of the rim speed is not ground speed
    along = np.sign(rim) * v
    with np.errstate(invalid="ignore", divide="ignore"):
        i = np.where(mag > 1e-3, (mag - along) / np.maximum(mag, 1e-3), 0.0)
    return np.clip(i, 0.0, 1.0)


def sinkage_step(
    soil: Soil,
    sinkage: np.ndarray,
    rest: np.ndarray,
    rim_speed: np.ndarray,
    ground_speed: np.ndarray,
    dt: float,
) -> np.ndarray:
    """Advance the wheels' sinkage by ``dt`` s (explicit, stable for the simulator's step).

    Args:
        sinkage: (4,) current sinkage, m. rest: (4,) static sinkage under the current load
            (``static_sinkage``), m. rim_speed, ground_speed: as in ``slip_ratio``, m/s.

    Returns:
        (4,) new sinkage in [rest, max_m], m.
    """
    z = np.asarray(sinkage, dtype=np.float64)
    rest = np.minimum(np.asarray(rest, dtype=np.float64), soil.max_m)
    i = slip_ratio(rim_speed, ground_speed)
    drive = np.clip((i - soil.slip_onset) / (1.0 - soil.slip_onset), 0.0, 1.0) ** 2
    slipped = np.maximum(np.abs(rim_speed) - np.sign(rim_speed) * ground_speed, 0.0)
    dig = soil.dig_rate * drive * slipped * dt
    # rolling forward or back lifts the wheel out of its rut; the excess decays exponentially
    # in travelled distance, so a wheel standing still keeps its rut
    travel = np.abs(np.asarray(ground_speed, dtype=np.float64)) * dt
    excess = np.maximum(z - rest, 0.0) * np.exp(-travel / soil.relax_m)
    return np.clip(rest + excess + dig, rest, soil.max_m)
