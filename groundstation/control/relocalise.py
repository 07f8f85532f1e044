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
from collections import deque
from dataclasses import dataclass, replace

import numpy as np

from ..maps import CorridorMap, free_distance, free_rectangles
from ..planner import Leg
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
    # Fix along the camera's axis on a wall that faces it: off, it lost missions (with the
    # side walls on, 2 collisions in the 5 drift-failed missions re-flown, against none).
    facing: bool = False
    sides: bool = True  # fix across the leg on the corridor's two side walls
    side_std_m: float = 0.3  # one cross-track measurement's error, inflated likewise
    side_agree_m: float = 0.25  # the two walls' cross-tracks must agree this well
    side_yaw_deg: float = 15.0  # flying this close to the leg's direction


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
        return [self.cast(x, y, yaw, a, reach) for a in self.fan]

    def cast(self, x: float, y: float, yaw: float, angle: float, reach: float) -> float:
        """Metres along one ray ``angle`` (rad) left of the camera's axis, from the camera."""
        cx, cy = x + self.forward_m * math.cos(yaw), y + self.forward_m * math.sin(yaw)
        return free_distance(self.map, cx, cy, yaw + angle, reach, self.height, self.rects)


class Relocaliser:
    """``correct(pose)`` gives the pose in the map frame; ``update(pose, distances)`` takes a
    new NSIDORA reading into the correction. Both take the drone's own estimate."""

    def __init__(self, m: CorridorMap, height: float,
                 config: RelocaliseConfig = RelocaliseConfig()):
        self.cfg = config
        self._window = CentreWindow(m, height, config.hfov_deg, config.forward_m)
        self.offset = np.zeros(2)  # added to the estimate
        self.P = np.eye(2) * config.start_std_m ** 2
        self.fixes = 0  # readings of a facing wall taken in
        self.side_fixes = 0  # readings of the side walls taken in
        self._last: Pose | None = None
        self._seen_t: float | None = None
        self._history: deque[tuple[float, float, float]] = deque()  # (t, offset) after fixes

    def spread(self, now: float, window_s: float) -> float:
        """Metres the correction has spanned over the last ``window_s`` (the diagonal of the
        box round its values): a drifting estimate moves it slowly and once after a corner;
        a failing one throws it back and forth."""
        while self._history and self._history[0][0] < now - window_s:
            self._history.popleft()
        if not self._history:
            return 0.0
        xs, ys = [h[1] for h in self._history], [h[2] for h in self._history]
        return math.hypot(max(xs) - min(xs), max(ys) - min(ys))

    def correct(self, pose: Pose) -> Pose:
        return replace(pose, x=pose.x + float(self.offset[0]), y=pose.y + float(self.offset[1]))

    def update(self, pose: Pose, d: WindowDistances | None, leg: Leg | None = None) -> bool:
        """Grow the uncertainty by the distance flown; take ``d`` in if it is new and usable
        (the side walls too, when ``leg``, the leg being flown, is given). True when it was
        taken in."""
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
        side = cfg.sides and leg is not None and self._side_walls(px, py, yaw, d, leg)
        taken = (cfg.facing and self._facing_wall(px, py, yaw, d)) or side
        if taken:
            self._history.append((d.t, float(self.offset[0]), float(self.offset[1])))
        return taken

    def _side_walls(self, px: float, py: float, yaw: float, d: WindowDistances,
                    leg: Leg) -> bool:
        """A cross-track fix from the two side windows. Flying down a corridor, each side
        window's nearest surface is that side's wall, at the window's outer edge (the edge
        ray meets the wall most steeply): a reading r there puts the wall r·sin(edge) to the
        side. Both walls give the cross-track; where they agree, nothing else is in either
        window (a box or person ahead makes both read nearer, which moves the two
        cross-tracks apart), and NSIDORA's bias on walls, the same on both sides, cancels."""
        cfg = self.cfg
        if any(d.people[0::2]) or not (math.isfinite(d.left) and math.isfinite(d.right)):
            return False
        (x0, y0), (x1, y1) = leg.start.xy, leg.end.xy
        h = math.atan2(y1 - y0, x1 - x0)
        psi = wrap(yaw - h)
        if abs(math.degrees(psi)) > cfg.side_yaw_deg:
            return False
        edge, half = math.radians(cfg.hfov_deg / 2), leg.width / 2
        n = np.array([-math.sin(h), math.cos(h)])  # the leg's left
        cross = float(n @ (np.array([px, py]) - np.array([x0, y0])))
        # The map must show the same from here: plain side walls at the window's edges,
        # nothing nearer inside either window (a corridor's mouth, a room, an end wall).
        for sign, wall in ((1, half - cross), (-1, half + cross)):
            expected = wall / math.sin(edge + sign * psi)
            rays = [self._window.cast(px, py, yaw, sign * a, expected + 0.5)
                    for a in (edge, edge / 2, 0.0)]
            if abs(rays[0] - expected) > 0.05 or min(rays[1:]) < expected:
                return False
        from_left = half - d.left * math.sin(edge + psi)
        from_right = d.right * math.sin(edge - psi) - half
        if abs(from_left - from_right) > cfg.side_agree_m:
            return False
        z = (from_left + from_right) / 2
        if abs(z) > half:
            return False
        s = float(n @ self.P @ n) + cfg.side_std_m ** 2
        gain = self.P @ n / s
        self.offset += gain * (z - cross)  # the truth is further along n by the innovation
        self.P -= np.outer(gain, n @ self.P)
        self.side_fixes += 1
        return True

    def _facing_wall(self, px: float, py: float, yaw: float, d: WindowDistances) -> bool:
        cfg = self.cfg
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
