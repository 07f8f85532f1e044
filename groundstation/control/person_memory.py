"""Where a person was seen near, they still stand.

The person detector loses people as they come close (cut by the picture, turned sideways,
blurred), and NSIDORA reads a person 0.2–0.6 m ahead as 0.9–1.9 m. So the frame after the
detector's last box often reads the way clear, and the drone flies on into the person it was
slowing down for. And people the drone passes leave its 90° view while they are still beside
it, where a sideways step meets them. In `eval missions` (1-based):
- mission 39: flagged 0.73 m ahead, the next frame read 1.91 m with no box; the drone sped up;
- mission 1: a walker stood aside 0.5 m ahead waiting for the drone; the detector lost them
  at 0.5 m, the readings said 0.6–1.5 m, and the drone crept into them;
- mission 91: a waiting walker 0.4 m ahead-left left the view as the drone slid left, into them.

People come and go, so they are remembered where they were seen, on the map, for
``keep_s`` after the last sighting (walkers wait up to 4 s for a drone in their way, then
turn back), as upright cylinders of ``radius``:
- each window's reading is handed on as the nearer of the reading and the remembered people
  along that window's rays;
- :meth:`keep_out` removes from a velocity the part that closes on a remembered person out
  of the camera's view and nearer than ``keep_m`` (centre to centre).

Only people seen nearer than ``near_m`` are remembered: further ones are seen again before
they matter. A box or wall is the closing memory's business (``closing.py``).
"""
from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np

from ..types import Pose, WindowDistances
from .map_obstacles import camera_xy, cap_closing, window_fans
from .route import wrap


@dataclass
class _Seen:
    x: float
    y: float
    t: float


class PersonMemory:
    def __init__(self, keep_s: float = 3.0, near_m: float = 2.0, radius: float = 0.25,
                 keep_m: float = 0.8, same_m: float = 0.35, hfov_deg: float = 90.0,
                 forward_m: float = 0.03):
        self.keep_s, self.near_m, self.radius = keep_s, near_m, radius
        self.keep_m, self.same_m = keep_m, same_m
        self.hfov_deg, self.forward_m = hfov_deg, forward_m
        self.fans = window_fans(hfov_deg)
        self.people: list[_Seen] = []

    def see(self, d: WindowDistances | None, pose: Pose) -> None:
        """Remember the people in ``d`` (seen from ``pose``, the map-frame estimate). A
        sighting replaces what was remembered within ``same_m`` of it (two people side by
        side stay two); a remembered person is forgotten ``keep_s`` after the last sighting.
        (Forgetting one in good view but not detected failed: the detector misses people
        side-on at the picture's edge at 1 m.)"""
        if d is None:
            return
        yaw = math.radians(pose.yaw)
        cx, cy = camera_xy(pose, self.forward_m)
        for r, bearing in d.people_at:
            if not r < self.near_m:
                continue
            a = yaw + bearing
            x, y = cx + (r + self.radius) * math.cos(a), cy + (r + self.radius) * math.sin(a)
            self.people = [p for p in self.people if math.hypot(p.x - x, p.y - y) >= self.same_m]
            self.people.append(_Seen(x, y, d.t))
        self.people = [p for p in self.people if d.t - p.t < self.keep_s]

    def ranges(self, pose: Pose) -> tuple[float, float, float]:
        """Metres to the nearest remembered person in each window from ``pose`` (inf: none)."""
        if not self.people:
            return math.inf, math.inf, math.inf
        yaw = math.radians(pose.yaw)
        o = camera_xy(pose, self.forward_m)
        c = np.array([(p.x, p.y) for p in self.people]) - o  # people × 2
        out = []
        for fan in self.fans:
            a = yaw + fan
            u = np.stack([np.cos(a), np.sin(a)], axis=1)  # rays × 2
            along = u @ c.T  # rays × people
            miss2 = (c ** 2).sum(axis=1)[None, :] - along ** 2
            inside = self.radius ** 2 - miss2
            hit = (inside >= 0) & (along > 0)
            t = np.maximum(along - np.sqrt(np.maximum(inside, 0.0)), 0.0)
            out.append(float(np.where(hit, t, np.inf).min()))
        return out[0], out[1], out[2]

    def __call__(self, d: WindowDistances | None, pose: Pose) -> WindowDistances | None:
        """``d`` with the remembered people in its windows (after :meth:`see`). Not flagged
        as people: the detector also fires on box faces, and a flag keeps the closing
        memory from recording what is read there (remembered, a person stands still)."""
        if d is None or not self.people:
            return d
        left, centre, right = self.ranges(pose)
        return replace(d, left=min(d.left, left), centre=min(d.centre, centre),
                       right=min(d.right, right))

    def keep_out(self, wx: float, wy: float, pose: Pose) -> tuple[float, float]:
        """The map-frame velocity (``wx``, ``wy``) less what closes on any remembered person
        out of the camera's view and nearer than ``keep_m`` (those in view are in the
        readings, and the arbiter steers round them)."""
        yaw = math.radians(pose.yaw)
        for p in self.people:
            dx, dy = p.x - pose.x, p.y - pose.y
            dist = math.hypot(dx, dy)
            if dist >= self.keep_m or dist < 1e-6 or \
                    abs(math.degrees(wrap(math.atan2(dy, dx) - yaw))) < self.hfov_deg / 2:
                continue
            wx, wy = cap_closing(wx, wy, dx / dist, dy / dist)
        return wx, wy
