"""The map's own obstacles in the three windows.

A map may mark what stands in its corridors for good (a cabinet, a printer: ``obstacles:``).
NSIDORA reads those like anything else, and misreads them like anything else: in `eval
missions` mission 76 (1-based) the lab's box beside the corridor read 0.8–1.1 m in the right
window while it was 0.15–0.26 m away, and the drone slid into it. So each window's distance is
handed on as the nearer of the reading and the map's boxes along that window's rays, cast
from the (corrected) estimate. The walls are left to the reading: the corridor's side walls
are in every side window, and a drifted estimate would put them where they are not.

Out of the camera's view the readings say nothing, and a return to the centre line after
avoiding slides the drone sideways: ``keep_out`` can cap the velocity's part toward a map box
by the distance left to it (one run's mission 10, eighteenth session: back toward the line
past a box at the lab's wall, into its corner 57° off the camera's axis). Opt-in
(``keep_gain``): with it, and the opt-in re-localisation of that session, 100 held-out
missions were no safer (docs/flight.md).
"""
from __future__ import annotations

import math
from dataclasses import replace

import numpy as np

from ..maps import CorridorMap
from ..types import Pose, WindowDistances


def window_fans(hfov_deg: float = 90.0, rays: int = 9) -> tuple[np.ndarray, ...]:
    """Rays left of the camera's axis (rad) through the left, centre and right windows (the
    centre window: the middle half of the picture's columns)."""
    edge = math.radians(hfov_deg / 2)
    mid = math.atan(0.5 * math.tan(edge))
    return (np.linspace(0.0, edge, rays), np.linspace(-mid, mid, rays),
            np.linspace(-edge, 0.0, rays))


def cap_closing(wx: float, wy: float, ux: float, uy: float,
                allowed: float = 0.0) -> tuple[float, float]:
    """The velocity (``wx``, ``wy``) with its part along the unit (``ux``, ``uy``) cut to at
    most ``allowed`` m/s; the rest kept."""
    closing = wx * ux + wy * uy
    if closing <= allowed:
        return wx, wy
    return wx - (closing - allowed) * ux, wy - (closing - allowed) * uy


def camera_xy(pose: Pose, forward_m: float) -> np.ndarray:
    """Where the camera is on the map: ``forward_m`` ahead of the drone's centre."""
    yaw = math.radians(pose.yaw)
    return np.array([pose.x + forward_m * math.cos(yaw), pose.y + forward_m * math.sin(yaw)])


class MapObstacles:
    def __init__(self, m: CorridorMap, height: float, hfov_deg: float = 90.0,
                 forward_m: float = 0.03, rays: int = 9, reach: float = 5.0,
                 stop_m: float = 0.2, keep_gain: float = 0.0):
        self.lo = np.array([ob.min for ob in m.obstacles if ob.height > height], float)
        self.hi = np.array([ob.max for ob in m.obstacles if ob.height > height], float)
        self.forward_m, self.reach = forward_m, reach
        self.stop_m, self.keep_gain = stop_m, keep_gain
        self.fans = window_fans(hfov_deg, rays)

    def ranges(self, pose: Pose) -> tuple[float, float, float]:
        """Metres to the nearest map obstacle in each window from ``pose`` (inf: none)."""
        if not len(self.lo):
            return math.inf, math.inf, math.inf
        yaw = math.radians(pose.yaw)
        o = camera_xy(pose, self.forward_m)
        out = []
        for fan in self.fans:
            a = yaw + fan
            d = np.stack([np.cos(a), np.sin(a)], axis=1)[:, None, :]  # rays × 1 × 2
            with np.errstate(divide="ignore", invalid="ignore"):
                t0, t1 = (self.lo - o) / d, (self.hi - o) / d  # rays × boxes × 2 (slabs)
            t0, t1 = np.nan_to_num(t0, nan=-np.inf), np.nan_to_num(t1, nan=np.inf)
            near = np.minimum(t0, t1).max(axis=2)
            far = np.maximum(t0, t1).min(axis=2)
            hit = (near <= far) & (far > 0) & (near < self.reach)
            out.append(float(np.where(hit, np.maximum(near, 0.0), np.inf).min()))
        return out[0], out[1], out[2]

    def __call__(self, d: WindowDistances | None, pose: Pose) -> WindowDistances | None:
        if d is None or not len(self.lo):
            return d
        left, centre, right = self.ranges(pose)
        return replace(d, left=min(d.left, left), centre=min(d.centre, centre),
                       right=min(d.right, right))

    def keep_out(self, wx: float, wy: float, pose: Pose) -> tuple[float, float]:
        """The map-frame velocity (``wx``, ``wy``) with its speed toward each map box's
        nearest point capped at ``keep_gain`` × (distance − ``stop_m``): nothing at
        ``stop_m``, 0.4 m/s at 0.6 m (the drone's own stopping distance and the estimate's
        error both need the room). ``keep_gain`` 0 (the default) leaves the velocity alone:
        no safer over 100 held-out missions (docs/flight.md, eighteenth session)."""
        if not len(self.lo) or self.keep_gain <= 0.0:
            return wx, wy
        p = np.array([pose.x, pose.y])
        for near in np.clip(p, self.lo, self.hi):  # each box's nearest point
            gap = near - p
            dist = float(np.hypot(*gap))
            if dist < 1e-6:
                continue
            wx, wy = cap_closing(wx, wy, *(gap / dist),
                                 max(0.0, self.keep_gain * (dist - self.stop_m)))
        return wx, wy
