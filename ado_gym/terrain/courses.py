"""Named courses and their registry, ``COURSES``: per name, how the course is built and
how a reset draws it (``course_spec``).

The v0 courses are ``testbed``, ``flat``, ``rocky``, ``causeway`` and the seeded
``procedural`` generator; ``proving_ground`` and the seeded ``hazards`` generator
(``terrain.hazard_courses``) are the consequential courses of ``ADOOffroad-v0``.

The v0 courses are built the same way (``build.assemble``): a smooth base height field,
class regions from competing score fields (argmax, with smooth noise so borders
are irregular), per-class small-scale roughness, boulders on rock, and a
reference path. The fixed courses use fixed internal seeds, so they are the same
on every machine; ``procedural`` draws everything from its ``seed``.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable

import numpy as np

from ado_gym.config import TerrainConfig
from ado_gym.errors import ConfigError
from ado_gym.terrain.build import (
    add_boulders,
    add_roughness,
    assemble,
    flatten_pads,
    grid,
    hand_route,
    labels_from_scores,
    sigmoid,
)
from ado_gym.terrain.classes import (
    CONCRETE,
    GRASS,
    N_CLASSES,
    ROCK,
    SAND,
    STONE_DUST,
)
from ado_gym.terrain.course import Course
from ado_gym.terrain.hazard_courses import SPLITS, hazard_course, proving_ground
from ado_gym.terrain.noise import fractal_noise, gaussian_bump, smooth_noise
from ado_gym.terrain.paths import (
    distance_to_polyline,
    path_max_slope,
    plan_reference_path,
    resample_polyline,
)

# ---- named courses ----------------------------------------------------------------------


def testbed(cfg: TerrainConfig = TerrainConfig(), seed: int | None = None) -> Course:
    """The paper-like indoor testbed (fixed).

    Route, counter-clockwise from the south-west corner: flat concrete, grass,
    a sand basin along the south edge, a stone-dust ramp up the east side, a
    rocky hill (about 0.5 m plus boulders) crossed east to west, and a grass
    descent to the goal in the north-west corner. Elevation range about 0.7 m.
    """
    rng = np.random.default_rng(20240611)
    xx, yy, origin = grid(cfg)
    hill = (0.4, 2.3)
    d_hill = np.hypot(xx - hill[0], yy - hill[1])
    s = 0.3
    scores = np.zeros((N_CLASSES,) + xx.shape)
    scores[CONCRETE.id] = 0.9 * sigmoid((-1.3 - xx) / s) * sigmoid((-1.0 - yy) / s)
    scores[GRASS.id] = 0.35
    scores[SAND.id] = 0.95 * sigmoid((xx - 0.0) / s) * sigmoid((-0.9 - yy) / s)
    scores[STONE_DUST.id] = (
        0.9 * sigmoid((xx - 1.9) / s) * sigmoid((yy + 0.9) / s) * sigmoid((1.4 - yy) / s)
    )
    scores[ROCK.id] = 1.3 - d_hill / 1.4
    labels = labels_from_scores(rng, scores, cfg)

    heights = (
        gaussian_bump(xx, yy, *hill, radius=0.85, height=0.50)
        + gaussian_bump(xx, yy, 1.6, -2.5, radius=0.8, height=-0.07)  # sand basin
        + 0.12 * sigmoid((yy + 0.3) / 0.5) * sigmoid((xx - 1.6) / 0.4)  # east ramp
        + 0.02 * smooth_noise(rng, xx.shape, 0.8 / cfg.resolution_m)
    )
    heights = add_roughness(rng, heights, labels, cfg)
    waypoints = hand_route(
        [
            (-3.2, -3.0),
            (-2.0, -3.0),
            (-0.8, -2.9),
            (0.6, -2.7),
            (1.8, -2.5),
            (2.8, -1.7),
            (3.1, -0.5),
            (3.0, 0.9),
            (2.3, 1.9),
            (1.3, 2.35),
            (0.4, 2.4),
            (-0.6, 2.4),
            (-1.6, 2.6),
            (-2.4, 2.8),
            (-3.1, 2.9),
        ]
    )
    ends = [tuple(waypoints[0]), tuple(waypoints[-1])]
    # Boulders flank the route; the route itself climbs the rough hill (rock roughness).
    heights = add_boulders(
        rng, heights, labels, xx, yy, 45, resample_polyline(waypoints, 0.05), clear_radius=0.3
    )
    heights = flatten_pads(heights, xx, yy, ends)
    return assemble("testbed", cfg, None, heights - heights.min(), labels, waypoints, origin)


def flat(cfg: TerrainConfig = TerrainConfig(), seed: int | None = None) -> Course:
    """Near-flat concrete and grass (fixed): the easy case where all models should agree."""
    rng = np.random.default_rng(7)
    xx, yy, origin = grid(cfg)
    scores = np.zeros((N_CLASSES,) + xx.shape) - 10.0
    scores[CONCRETE.id] = smooth_noise(rng, xx.shape, 1.0 / cfg.resolution_m)
    scores[GRASS.id] = smooth_noise(rng, xx.shape, 1.0 / cfg.resolution_m)
    labels = labels_from_scores(rng, scores, cfg, wobble=0.0)
    heights = 0.01 * smooth_noise(rng, xx.shape, 0.6 / cfg.resolution_m)
    heights = add_roughness(rng, heights, labels, cfg)
    waypoints = hand_route(
        [(-3.2, -3.0), (-1.6, -2.6), (-0.3, -1.2), (0.4, 0.6), (1.6, 2.2), (3.1, 3.0)]
    )
    return assemble("flat", cfg, None, heights - heights.min(), labels, waypoints, origin)


def rocky(cfg: TerrainConfig = TerrainConfig(), seed: int | None = None) -> Course:
    """Mostly rock, boulders and slopes with stone-dust patches (fixed); path by A*."""
    rng = np.random.default_rng(31)
    xx, yy, origin = grid(cfg)
    scores = np.zeros((N_CLASSES,) + xx.shape) - 10.0
    scores[ROCK.id] = 0.45 + 0.3 * smooth_noise(rng, xx.shape, 0.8 / cfg.resolution_m)
    scores[STONE_DUST.id] = 0.3 * smooth_noise(rng, xx.shape, 0.8 / cfg.resolution_m)
    scores[GRASS.id] = 0.3 * smooth_noise(rng, xx.shape, 0.8 / cfg.resolution_m) - 0.2
    labels = labels_from_scores(rng, scores, cfg)
    heights = (
        gaussian_bump(xx, yy, -1.2, 0.8, radius=0.9, height=0.38)
        + gaussian_bump(xx, yy, 1.4, -1.0, radius=0.8, height=0.30)
        + 0.06
        * fractal_noise(rng, xx.shape, (0.8 / cfg.resolution_m, 0.3 / cfg.resolution_m), (1.0, 0.4))
    )
    heights = add_roughness(rng, heights, labels, cfg)
    start, goal = (-3.2, -3.1), (3.1, 3.2)
    heights = add_boulders(rng, heights, labels, xx, yy, 140, [start, goal])
    heights = flatten_pads(heights, xx, yy, [start, goal])
    heights -= heights.min()
    waypoints = plan_reference_path(heights, cfg.resolution_m, origin, start, goal)
    if waypoints is None:  # the fixed seed is checked by the tests; this guards edits
        raise RuntimeError("rocky course has no drivable path; change its seed or layout")
    return assemble("rocky", cfg, None, heights, labels, waypoints, origin)


def procedural(cfg: TerrainConfig = TerrainConfig(), seed: int | None = None) -> Course:
    """A new course per seed: smoothed-noise relief, hills, class patches, boulders, A* path.

    If a draw has no drivable path the relief is scaled down and redrawn from the
    same generator, so every seed yields a drivable course deterministically.
    """
    seed = 0 if seed is None else int(seed)
    rng = np.random.default_rng(seed)
    xx, yy, origin = grid(cfg)
    half = cfg.size_m / 2.0
    cell = cfg.resolution_m
    corner = rng.integers(4)
    sx, sy = [(-1, -1), (1, -1), (1, 1), (-1, 1)][corner]
    inset = half - 0.8
    start = (sx * inset + rng.uniform(-0.3, 0.3), sy * inset + rng.uniform(-0.3, 0.3))
    goal = (-sx * inset + rng.uniform(-0.3, 0.3), -sy * inset + rng.uniform(-0.3, 0.3))

    bias = rng.normal(0.0, 0.25, size=N_CLASSES)
    scores = np.stack(
        [
            bias[c] + smooth_noise(rng, xx.shape, rng.uniform(0.5, 1.2) / cell)
            for c in range(N_CLASSES)
        ]
    )
    labels = labels_from_scores(rng, scores, cfg)
    relief = fractal_noise(rng, xx.shape, (1.2 / cell, 0.4 / cell), (1.0, 0.3))
    for attempt in range(8):
        amplitude = rng.uniform(0.05, 0.15) * 0.8**attempt
        heights = amplitude * relief
        for _ in range(int(rng.integers(0, 4))):
            heights = heights + gaussian_bump(
                xx,
                yy,
                rng.uniform(-half + 1, half - 1),
                rng.uniform(-half + 1, half - 1),
                rng.uniform(0.6, 1.1),
                rng.uniform(0.15, 0.45) * 0.8**attempt,
            )
        heights = add_roughness(rng, heights, labels, cfg)
        heights = add_boulders(
            rng, heights, labels, xx, yy, int(rng.integers(20, 90)), [start, goal]
        )
        heights = flatten_pads(heights, xx, yy, [start, goal])
        heights -= heights.min()
        waypoints = plan_reference_path(heights, cell, origin, start, goal)
        if waypoints is not None:
            return assemble("procedural", cfg, seed, heights, labels, waypoints, origin)
    raise RuntimeError(f"procedural course seed {seed}: no drivable path after 8 attempts")


def uniform(
    class_name: str, slope_rad: float = 0.0, cfg: TerrainConfig = TerrainConfig(), seed: int = 0
) -> Course:
    """One terrain class everywhere, an optional uphill slope along +x, the class roughness.

    Not a named course: a controlled set-up for tests, benchmarks and per-class
    model evaluation. The route runs west to east along y = 0.
    """
    from ado_gym.terrain.classes import terrain_class

    cls = terrain_class(class_name)
    rng = np.random.default_rng(seed)
    xx, yy, origin = grid(cfg)
    labels = np.full(xx.shape, cls.id, dtype=np.uint8)
    heights = np.tan(slope_rad) * (xx - xx.min())
    heights = add_roughness(rng, heights, labels, cfg)
    if cls.id == ROCK.id:
        heights = add_boulders(rng, heights, labels, xx, yy, 60, np.array([[-3.0, 0.0]]))
    half = cfg.size_m / 2.0
    waypoints = resample_polyline(np.array([[-half + 1.0, 0.0], [half - 1.0, 0.0]]), 0.4)
    return assemble(
        f"uniform-{cls.name}", cfg, seed, heights - heights.min(), labels, waypoints, origin
    )


#: ``causeway`` geometry (m): the gully's x range, its depth, the causeway's flat top width,
#: the horizontal run of its walls, and the weave (wavelength, amplitude).
_CAUSEWAY_BAND = (-2.3, 2.3)
_CAUSEWAY_DEPTH = 0.40
_CAUSEWAY_TOP = 0.44
_CAUSEWAY_WAVE = (2.5, 0.25)
_CAUSEWAY_WALL = 0.25


def causeway(cfg: TerrainConfig = TerrainConfig(), seed: int | None = None) -> Course:
    """A narrow weaving stone-dust causeway across a 0.4 m deep sand gully (fixed).

    Concrete and grass from the south-west pad, then a gully spanning the whole
    map between x = -2.3 and 2.3 m, crossed on a causeway with a 0.44 m flat top
    (the crawler's track is 0.25 m) that weaves (wavelength 2.5 m, amplitude
    0.25 m, tightest path radius about 0.9 m), its smooth walls (up to about
    65 deg) dropping to a loose sand floor; then grass to the north-east pad. The
    path itself is level (footprint slope under 5 deg) and has no obstacles.

    Why: a lateral error of about 0.1 m puts the outer wheels over the edge and the
    crawler rolls down the wall, so the course punishes a model that mispredicts on
    it. The library's M3 is trained on ``hazards`` courses only, which have no such
    walls: here it is the worst model, not the best (``ado-gym drive-table --courses
    causeway --selectors M1 M2 M3 ado-proactive ado-reactive --episodes 3``: M1 and M2
    through 3 of 3 at prediction error 0.050 and 0.026, M3 rolls off 3 of 3 at 0.243;
    proactive ADO plays M1 from its prior and gets through, reactive ADO keeps M3 and
    rolls off). A course off the models' training distribution, where the selector
    has to find that the costly model is the wrong one.
    """
    rng = np.random.default_rng(4)
    xx, yy, origin = grid(cfg)
    # The route: a straight diagonal from the south-west pad to the north-east pad with
    # a sinusoidal weave that starts at the gully's west edge, faded in and out over 0.6 m.
    start, goal = np.array([-3.2, -2.8]), np.array([3.2, 2.8])
    length = float(np.hypot(*(goal - start)))
    along = (goal - start) / length
    normal = np.array([-along[1], along[0]])
    s = np.arange(0.0, length + 1e-9, 0.2)
    wave, amp = _CAUSEWAY_WAVE
    fade = np.clip(np.minimum(s - 1.2, length - 1.2 - s) / 0.6, 0.0, 1.0)
    offset = amp * np.sin(2 * np.pi * (s - 1.2) / wave) * fade
    waypoints = hand_route(list(start + s[:, None] * along + offset[:, None] * normal))
    dense = resample_polyline(waypoints, 0.02)
    d = distance_to_polyline(xx, yy, dense)
    lo, hi = _CAUSEWAY_BAND
    band = sigmoid((xx - lo) / 0.08) * sigmoid((hi - xx) / 0.08)  # 1 inside the gully
    off = np.clip((d - _CAUSEWAY_TOP / 2) / _CAUSEWAY_WALL, 0.0, 1.0)
    drop = off * off * (3.0 - 2.0 * off)  # smoothstep wall
    heights = -_CAUSEWAY_DEPTH * band * drop
    scores = np.zeros((N_CLASSES,) + xx.shape) - 10.0
    scores[CONCRETE.id] = 0.5 * sigmoid((lo - 0.6 - xx) / 0.2)
    scores[GRASS.id] = 0.3 + 0.1 * smooth_noise(rng, xx.shape, 0.8 / cfg.resolution_m)
    scores[SAND.id] = 2.0 * band * drop
    scores[STONE_DUST.id] = 1.0 * band * (1.0 - drop)
    labels = labels_from_scores(rng, scores, cfg, wobble=0.05)
    heights = add_roughness(rng, heights, labels, cfg)
    heights = flatten_pads(heights, xx, yy, [tuple(waypoints[0]), tuple(waypoints[-1])])
    return assemble("causeway", cfg, None, heights - heights.min(), labels, waypoints, origin)


#: How a reset takes a course's seed: ``"fixed"`` one layout (the seed is None and
#: ignored), ``"any"`` any seed in [0, 2**31), ``"split"`` a seed of the frozen
#: ``course_split`` (``hazard_courses.SPLITS``).
SEED_DRAWS = ("fixed", "any", "split")


@dataclasses.dataclass(frozen=True)
class CourseSpec:
    """One entry of the course registry: how the course is built and how a reset draws it.

    Attributes:
        name: the course's name (``make_course``, the env's ``course``).
        build: ``build(cfg: TerrainConfig, seed: int | None) -> Course``; its default
            ``cfg`` is the course's own grid.
        draw: one of ``SEED_DRAWS``: where the env's reset takes the course seed from
            (``draw_seed``); every draw but ``"fixed"`` is a new layout per reset.
    """

    name: str
    build: Callable[..., Course]
    draw: str

    def __post_init__(self) -> None:
        if self.draw not in SEED_DRAWS:
            raise ValueError(f"course {self.name}: draw must be one of {SEED_DRAWS}")

    @property
    def drawn_per_reset(self) -> bool:
        """True if every reset drives a new layout (the course seed is drawn)."""
        return self.draw != "fixed"

    @property
    def description(self) -> str:
        """One line for ``ado-gym courses``: the first line of the builder's docstring."""
        return (self.build.__doc__ or "").strip().splitlines()[0]

    def draw_seed(self, rng: np.random.Generator, split: str = "train") -> int | None:
        """The course seed of one reset, drawn from ``rng`` (the env's ``np_random``).

        Args:
            split: the frozen split a ``"split"`` course draws from (``"train"``,
                ``"validation"``, ``"test"``); ignored by the other draws.

        Returns:
            None for a fixed course (nothing is drawn from ``rng``), else the seed.
        """
        if self.draw == "any":
            return int(rng.integers(2**31))
        if self.draw == "split":
            seeds = SPLITS[split]
            return int(seeds[int(rng.integers(len(seeds)))])
        return None


