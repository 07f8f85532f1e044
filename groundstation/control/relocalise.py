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
    side_clear_m: float = 1.7  # the centre window must read this far: nothing ahead
    # Fix along the leg where a side wall gives way to an opening (``_mouth``).
    mouths: bool = True
    mouth_std_m: float = 0.15  # where the jump is seen: a frame or two late, yaw a few ° off
    mouth_search_m: float = 1.0  # the map's jump must lie this near the estimate
    wall_frames: int = 3  # frames on the wall ...
    open_frames: int = 2  # ... then frames open
    wall_read_m: float = 1.7  # a wall at the window's edge reads nearer than this; an
    jump_m: float = 0.45  # opening this much further still (NSIDORA reads no further than
    # 2 m, and an opening 2.2-2.5 m away as 1.75-2.0 m)
    mouth_every_m: float = 1.5  # one fix per opening and side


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
        self.mouth_fixes = 0  # along-the-leg fixes where a side wall opened
        self._history: deque[tuple[float, float, float]] = deque()  # (t, offset) after fixes
        # Per side (left, right): (reading, x, y) of the last frames, and metres flown since
        # that side's last fix at an opening.
        n = config.wall_frames + config.open_frames
        self._sides: tuple[deque, deque] = (deque(maxlen=n), deque(maxlen=n))
        self._since_mouth = [math.inf, math.inf]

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
            self._since_mouth = [f + flown for f in self._since_mouth]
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
        mouth = cfg.mouths and leg is not None and self._mouth(px, py, yaw, d, leg)
        taken = (cfg.facing and self._facing_wall(px, py, yaw, d)) or side or mouth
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
        # A box or person ahead also fills the side windows' inner columns, and one side's
        # reading can then agree with the other's by chance (lab 49: 0.2 m off, beside a box).
        if d.centre < cfg.side_clear_m:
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

    def _mouth(self, px: float, py: float, yaw: float, d: WindowDistances, leg: Leg) -> bool:
        """An along-the-leg fix where a side wall gives way to an opening: a corridor's mouth,
        a room. Side walls fix only the cross-track, so on a long straight leg the Flow deck's
        scale error (1 %: 0.3 m in 28 m) grows unseen along it. A side window's nearest
        surface is the wall where its edge ray meets it; the frame that ray first passes the
        opening's near edge, the reading jumps from the wall's ~1.4 m to the far side of the
        opening (past 2 m, where NSIDORA stops), within a frame or two. Where the map shows
        that jump, within ``mouth_search_m`` of the estimate, is where the drone really was."""
        cfg = self.cfg
        (x0, y0), (x1, y1) = leg.start.xy, leg.end.xy
        h = math.atan2(y1 - y0, x1 - x0)
        straight = abs(math.degrees(wrap(yaw - h))) <= cfg.side_yaw_deg
        u = np.array([math.cos(h), math.sin(h)])
        edge = math.radians(cfg.hfov_deg / 2)
        taken = False
        for k, (sign, reading, person) in enumerate(((1, d.left, d.people[0]),
                                                     (-1, d.right, d.people[2]))):
            frames = self._sides[k]
            frames.append((reading if straight and not person else math.nan, px, py))
            if len(frames) < frames.maxlen or self._since_mouth[k] < cfg.mouth_every_m:
                continue
            wall, opened = list(frames)[:cfg.wall_frames], list(frames)[cfg.wall_frames:]
            near = max(r for r, _, _ in wall)
            if not (near < cfg.wall_read_m and all(
                    r >= max(near + cfg.jump_m, cfg.wall_read_m) for r, _, _ in opened)):
                continue  # (NaN, a turn or a person, fails both)
            _, fx, fy = opened[0]  # the first frame past the edge
            shift = self._jump(fx, fy, yaw, sign * edge, u)
            if shift is None:
                continue
            s = float(u @ self.P @ u) + cfg.mouth_std_m ** 2
            if abs(shift) > 3.0 * math.sqrt(s):
                continue
            gain = self.P @ u / s
            self.offset += gain * shift  # the truth is further along the leg by ``shift``
            self.P -= np.outer(gain, u @ self.P)
            self._since_mouth[k] = 0.0
            self.mouth_fixes += 1
            taken = True
        return taken

    def _jump(self, x: float, y: float, yaw: float, angle: float, u: np.ndarray,
              step: float = 0.02) -> float | None:
        """Metres along ``u`` from (x, y) to the nearest point where the map's ray at
        ``angle`` (from the camera's axis) passes from a wall in reading range to 0.8 m
        further or more, the whole window open beyond it; None where there is none within
        ``mouth_search_m``."""
        cfg = self.cfg
        reach = cfg.wall_read_m + 1.5
        shifts = np.arange(-cfg.mouth_search_m, cfg.mouth_search_m + step / 2, step)
        r = np.array([self._window.cast(x + t * u[0], y + t * u[1], yaw, angle, reach)
                      for t in shifts])
        jumps = np.flatnonzero((r[:-1] < cfg.wall_read_m) & (r[1:] > r[:-1] + 0.8))
        for i in sorted(jumps, key=lambda i: abs(shifts[i])):
            t = float(shifts[i] + step / 2)
            beyond = x + (t + 0.1) * u[0], y + (t + 0.1) * u[1]
            fan = np.linspace(0.0, angle, 7)  # the window's rays on that side
            if min(self._window.cast(*beyond, yaw, a, reach) for a in fan) > cfg.wall_read_m + 0.3:
                return t
        return None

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
