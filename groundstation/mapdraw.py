"""A corridor map as a picture (OpenCV): free space light, walls grey, boxes dark red.

``draw`` gives the canvas and the map-to-pixel function, so a caller adds its own layers
(a mission's trajectory, the places' names)."""
from __future__ import annotations

from collections.abc import Callable, Iterable

import numpy as np

from .maps import CorridorMap, free_rectangles

FREE = (235, 235, 235)
WALL = (70, 70, 70)
BOX = (60, 60, 160)
WALKER = (0, 140, 255)


def draw(m: CorridorMap, scale: float = 25.0, boxes: Iterable[tuple] = (),
         bottom: int = 50) -> tuple[np.ndarray, Callable[[float, float], tuple[int, int]]]:
    """The map at ``scale`` pixels a metre, its own boxes and ``boxes`` (x0, y0, x1, y1) on
    it, ``bottom`` pixels left free below for a caption; and ``px(x, y)``, the pixel of a
    map point (y up)."""
    import cv2

    x0, y0, x1, y1 = m.bounds()
    w, h = int((x1 - x0) * scale) + 40, int((y1 - y0) * scale) + 20 + bottom
    img = np.full((h, w, 3), WALL, np.uint8)

    def px(x: float, y: float) -> tuple[int, int]:
        return int(20 + (x - x0) * scale), int(h - bottom - (y - y0) * scale)

    for rect in free_rectangles(m):  # corridors (half a width past each end) and rooms
        cv2.fillPoly(img, [np.array([px(*q) for q in rect], np.int32)], FREE)
    for ob in [*boxes, *((b.min[0], b.min[1], b.max[0], b.max[1]) for b in m.obstacles)]:
        cv2.rectangle(img, px(ob[0], ob[1]), px(ob[2], ob[3]), BOX, -1)
    return img, px


def draw_plan(m: CorridorMap, scale: float = 40.0, marks: Iterable[tuple[float, float]] = ()
              ) -> np.ndarray:
    """What `groundstation map check` shows: the map, each place with its id (the start in
    green), the walkers' paths, and ``marks`` (where a check found a problem) as red rings."""
    import cv2

    img, px = draw(m, scale, bottom=30)
    for person in m.people:
        cv2.polylines(img, [np.array([px(*q) for q in person.path], np.int32)], False,
                      WALKER, 1)
    for k, p in enumerate(m.places):
        colour = (0, 160, 0) if k == 0 else (200, 120, 40)
        cv2.circle(img, px(*p.xy), 4, colour, -1)
        x, y = px(*p.xy)
        cv2.putText(img, p.id, (x + 5, y - 5), cv2.FONT_HERSHEY_SIMPLEX, 0.4, (20, 20, 20), 1,
                    cv2.LINE_AA)
    for q in marks:
        cv2.circle(img, px(*q), 10, (0, 0, 230), 2)
    cv2.putText(img, f"{m.name}: {len(m.places)} places, {len(m.corridors)} corridors, "
                     f"{scale:g} px/m", (10, img.shape[0] - 10), cv2.FONT_HERSHEY_SIMPLEX,
                0.4, (255, 255, 255), 1, cv2.LINE_AA)
    return img
