"""The course as a PyBullet body: one heightfield, one texture painted from the labels."""

from __future__ import annotations

import os

import numpy as np

from ado_gym.terrain.course import Course
from ado_gym.terrain.render import save_rgb
from ado_gym.terrain.texture import paint_texture


def create_terrain_body(client, course: Course, texture_path: str) -> int:
    """Add the course's heightfield to the client and paint its texture.

    Bullet's heightfield takes ``numHeightfieldRows`` samples along x and
    ``numHeightfieldColumns`` along y, data indexed ``[ix + iy * rows]`` (so a
    C-order ``heights[iy, ix]`` flattens as is), and centres the shape on its
    bounding box, so the body sits at the grid centre and at the mid-height of
    the field (btHeightfieldTerrainShape.cpp). ``tests/sim/test_terrain_body.py``
    checks this against ray casts at known cells.

    Args:
        client: a ``BulletClient``.
        course: the course to build.
        texture_path: PNG written by ``write_texture`` (PyBullet loads textures from files).

    Returns:
        The body id.
    """
    heights = course.heights.astype(np.float64)
    ny, nx = heights.shape
    shape = client.createCollisionShape(
        client.GEOM_HEIGHTFIELD,
        meshScale=[course.resolution, course.resolution, 1.0],
        heightfieldData=heights.ravel().tolist(),
        numHeightfieldRows=nx,
        numHeightfieldColumns=ny,
        # Without internal-edge filtering the chassis catches on triangle edges.
        flags=client.GEOM_CONCAVE_INTERNAL_EDGE,
    )
    xmin, xmax, ymin, ymax = course.extent
    centre = [(xmin + xmax) / 2, (ymin + ymax) / 2, (heights.min() + heights.max()) / 2]
    body = client.createMultiBody(0, shape, basePosition=centre)
    client.changeDynamics(body, -1, lateralFriction=1.0, restitution=0.0)
    client.changeVisualShape(
        body, -1, textureUniqueId=client.loadTexture(texture_path), rgbaColor=[1, 1, 1, 1]
    )
    return body


def write_texture(course: Course, folder: str, texture_px: int = 4) -> str:
    """Paint the course texture into ``folder`` and return the PNG path."""
    path = os.path.join(folder, f"{course.name}-{course.seed}-{texture_px}-{id(course)}.png")
    save_rgb(path, terrain_texture(course, texture_px))
    return path


def terrain_texture(course: Course, texture_px: int = 4) -> np.ndarray:
    """The course texture as PyBullet maps it onto the heightfield.

    ``paint_texture`` returns grid orientation (row = +y, column = +x). Bullet
    maps u = 1 - (x - xmin) / Lx and v = 1 - (y - ymin) / Ly onto the image
    (PhysicsServerCommandProcessor.cpp, MyTriangleCollector4) with image row 0
    at v = 1, so rows already run +y but columns run -x: flip the columns.
    ``tests/sim/test_terrain_body.py`` renders top-down and checks known cells.
    """
    seed = 0 if course.seed is None else course.seed
    return np.ascontiguousarray(paint_texture(course.labels, texture_px, seed=seed)[:, ::-1])
