"""``groundstation bench render``: the simulated FPV camera's render rate (MuJoCo, offscreen,
256×160) and the cost of the world's other per-frame queries (window labels by
``mj_multiRay``, collisions)."""
from __future__ import annotations

import numpy as np

from . import rate
from ..maps import load_map
from ..sim.world import MapWorld


def run(seconds: float = 2.0, map_path: str = "maps/lab.yaml") -> dict:
    m = load_map(map_path)
    world = MapWorld(m, 0)
    rng = np.random.default_rng(0)
    poses = [(float(rng.uniform(0, 26)), float(rng.uniform(-0.8, 0.8)), 1.0,
              float(rng.uniform(-180, 180))) for _ in range(64)]
    try:
        render = rate(lambda n: world.render(*poses[n % 64]), seconds)
        labels = rate(lambda n: world.window_distances(*poses[n % 64]), seconds / 2)
        collide = rate(lambda n: world.collision(*poses[n % 64][:3]), seconds / 2)
    finally:
        world.close()
    h, w = world.camera.height, world.camera.width
    return {"render_fps": render, "render_size": f"{w}x{h}", "window_labels_per_s": labels,
            "collisions_per_s": collide, "map": map_path}


def format_table(r: dict) -> str:
    return "\n".join([
        f"simulated world ({r['map']}), one thread",
        f"  render {r['render_size']} (MuJoCo offscreen)   {r['render_fps']:10.0f} frames/s",
        f"  window labels (mj_multiRay)          {r['window_labels_per_s']:10.0f} /s",
        f"  collision checks (mj_collision)      {r['collisions_per_s']:10.0f} /s"])
