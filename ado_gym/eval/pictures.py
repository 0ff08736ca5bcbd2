"""Top-down pictures of driven paths coloured by the active model (like the paper's Fig. 3)."""

from __future__ import annotations

import numpy as np

#: RGB per model: M1 green, M2 blue, M3 red (the paper's Fig. 1 colours).
MODEL_RGB = ((40, 200, 60), (40, 110, 255), (230, 40, 40))


def drive_picture(course, records, px_per_m: float = 60.0) -> np.ndarray:
    """Course image with each record's path (``xy``, ``models``) coloured by model."""
    from ado_gym.terrain.render import TopDownView

    view = TopDownView(course, px_per_m=px_per_m)
    img = view.course_image()
    for r in records:
        colours = np.array([MODEL_RGB[m % len(MODEL_RGB)] for m in r.models])
        if len(colours):
            view.draw_segments(img, r.xy[: len(colours) + 1], colours, thickness=3)
    return img
