"""What a side window saw near stays there when it leaves the view.

The camera sees 45° either side of its axis; a box the drone comes up beside leaves the view
while it is still half a metre away, and a sideways move then meets it blind. NSIDORA reads
box faces there wrongly (0.2–0.5 m as 1.1–2 m) once they are in the picture again. In `eval
missions` (1-based) mission 27: the right window read a box ahead-right at 0.6–1.0 m as the
drone came up along the left of the corridor; stopped beside it (a remembered person ahead),
the controller tried the other side and slid right, into the box it could no longer see.

So a side window's near reading that the map does not explain — ``support`` frames in a row
nearer than ``near_m`` and nearer than the map's own walls along that window (less
``mapped_m`` for the estimate's drift), read while flying forward — is put on the map where that window's middle ray
says, and :meth:`keep_out` removes from a velocity the part that closes on any such point
out of the camera's view and nearer than ``keep_m``. Points are forgotten when the drone is
``forget_m`` away from them, or ``keep_s`` after they were seen. Windows with a person in them
are left to the person memory (people move).
"""
from __future__ import annotations

import math

import numpy as np

from ..maps import CorridorMap, free_distance, free_rectangles
from ..types import Pose, WindowDistances
from .map_obstacles import camera_xy, window_fans
from .person_memory import keep_out


class SideMemory:
    def __init__(self, m: CorridorMap, height: float, near_m: float = 1.0,
                 mapped_m: float = 0.4, support: int = 3, keep_m: float = 0.5,
                 forget_m: float = 1.5, keep_s: float = 10.0, hfov_deg: float = 90.0,
                 forward_m: float = 0.03, rays: int = 5, moving_m_s: float = 0.15):
        self.map, self.height, self.rects = m, height, free_rectangles(m)
        self.near_m, self.mapped_m, self.support = near_m, mapped_m, support
        self.keep_m, self.forget_m, self.keep_s = keep_m, forget_m, keep_s
        self.hfov_deg, self.forward_m, self.moving_m_s = hfov_deg, forward_m, moving_m_s
        left, _, right = window_fans(hfov_deg, rays)
        self.fans = (left, right)
        self.points: list[tuple[float, float, float]] = []  # x, y, t seen
        self._run = [0, 0]  # frames in a row each side window read near and unexplained
        self._seen_t: float | None = None

    def mapped(self, pose: Pose, side: int) -> float:
        """Metres to the map's nearest wall or box along side window ``side`` (0 left, 1
        right) from ``pose``."""
        yaw = math.radians(pose.yaw)
        cx, cy = camera_xy(pose, self.forward_m)
        reach = self.near_m + self.mapped_m
        return min(free_distance(self.map, cx, cy, yaw + a, reach, self.height, self.rects)
                   for a in self.fans[side])

    def see(self, d: WindowDistances | None, pose: Pose) -> None:
        """Take a new frame's side readings (seen from ``pose``, the map-frame estimate)."""
        if d is not None and d.t != self._seen_t:
            self._seen_t = d.t
            yaw = math.radians(pose.yaw)
            # Only flying on: hovering, one misread repeats every frame (a phantom beside the
            # drone kept it from sliding away from a person on the other side: mission 42).
            moving = pose.vx * math.cos(yaw) + pose.vy * math.sin(yaw) >= self.moving_m_s
            for side, (r, person) in enumerate(((d.left, d.people[0]), (d.right, d.people[2]))):
                if person or not moving or not r < self.near_m or \
                        not r < self.mapped(pose, side) - self.mapped_m:
                    self._run[side] = 0
                    continue
                self._run[side] += 1
                if self._run[side] >= self.support:
                    a = yaw + float(np.median(self.fans[side]))
                    cx, cy = camera_xy(pose, self.forward_m)
                    self.points.append((float(cx + r * math.cos(a)), float(cy + r * math.sin(a)), d.t))
            now = d.t
        else:
            now = self._seen_t if self._seen_t is not None else -math.inf
        self.points = [p for p in self.points
                       if math.hypot(p[0] - pose.x, p[1] - pose.y) < self.forget_m and
                       now - p[2] < self.keep_s]

    def keep_out(self, wx: float, wy: float, pose: Pose) -> tuple[float, float]:
        """The map-frame velocity less what closes on a remembered point out of view."""
        return keep_out([(x, y) for x, y, _ in self.points], wx, wy, pose, self.keep_m,
                        self.hfov_deg)
