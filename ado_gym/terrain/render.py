"""Top-down pictures of a course (OpenCV, not PyBullet): terrain, paths, poses.

Used by ``ado-gym render-course``, by ``ado-gym drive`` and by the env's
``rgb_array`` render. Images are north-up: image row 0 is the course's max y.
"""

from __future__ import annotations

import os
from collections.abc import Sequence

import numpy as np

from ado_gym.io import atomic_write_bytes
from ado_gym.terrain.course import Course
from ado_gym.terrain.texture import paint_texture

#: RGB colours for things drawn on top of the terrain.
PATH_RGB = (255, 255, 255)
START_RGB = (40, 200, 255)
GOAL_RGB = (255, 60, 60)
#: RGB per model of the library: M1 green, M2 blue, M3 red (the paper's Fig. 1 colours),
#: then, for larger libraries, orange, purple, cyan, magenta, brown, olive and grey
#: (``model_rgb`` cycles through them beyond ten models).
MODEL_RGB = (
    (40, 200, 60),
    (40, 110, 255),
    (230, 40, 40),
    (255, 150, 0),
    (150, 60, 200),
    (0, 200, 210),
    (230, 60, 180),
    (140, 90, 40),
    (150, 150, 40),
    (128, 128, 128),
)


def model_rgb(index: int) -> tuple[int, int, int]:
    """The colour of model ``index`` of the library (``MODEL_RGB``, cycled)."""
    return MODEL_RGB[int(index) % len(MODEL_RGB)]


#: Longest side of a top-down picture, pixels (an 8 m course at 60 px/m is 480).
MAX_PX = 8192


