"""Time to contact while backing away from the office's box face (the closing memory's probe
in docs/experiments/closing_probe.patch), with the window full of the face (y = -0.5) and
with the face's edge in it (y = -0.25, 0.11 m in from the box's side): per frame, the exact
centre distance beside the distance the shrinking gives (None: no rate). A developer's aid.

    MUJOCO_GL=egl python docs/experiments/probe_edge.py
"""
import math

import cv2
import numpy as np

from groundstation.bench.looming import BOX, FPS
from groundstation.maps import load_map
from groundstation.perception.looming import Looming
from groundstation.sim.camera import Artefacts
from groundstation.sim.world import MapWorld

SPEED = -0.15  # m/s, the probe's backing


def backing(world, rng, x0, y, z=1.1, frames=16):
    """(exact centre distance, distance from the shrinking or None) per frame."""
    loom, artefacts, out = Looming(), Artefacts(), []
    for i in range(frames):
        x = x0 + SPEED * i / FPS
        image = artefacts.apply(cv2.cvtColor(world.render(x, y, z, 0.0), cv2.COLOR_RGB2BGR), rng)
        rate = loom.update(i / FPS, image)
        # (the shipped looming_distance is for closing in; backing, the rate is negative)
        d = SPEED / rate if rate is not None and rate < 0 else math.inf
        out.append((round(world.window_distances(x, y, z, 0.0)[1], 2),
                    round(d, 2) if math.isfinite(d) else None))
    return out


def main() -> None:
    world = MapWorld(load_map("maps/office.yaml"), 612020880, obstacles=[BOX])
    rng = np.random.default_rng(0)
    try:
        for x0 in (37.85, 37.7, 37.5, 37.3):
            for y in (-0.5, -0.25):  # the face fills the window; its edge in the window
                print(x0, y, backing(world, rng, x0, y))
    finally:
        world.close()


if __name__ == "__main__":
    main()
