"""``groundstation bench looming``: time to contact (``perception/looming.py``) against the
simulator's exact centre distance, on rendered approaches to a box face in the office (the
box of `eval missions` mission 42), with the analog artefacts on; and its cost per frame."""
from __future__ import annotations

import math
import time

import cv2
import numpy as np

from ..maps import Obstacle, load_map
from ..perception.looming import Looming, looming_distance
from ..sim.camera import Artefacts
from ..sim.world import MapWorld

BOX = Obstacle((38.04, -0.90), (38.82, -0.14), 1.54)
FPS = 15.0
# (what, speed m/s, yaw wobble amplitude °, from x): the decision zone's creep, the same while
# the heading swings (0.5 Hz), and cruise
APPROACHES = (("creep, straight", 0.15, 0.0, 36.6), ("creep, turning ±8°", 0.15, 8.0, 36.6),
              ("cruise, straight", 0.6, 0.0, 35.0))


def _approach(world, rng, speed, wobble, x0, y=-0.5, z=1.1):
    loom, artefacts, rows, took = Looming(), Artefacts(), [], []
    dt = 1.0 / FPS
    for i, x in enumerate(np.arange(x0, 37.95, speed * dt)):
        yaw = wobble * math.sin(math.pi * i * dt)
        image = artefacts.apply(cv2.cvtColor(world.render(x, y, z, yaw), cv2.COLOR_RGB2BGR), rng)
        true = world.window_distances(x, y, z, yaw)[1]
        t0 = time.perf_counter()
        rate = loom.update(i * dt, image)
        took.append(time.perf_counter() - t0)
        rows.append((true, looming_distance(rate, speed * math.cos(math.radians(yaw)))))
    return rows, took


def run(map_path: str = "maps/office.yaml", seed: int = 612020880) -> dict:
    world = MapWorld(load_map(map_path), seed, obstacles=[BOX])
    rng = np.random.default_rng(0)
    out, took = [], []
    try:
        for name, speed, wobble, x0 in APPROACHES:
            rows, t = _approach(world, rng, speed, wobble, x0)
            took += t
            near = [(tr, d) for tr, d in rows if tr < 0.6]
            read = [(tr, d) for tr, d in near if math.isfinite(d)]
            err = np.array([d - tr for tr, d in read]) if read else np.zeros(0)
            # nearer than it is by more than 0.1 m anywhere on the approach: a phantom stop
            phantom = sum(1 for tr, d in rows if math.isfinite(d) and d < tr - 0.1)
            out.append({"approach": name, "speed_m_s": speed, "frames_within_0_6_m": len(near),
                        "read": len(read),
                        "median_error_m": float(np.median(err)) if len(err) else None,
                        "worst_too_far_m": float(err.max()) if len(err) else None,
                        "phantoms": phantom, "frames": len(rows)})
    finally:
        world.close()
    return {"map": map_path, "approaches": out, "ms_per_frame": 1000 * float(np.median(took))}


def format_table(r: dict) -> str:
    def m(v):
        return "   n/a" if v is None else f"{v:+6.2f}"
    lines = [f"time to contact on rendered approaches to a box face ({r['map']}, artefacts on), "
             f"{r['ms_per_frame']:.2f} ms a frame",
             "  approach              within 0.6 m  read  median error  worst too far  "
             "phantoms (of frames)"]
    for a in r["approaches"]:
        lines.append(f"  {a['approach']:<22}{a['frames_within_0_6_m']:>10}{a['read']:>7}"
                     f"{m(a['median_error_m']):>12} m{m(a['worst_too_far_m']):>12} m"
                     f"{a['phantoms']:>8} ({a['frames']})")
    return "\n".join(lines)