#: The course registry: every named course, in the order ``ado-gym courses`` lists them.
#: A new course is one entry here.
COURSES: dict[str, CourseSpec] = {
    spec.name: spec
    for spec in (
        CourseSpec("testbed", testbed, "fixed"),
        CourseSpec("flat", flat, "fixed"),
        CourseSpec("rocky", rocky, "fixed"),
        CourseSpec("procedural", procedural, "any"),
        CourseSpec("causeway", causeway, "fixed"),
        CourseSpec("proving_ground", proving_ground, "fixed"),
        CourseSpec("hazards", hazard_course, "split"),
    )
}
#: Names accepted by ``make_course``.
COURSE_NAMES: tuple[str, ...] = tuple(COURSES)
#: One line per course for ``ado-gym courses``.
COURSE_DESCRIPTIONS: dict[str, str] = {name: c.description for name, c in COURSES.items()}


def course_spec(name: str) -> CourseSpec:
    """The registry's entry of course ``name``: how it is built and drawn.

    Raises:
        ConfigError: not a course name (the message lists the valid ones).
    """
    spec = COURSES.get(name) if isinstance(name, str) else None
    if spec is None:
        raise ConfigError(f"unknown course {name!r}; valid courses: {', '.join(COURSE_NAMES)}")
    return spec


def make_course(name: str, seed: int | None = None, config: TerrainConfig | None = None) -> Course:
    """Build a course by name.

    Args:
        name: one of ``COURSE_NAMES``.
        seed: generator seed for ``procedural`` (default 0); fixed courses ignore it.
        config: grid size and resolution (default: the course's own, 8 x 8 m at 5 cm for
            the v0 courses, 12 x 12 m for ``proving_ground`` and ``hazards``).

    Raises:
        ConfigError: unknown name (the message lists the valid ones).
        ValueError: a seed that is not an integer >= 0.
    """
    builder = course_spec(name).build
    if seed is not None and (
        isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0
    ):
        raise ValueError(f"course seed must be an integer >= 0, got {seed!r}")
    # each builder has its own default grid (8 m for the v0 courses, 12 m for the hazard ones)
    return builder(seed=seed) if config is None else builder(config, seed)


def check_drivable(course: Course) -> float:
    """Steepest footprint slope (rad) along the course's reference path."""
    return path_max_slope(course.heights, course.resolution, course.origin, course.waypoints)
