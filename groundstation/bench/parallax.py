"""``groundstation bench parallax``: sideways parallax (``perception/parallax.py``) against the
simulator's exact centre distance, on rendered slides across the face of the box of
``bench looming`` at set distances, with the analog artefacts on; and its cost per frame."""
from __future__ import annotations

import math
import time

import cv2
import numpy as np

from ..maps import load_map
from ..perception.parallax import Parallax, parallax_distance
from ..sim.camera import Artefacts
from ..sim.world import MapWorld
from .looming import BOX, FPS

GAPS = (0.1, 0.2, 0.3, 0.5, 0.8, 1.2)  # m from the camera to the face
# (what, speed m/s, yaw wobble amplitude °): the avoidance slide, a slower one, the slide
# while the heading swings (0.5 Hz)
SLIDES = (("slide", 0.3, 0.0), ("slow slide", 0.15, 0.0), ("slide, turning ±10°", 0.3, 10.0))


def _slide(world, rng, gap, speed, wobble, z=1.1, forward_m=0.03):
    par, artefacts, rows, took = Parallax(), Artefacts(), [], []
    x, dt = BOX.min[0] - gap - forward_m, 1.0 / FPS
    for i, y in enumerate(np.arange(BOX.min[1] - 0.1, BOX.max[1] + 0.1, speed * dt)):
        yaw = wobble * math.sin(math.pi * i * dt)
        turn = math.radians(wobble * math.pi * math.cos(math.pi * (i - 0.5) * dt))  # rad/s
        image = artefacts.apply(cv2.cvtColor(world.render(x, y, z, yaw), cv2.COLOR_RGB2BGR), rng)
        true = world.window_distances(x, y, z, yaw)[1]
        t0 = time.perf_counter()
        sweep = par.update(i * dt, image)
        took.append(time.perf_counter() - t0)
        rows.append((true, parallax_distance(sweep, speed, turn)))
    return rows, took


def run(map_path: str = "maps/office.yaml", seed: int = 612020880, gaps=GAPS,
        slides=SLIDES) -> dict:
    world = MapWorld(load_map(map_path), seed, obstacles=[BOX])
    rng = np.random.default_rng(0)
    out, took = [], []
    try:
        for gap in gaps:
            for name, speed, wobble in slides:
                rows, t = _slide(world, rng, gap, speed, wobble)
                took += t
                read = [(tr, d) for tr, d in rows if math.isfinite(d)]
                err = np.array([d - tr for tr, d in read])
                out.append({"gap_m": gap, "slide": name, "speed_m_s": speed, "frames": len(rows),
                            "read": len(read),
                            "median_error_m": float(np.median(err)) if len(err) else None,
                            # nearer than it is by more than 0.1 m: a phantom stop
                            "phantoms": int(sum(1 for tr, d in read if d < tr - 0.1)),
                            # ... and one where the closing memory acts (< 0.5 m) on a face
                            # 0.7 m off or more
                            "false_near": int(sum(1 for tr, d in read if d < 0.5 <= tr - 0.2))})
    finally:
        world.close()
    return {"map": map_path, "slides": out, "ms_per_frame": 1000 * float(np.median(took))}


def format_table(r: dict) -> str:
    def m(v):
        return "   n/a" if v is None else f"{v:+6.2f}"
    lines = [f"sideways parallax on rendered slides across a box face ({r['map']}, artefacts "
             f"on), {r['ms_per_frame']:.2f} ms a frame",
             "  face at  slide                 read (of frames)  median error  phantoms  "
             "false near (< 0.5 m at ≥ 0.7 m)"]
    for s in r["slides"]:
        lines.append(f"  {s['gap_m']:5.1f} m  {s['slide']:<22}{s['read']:>5} ({s['frames']:>3})"
                     f"{m(s['median_error_m']):>12} m{s['phantoms']:>10}{s['false_near']:>10}")
    return "\n".join(lines)
