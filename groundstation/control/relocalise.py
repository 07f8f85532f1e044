"""Re-localisation on the map's walls: the Flow deck's position estimate drifts (its optical
flow has a scale error of about 1 % and a random walk; a 36 m route ends 0.3–0.7 m off), so
the ground station can keep a map-frame correction of it, fixed from what NSIDORA reads
(``FlightConfig(relocalise=True)``; off by default: over 100 missions NSIDORA's wall readings
were not yet good enough for it to gain, see ``docs/flight.md``).

When the centre window should see a wall of the map close by (0.5–1.8 m: NSIDORA's decision
area, where its classes are finest — that is at every corner, where the drone stops in front of
the far wall and turns), the reading is compared with the distance the map gives from the
corrected estimate. The difference is the estimate's error along the ray; a two-state Kalman
filter weighs it against how far the drone has flown since the last fix. Readings much nearer
than the map's wall are a box or a person and are left out (the innovation gate), as are
readings while the drone moves fast or turns quickly (the frame and the pose would disagree).
"""
from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np

from ..maps import CorridorMap, free_distance, free_rectangles
from ..types import Pose, WindowDistances
from .route import wrap


@dataclass(frozen=True)
class RelocaliseConfig:
    hfov_deg: float = 90.0  # the FPV camera's; the centre window is the middle half of the columns
    forward_m: float = 0.03  # camera ahead of the drone's centre
    near_m: float = 0.5  # the map's wall must be this far or more ...
    far_m: float = 1.8  # ... and no further, for a reading to count
    reading_std_m: float = 0.35  # one reading's error, inflated: successive frames share it
    drift_per_m: float = 0.004  # m² of position variance per metre flown (≈ 1 % scale error)
    start_std_m: float = 0.05  # at take-off, on the place it starts from
    facing_deg: float = 12.0  # the wall's nearest point within this of the camera's axis
    gate_m: float = 0.45  # innovations larger than this (or 2.5 σ) are something else
    max_speed: float = 1.0  # m/s; faster, frame and pose are too far apart
    max_turn_deg_s: float = 60.0  # deg/s, likewise


class CentreWindow:
    """The map's walls as the centre window sees them: 9 horizontal rays across its columns
    (every 8th), cast from the camera, ``forward_m`` ahead of the drone's centre."""

    def __init__(self, m: CorridorMap, height: float, hfov_deg: float = 90.0,
                 forward_m: float = 0.03):
        self.map, self.height, self.forward_m = m, height, forward_m
        self.rects = free_rectangles(m)
        half = math.atan(0.5 * math.tan(math.radians(hfov_deg) / 2))  # the middle half
        self.fan = np.linspace(-half, half, 9)

    def ranges(self, x: float, y: float, yaw: float, reach: float) -> list[float]:
        """Metres along each ray from the drone at (x, y) facing ``yaw`` (rad, map frame)."""
        cx, cy = x + self.forward_m * math.cos(yaw), y + self.forward_m * math.sin(yaw)
        return [free_distance(self.map, cx, cy, yaw + a, reach, self.height, self.rects)
                for a in self.fan]


class Relocaliser:
    """``correct(pose)`` gives the pose in the map frame; ``update(pose, distances)`` takes a
    new NSIDORA reading into the correction. Both take the drone's own estimate."""

    def __init__(self, m: CorridorMap, height: float,
                 config: RelocaliseConfig = RelocaliseConfig()):
        self.cfg = config
        self._window = CentreWindow(m, height, config.hfov_deg, config.forward_m)
        self.offset = np.zeros(2)  # added to the estimate
        self.P = np.eye(2) * config.start_std_m ** 2
        self.fixes = 0  # readings taken in
        self._last: Pose | None = None
        self._seen_t: float | None = None

    def correct(self, pose: Pose) -> Pose:
        return replace(pose, x=pose.x + float(self.offset[0]), y=pose.y + float(self.offset[1]))

    def update(self, pose: Pose, d: WindowDistances | None) -> bool:
        """Grow the uncertainty by the distance flown; take ``d`` in if it is new and usable.
        True when it was taken in."""
        cfg = self.cfg
        if self._last is not None:
            flown = math.dist((pose.x, pose.y), (self._last.x, self._last.y))
            self.P += np.eye(2) * cfg.drift_per_m * flown
            dt = pose.t - self._last.t
            turned = math.degrees(wrap(math.radians(pose.yaw - self._last.yaw)))
            turning = dt > 0 and abs(turned) / dt > cfg.max_turn_deg_s
        else:
            turning = False
        self._last = pose
        fast = math.hypot(pose.vx, pose.vy) > cfg.max_speed
        if d is None or d.t == self._seen_t or turning or fast or not math.isfinite(d.centre):
            return False
        self._seen_t = d.t
        p = self.correct(pose)
        lag = min(max(pose.t - d.t, 0.0), 0.2)  # the frame is older: where it was taken
        px, py = p.x - pose.vx * lag, p.y - pose.vy * lag
        yaw = math.radians(p.yaw)
        ranges = self._window.ranges(px, py, yaw, cfg.far_m + 1.0)
        fan = self._window.fan
        k = int(np.argmin(ranges))
        expected = ranges[k]
        # Only a wall that faces the camera: one seen at the window's edge (a corridor's side
        # wall, grazed) moves with every degree of yaw, and NSIDORA reads it worst.
        facing = abs(fan[k]) <= math.radians(cfg.facing_deg)
        if not (cfg.near_m <= expected <= cfg.far_m and facing):
            return False
        u = np.array([math.cos(yaw + fan[k]), math.sin(yaw + fan[k])])
        # The reading is the true range; the map's from the estimate is short by the error
        # along the ray: innovation = e·u, where the estimate is the truth plus e.
        innovation = d.centre - expected
        s = float(u @ self.P @ u) + cfg.reading_std_m ** 2
        if abs(innovation) > min(cfg.gate_m, max(0.15, 2.5 * math.sqrt(s))):
            return False
        gain = self.P @ u / s
        self.offset -= gain * innovation
        self.P -= np.outer(gain, u @ self.P)
        self.fixes += 1
        return True