class TopDownView:
    """A north-up picture of a course with a world -> pixel mapping.

    Args:
        course: the course to draw.
        px_per_m: image scale, pixels per metre.
        texture: optional (H, W, 3) uint8 texture in grid orientation (as from
            ``paint_texture``); painted from the labels when omitted.
    """

    def __init__(
        self, course: Course, px_per_m: float = 60.0, texture: np.ndarray | None = None
    ) -> None:
        import cv2

        from ado_gym.config import check_number

        xmin, xmax, ymin, ymax = course.extent
        check_number(
            "px_per_m", px_per_m, 0.0, MAX_PX / max(xmax - xmin, ymax - ymin), low_open=True
        )
        self.course = course
        self.px_per_m = float(px_per_m)
        self.size = (int(round((ymax - ymin) * px_per_m)), int(round((xmax - xmin) * px_per_m)))
        if texture is None:
            texture = paint_texture(course.labels, px_per_cell=2)
        h, w = self.size
        colour = cv2.resize(texture, (w, h), interpolation=cv2.INTER_AREA).astype(np.float32)
        heights = cv2.resize(course.heights, (w, h), interpolation=cv2.INTER_LINEAR)
        shade = self._hillshade(heights.astype(np.float64), 1.0 / px_per_m)
        base = np.clip(colour * shade[..., None], 0, 255).astype(np.uint8)
        self.base = np.ascontiguousarray(base[::-1])  # grid rows run +y; images run down

    @staticmethod
    def _hillshade(heights: np.ndarray, spacing: float) -> np.ndarray:
        """Lambertian shading, light from the north-west at 45 deg, in [0.55, 1.15]."""
        gy, gx = np.gradient(heights, spacing)
        normal = np.stack([-gx, -gy, np.ones_like(gx)], axis=-1)
        normal /= np.linalg.norm(normal, axis=-1, keepdims=True)
        light = np.array([-1.0, 1.0, 1.4])
        light /= np.linalg.norm(light)
        return 0.55 + 0.6 * np.clip(normal @ light, 0.0, 1.0)

    def to_px(self, xy: np.ndarray) -> np.ndarray:
        """World points (..., 2) in m -> integer pixel coordinates (..., 2) as (col, row)."""
        xy = np.asarray(xy, dtype=np.float64)
        xmin, _, _, ymax = self.course.extent
        col = (xy[..., 0] - xmin) * self.px_per_m
        row = (ymax - xy[..., 1]) * self.px_per_m
        return np.stack([col, row], axis=-1).round().astype(np.int32)

    def image(self) -> np.ndarray:
        """A fresh copy of the terrain picture, (H, W, 3) uint8 RGB."""
        return self.base.copy()

    def draw_polyline(
        self, img: np.ndarray, xy: np.ndarray, rgb: Sequence[int], thickness: int = 2
    ) -> np.ndarray:
        import cv2

        if len(xy) >= 2:
            cv2.polylines(
                img,
                [self.to_px(xy).reshape(-1, 1, 2)],
                False,
                tuple(map(int, rgb)),
                thickness,
                lineType=cv2.LINE_AA,
            )
        return img

    def draw_segments(
        self, img: np.ndarray, xy: np.ndarray, colours: np.ndarray, thickness: int = 3
    ) -> np.ndarray:
        """Draw a path whose segment i (from xy[i] to xy[i+1]) has colour ``colours[i]``."""
        import cv2

        px = self.to_px(xy)
        for i in range(len(px) - 1):
            cv2.line(
                img,
                tuple(map(int, px[i])),
                tuple(map(int, px[i + 1])),
                tuple(int(c) for c in colours[i]),
                thickness,
                lineType=cv2.LINE_AA,
            )
        return img

    def draw_models(
        self, img: np.ndarray, xy: np.ndarray, models: Sequence[int], thickness: int = 3
    ) -> np.ndarray:
        """Draw a driven path coloured by the model in use: segment i (``xy[i]`` to
        ``xy[i + 1]``, m) in ``MODEL_RGB[models[i]]``; ``xy`` may have extra points."""
        if len(models):
            colours = np.array([model_rgb(m) for m in models])
            self.draw_segments(img, np.asarray(xy)[: len(models) + 1], colours, thickness)
        return img

    def draw_pose(
        self,
        img: np.ndarray,
        x: float,
        y: float,
        yaw: float,
        rgb: Sequence[int],
        length_m: float = 0.35,
    ) -> np.ndarray:
        """An arrow at (x, y) pointing along ``yaw`` (rad)."""
        import cv2

        tip = (x + length_m * np.cos(yaw), y + length_m * np.sin(yaw))
        a, b = self.to_px(np.array([x, y])), self.to_px(np.array(tip))
        cv2.arrowedLine(
            img,
            tuple(map(int, a)),
            tuple(map(int, b)),
            tuple(map(int, rgb)),
            3,
            tipLength=0.35,
            line_type=cv2.LINE_AA,
        )
        return img

    def draw_circle(
        self,
        img: np.ndarray,
        x: float,
        y: float,
        radius_m: float,
        rgb: Sequence[int],
        thickness: int = 2,
    ) -> np.ndarray:
        import cv2

        centre = tuple(map(int, self.to_px(np.array([x, y]))))
        cv2.circle(
            img,
            centre,
            max(1, int(radius_m * self.px_per_m)),
            tuple(map(int, rgb)),
            thickness,
            lineType=cv2.LINE_AA,
        )
        return img

    def course_image(self) -> np.ndarray:
        """Terrain with the reference path, the start pose and the goal circle."""
        img = self.image()
        self.draw_polyline(img, self.course.waypoints, PATH_RGB, 2)
        self.draw_pose(img, *self.course.start, START_RGB)
        self.draw_circle(img, *self.course.goal, self.course.goal_radius, GOAL_RGB)
        return img


def encode_image(rgb: np.ndarray, ext: str = ".png") -> bytes:
    """Encode an (H, W, 3) uint8 RGB image as PNG/JPEG bytes."""
    import cv2

    # JPEG at quality 85: textured terrain at OpenCV's default 95 is about twice the size
    params = [cv2.IMWRITE_JPEG_QUALITY, 85] if ext.lower() in (".jpg", ".jpeg") else []
    ok, data = cv2.imencode(ext, np.ascontiguousarray(rgb[..., ::-1]), params)
    if not ok:
        raise ValueError(f"cannot encode an image as {ext!r}; use .png or .jpg")
    return data.tobytes()


def save_rgb(path: str, rgb: np.ndarray) -> None:
    """Write an RGB image atomically; the format follows the file extension."""

    atomic_write_bytes(path, encode_image(rgb, os.path.splitext(path)[1] or ".png"))
