"""Terrain classes: physical parameters and procedural looks.

The five classes of the paper's testbed. Each carries what the simulator needs
to make the class *behave* differently (``sim/terrain_physics.py`` applies it
per wheel) and a recipe for how it *looks* (``terrain/texture.py`` paints it),
so camera-based perception has something real to classify.

Why these levers: friction alone barely changes a driven vehicle's motion,
so soft classes also get rolling resistance, a
velocity-dependent drag and compliant (sinking) contact, and rock gets
geometric roughness that the course generator writes into the heightfield.
"""

from __future__ import annotations

import dataclasses

from ado_gym.terrain.soil import DRY_SAND, SANDY_LOAM, Soil


@dataclasses.dataclass(frozen=True)
class TextureRecipe:
    """How a class is painted, in 8-bit RGB.

    Attributes:
        base_rgb: mean colour.
        blotch: amplitude of low-frequency colour variation (0-255 units).
        blotch_scale_px: correlation length of the blotches, texture pixels.
        grain: amplitude of per-pixel luminance noise (0-255 units).
        ripple: amplitude of a sinusoidal stripe pattern (sand ripples, grass rows).
        ripple_period_px: stripe period, texture pixels.
        speckle: fraction of pixels darkened (gravel, cracks between rocks).
        speckle_rgb: colour of the speckles.
    """

    base_rgb: tuple[int, int, int]
    blotch: float = 10.0
    blotch_scale_px: float = 6.0
    grain: float = 6.0
    ripple: float = 0.0
    ripple_period_px: float = 8.0
    speckle: float = 0.0
    speckle_rgb: tuple[int, int, int] = (40, 40, 40)


@dataclasses.dataclass(frozen=True)
class TerrainClass:
    """One semantic terrain class.

    Attributes:
        id: label value in a course's label grid.
        name: snake_case name.
        lateral_friction: Coulomb friction coefficient of the wheel contact (Bullet
            multiplies it with the ground body's 1.0).
        rolling_resistance: coefficient c_rr; each wheel gets a force
            ``c_rr * N`` opposing its ground velocity (N = wheel normal load, N).
        drag: velocity-dependent resistance per wheel, N per (m/s): bulldozing
            of loose material.
        sinkage_m: static sinkage of a wheel under a quarter of the vehicle's
            weight, m; sets the compliant contact stiffness (0 = rigid).
        roughness_m: standard deviation of the small-scale height bumps the
            course generator adds where this class lies, m.
        texture: the look.
        soil: Bekker and dig-in parameters of a deformable class (``terrain.soil``), or
            None for firm ground. On a deformable class the soil model replaces
            ``sinkage_m`` and ``rolling_resistance``.
    """

    id: int
    name: str
    lateral_friction: float
    rolling_resistance: float
    drag: float
    sinkage_m: float
    roughness_m: float
    texture: TextureRecipe
    soil: Soil | None = None


CONCRETE = TerrainClass(
    id=0,
    name="concrete",
    lateral_friction=0.9,
    rolling_resistance=0.015,
    drag=0.0,
    sinkage_m=0.0,
    roughness_m=0.001,
    texture=TextureRecipe(base_rgb=(140, 140, 137), blotch=8, blotch_scale_px=10, grain=9),
)
GRASS = TerrainClass(
    id=1,
    name="grass",
    lateral_friction=0.65,
    rolling_resistance=0.08,
    drag=0.4,
    sinkage_m=0.004,
    roughness_m=0.006,
    texture=TextureRecipe(
        base_rgb=(70, 125, 50),
        blotch=18,
        blotch_scale_px=5,
        grain=22,
        ripple=8,
        ripple_period_px=3.0,
    ),
)
SAND = TerrainClass(
    id=2,
    name="sand",
    lateral_friction=0.55,
    rolling_resistance=0.15,
    drag=2.0,
    sinkage_m=0.015,
    roughness_m=0.002,
    texture=TextureRecipe(
        base_rgb=(226, 192, 112),
        blotch=10,
        blotch_scale_px=12,
        grain=5,
        ripple=12,
        ripple_period_px=9.0,
    ),
    soil=DRY_SAND,
)
STONE_DUST = TerrainClass(
    id=3,
    name="stone_dust",
    lateral_friction=0.55,
    rolling_resistance=0.15,
    drag=1.2,
    sinkage_m=0.007,
    roughness_m=0.004,
    texture=TextureRecipe(
        base_rgb=(184, 178, 170),
        blotch=10,
        blotch_scale_px=4,
        grain=16,
        speckle=0.12,
        speckle_rgb=(95, 90, 85),
    ),
    soil=SANDY_LOAM,
)
ROCK = TerrainClass(
    id=4,
    name="rock",
    lateral_friction=0.8,
    rolling_resistance=0.03,
    drag=0.0,
    sinkage_m=0.0,
    roughness_m=0.012,
    texture=TextureRecipe(
        base_rgb=(105, 92, 82),
        blotch=30,
        blotch_scale_px=3,
        grain=14,
        speckle=0.2,
        speckle_rgb=(35, 30, 28),
    ),
)

#: All classes, indexed by their label id.
TERRAIN_CLASSES: tuple[TerrainClass, ...] = (CONCRETE, GRASS, SAND, STONE_DUST, ROCK)
CLASS_NAMES: tuple[str, ...] = tuple(c.name for c in TERRAIN_CLASSES)
N_CLASSES = len(TERRAIN_CLASSES)


def terrain_class(key: int | str) -> TerrainClass:
    """Look a class up by label id or name.

    Raises:
        ValueError: unknown id or name; the message lists the valid ones.
    """
    for cls in TERRAIN_CLASSES:
        if key == cls.id or key == cls.name:
            return cls
    valid = ", ".join(f"{c.id}={c.name}" for c in TERRAIN_CLASSES)
    raise ValueError(f"unknown terrain class {key!r}; valid classes: {valid}")
