"""Time to contact while backing away from the office's box face (the closing memory's probe
in docs/experiments/closing_probe.patch), with the window full of the face (y = -0.5) and
with the face's edge in it (y = -0.25, 0.11 m in from the box's side): per frame, the exact
centre distance beside the distance the shrinking gives (None: no rate). A developer's aid.

    MUJOCO_GL=egl python docs/experiments/probe_edge.py
"""
import math

import cv2
import numpy as np

from groundstation.maps import load_map
from groundstation.perception.looming import Looming
from groundstation.sim.camera import Artefacts
from groundstation.sim.world import MapWorld
from groundstation.bench.looming import BOX, FPS
world = MapWorld(load_map("maps/office.yaml"), 612020880, obstacles=[BOX])
rng = np.random.default_rng(0)
for start in (37.85, 37.7, 37.5, 37.3):
  for y in (-0.5, -0.25):
    loom, art = Looming(), Artefacts()
    speed = -0.15; dt = 1/FPS
    out=[]
    for i in range(16):
        x = start + speed*dt*i
        img = art.apply(cv2.cvtColor(world.render(x, y, 1.1, 0.0), cv2.COLOR_RGB2BGR), rng)
        tr = world.window_distances(x, y, 1.1, 0.0)[1]
        r = loom.update(i*dt, img)
        d = speed/r if (r is not None and r < 0) else math.inf
        out.append((round(tr,2), round(d,2) if math.isfinite(d) else None))
    print(start, y, out)
world.close()
