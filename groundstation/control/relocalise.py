"""Re-localisation on the map's walls: the Flow deck's position estimate drifts (its optical
flow has a scale error of a percent or two and a random walk; a 36 m route ends 0.3–0.9 m
off), so the ground station keeps a map-frame correction of it, fixed from what NSIDORA reads
(``FlightConfig(relocalise=True)``, the default).

The correction is ``a + c·D``: a shift ``a`` and a scale error ``c`` times ``D``, how far the
estimate has moved since take-off. A three-state Kalman filter holds (a, c): the shift's
uncertainty grows with distance flown (the random walk), the scale's does not, so a fix after
a turn, which tells how far the last leg really was, could also correct every metre flown
after it.

Three kinds of fix, each a distance NSIDORA reads against the one the map gives from the
corrected estimate:
- the side walls (``_side_walls``): across the leg, while flying down a plain corridor;
- an opening in a side wall (``_mouth``): along the leg, the frame a side window's reading
  jumps from the wall to the far side of a corridor's mouth or a room;
- a wall facing the camera (``_facing_wall``, off: it lost missions).
The scale state and the openings are off by default (``scale_std=0``, ``mouths=False``): they
fixed the drift misses they were made for and lost as many missions elsewhere
(docs/flight.md). With ``scale_std=0`` the filter is the two-state one of before.
Readings much nearer than the map's walls are a box or a person and are left out, as are
readings while the drone moves fast or turns quickly (the frame and the pose would disagree).
"""
from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass, replace

import numpy as np

from ..maps import CorridorMap, Place, free_distance, free_rectangles
from ..planner import Leg
from ..types import Pose, WindowDistances
from .map_obstacles import window_fans
from .route import wrap


@dataclass(frozen=True)
class RelocaliseConfig:
    hfov_deg: float = 90.0  # the FPV camera's; the centre window is the middle half of the columns
    forward_m: float = 0.03  # camera ahead of the drone's centre
    near_m: float = 0.5  # the map's wall must be this far or more ...
    far_m: float = 1.8  # ... and no further, for a reading to count
    reading_std_m: float = 0.35  # one reading's error, inflated: successive frames share it
    walk_per_m: float = 0.004  # m² of position variance per metre flown (the random walk,
    # inflated: a failing Flow deck must move the correction fast, see safety.py)
    # The Flow deck's scale error, before any fix; 0 leaves it out (the default: with 0.02
    # and ``mouths``, 92/100 with 8 collisions on the held-out seed 1, against 94 with 6
    # without; docs/flight.md, eighteenth session).
    scale_std: float = 0.0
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
    # Fix along the leg where a side wall gives way to an opening (``_mouth``; off, as
    # ``scale_std``: it turned the three drift misses of seed 0 into landings, and no more).
    mouths: bool = False
    mouth_std_m: float = 0.15  # where the jump is seen: a frame or two late, yaw a few ° off
    mouth_search_m: float = 1.0  # the map's jump must lie this near the estimate
    wall_frames: int = 3  # frames on the wall ...
    open_frames: int = 2  # ... then frames open
    wall_read_m: float = 1.7  # a wall at the window's edge reads nearer than this (the
    jump_m: float = 0.45  # median of those frames); an opening this much further and past
    # it (NSIDORA reads no further than 2 m, and an opening 2.2-2.5 m away as 1.75-2.0 m)
    mouth_every_m: float = 1.5  # one fix per opening and side
    mouth_turn_deg: float = 4.0  # the heading steady over those frames (a 4° turn moves the
    # edge ray's mark on a wall 1 m off by 0.14 m) ...
    mouth_forward_m: float = 0.04  # ... and this much flown along the leg
    # A wall read past what else is known to stand in the picture (``update``'s clear_to_m,
    # less this: a person's front, NSIDORA's error) may be that instead.
    clear_margin_m: float = 0.4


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
        # The correction added to the estimate is a + c·D: (a_x, a_y, c), and its covariance.
        self.state = np.zeros(3)
        self.P = np.diag([config.start_std_m ** 2] * 2 + [config.scale_std ** 2])
        self._origin: np.ndarray | None = None  # the estimate at take-off
        self._D = np.zeros(2)  # the estimate's displacement from there, at the last pose
        self.fixes = 0  # readings of a facing wall taken in
        self.side_fixes = 0  # readings of the side walls taken in
        self._last: Pose | None = None
        self._seen_t: float | None = None
        self.mouth_fixes = 0  # along-the-leg fixes where a side wall opened
        self._history: deque[tuple[float, float, float]] = deque()  # (t, offset) after fixes
        # Per side (left, right): (reading, x, y, yaw) of the last frames, and metres flown
        # since that side's last fix at an opening.
        n = config.wall_frames + config.open_frames
        self._sides: tuple[deque, deque] = (deque(maxlen=n), deque(maxlen=n))
        self._fans = window_fans(config.hfov_deg, 7)  # left, centre, right windows' rays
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

    @property
    def offset(self) -> np.ndarray:
        """Metres added to the estimate at the last pose."""
        return self._offset_at(self._D)

    def _offset_at(self, displacement: np.ndarray) -> np.ndarray:
        return self.state[:2] + self.state[2] * displacement

    @property
    def scale_error(self) -> float:
        """How much further the estimate moves than the drone: 0.01 is 1 %."""
        return -float(self.state[2])

    def _displacement(self, pose: Pose) -> np.ndarray:
        if self._origin is None:
            return np.zeros(2)
        return np.array([pose.x, pose.y]) - self._origin

    def correct(self, pose: Pose) -> Pose:
        o = self._offset_at(self._displacement(pose))
        return replace(pose, x=pose.x + float(o[0]), y=pose.y + float(o[1]))

    def _fix(self, h: np.ndarray, innovation: float, std: float, gate=None) -> bool:
        """Take in one measurement: the truth lies ``innovation`` metres further along ``h``
        (a map-frame row) than the corrected estimate, read with ``std``. ``gate(s)``: the
        largest innovation believed, given its variance ``s``."""
        H = np.array([h[0], h[1], float(h @ self._D)])
        s = float(H @ self.P @ H) + std ** 2
        if gate is not None and abs(innovation) > gate(s):
            return False
        gain = self.P @ H / s
        self.state += gain * innovation
        self.P -= np.outer(gain, H @ self.P)
        return True

    def update(self, pose: Pose, d: WindowDistances | None, leg: Leg | None = None,
               clear_to_m: float = math.inf) -> bool:
        """Grow the uncertainty by the distance flown; take ``d`` in if it is new and usable
        (the side walls too, when ``leg``, the leg being flown, is given). True when it was
        taken in. ``clear_to_m``: something known stands this far ahead in the picture (the
        person a follow flight follows, in both side windows): only walls that read nearer
        by ``clear_margin_m`` are used, and no openings."""
        cfg = self.cfg
        if self._origin is None:
            self._origin = np.array([pose.x, pose.y])
        self._D = self._displacement(pose)
        if self._last is not None:
            flown = math.dist((pose.x, pose.y), (self._last.x, self._last.y))
            self.P[:2, :2] += np.eye(2) * cfg.walk_per_m * flown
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
        side = cfg.sides and leg is not None and \
            self._side_walls(px, py, yaw, d, leg, clear_to_m - cfg.clear_margin_m)
        mouth = cfg.mouths and leg is not None and clear_to_m == math.inf and \
            self._mouth(px, py, yaw, d, leg)
        taken = (cfg.facing and self._facing_wall(px, py, yaw, d)) or side or mouth
        if taken:
            self._history.append((d.t, float(self.offset[0]), float(self.offset[1])))
        return taken

    def _side_walls(self, px: float, py: float, yaw: float, d: WindowDistances,
                    leg: Leg, within_m: float = math.inf) -> bool:
        """A cross-track fix from the two side windows. Flying down a corridor, each side
        window's nearest surface is that side's wall, at the window's outer edge (the edge
        ray meets the wall most steeply): a reading r there puts the wall r·sin(edge) to the
        side. Both walls give the cross-track; where they agree, nothing else is in either
        window (a box or person ahead makes both read nearer, which moves the two
        cross-tracks apart), and NSIDORA's bias on walls, the same on both sides, cancels."""
        cfg = self.cfg
        if any(d.people[0::2]) or not (math.isfinite(d.left) and math.isfinite(d.right)):
            return False
        psi, _, n = _leg_frame(leg, yaw)
        if abs(math.degrees(psi)) > cfg.side_yaw_deg:
            return False
        edge, half = math.radians(cfg.hfov_deg / 2), leg.width / 2
        cross = float(n @ (np.array([px, py]) - np.array(leg.start.xy)))
        # The map must show the same from here: plain side walls at the window's edges,
        # nothing nearer inside either window (a corridor's mouth, a room, an end wall).
        for sign, wall in ((1, half - cross), (-1, half + cross)):
            expected = wall / math.sin(edge + sign * psi)
            if expected > within_m:
                return False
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
        self._fix(n, z - cross, cfg.side_std_m)  # the truth is further along n by z - cross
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
        psi, u, n = _leg_frame(leg, yaw)
        straight = abs(math.degrees(psi)) <= cfg.side_yaw_deg
        edge = math.radians(cfg.hfov_deg / 2)
        taken = False
        for k, (sign, reading, person) in enumerate(((1, d.left, d.people[0]),
                                                     (-1, d.right, d.people[2]))):
            frames = self._sides[k]
            frames.append((reading if straight and not person else math.nan, px, py, yaw))
            if len(frames) < frames.maxlen or self._since_mouth[k] < cfg.mouth_every_m:
                continue
            seen = list(frames)
            wall, opened = seen[:cfg.wall_frames], seen[cfg.wall_frames:]
            near = float(np.median([f[0] for f in wall]))  # (the last may be rising)
            if not (near < cfg.wall_read_m and all(
                    f[0] >= max(near + cfg.jump_m, cfg.wall_read_m) for f in opened)):
                continue  # (NaN, a turn or a person, fails both)
            # Flown past the edge, not turned past it: a camera swinging round a corner sees
            # the wall give way too (office 30: 0.34 m the wrong way, into the end wall).
            forward = (np.array(seen[-1][1:3]) - np.array(seen[0][1:3])) @ u
            if max(abs(wrap(f[3] - yaw)) for f in seen) > math.radians(cfg.mouth_turn_deg) or \
                    forward < cfg.mouth_forward_m:
                continue
            _, fx, fy, _ = opened[0]  # the first frame past the edge
            shift = self._jump(fx, fy, yaw, self._fans[0 if sign > 0 else 2], u)
            if shift is None:
                continue
            # Where the edge ray passes the edge depends on how far the wall is beside the
            # drone too: a/tan(angle to the leg) ahead of it. So the jump measures the error
            # along the leg less 1/tan of it across toward that wall (along the edge ray's
            # normal, at 45°): where the cross-track is uncertain (no side fixes since a
            # turn), the Kalman gain shares the shift out between the two.
            H = u - sign * n / math.tan(edge + sign * psi)
            if not self._fix(H, shift, cfg.mouth_std_m, gate=lambda s: 3.0 * math.sqrt(s)):
                continue
            self._since_mouth[k] = 0.0
            self.mouth_fixes += 1
            taken = True
        return taken

    def _jump(self, x: float, y: float, yaw: float, fan: np.ndarray, u: np.ndarray,
              step: float = 0.02) -> float | None:
        """Metres along ``u`` from (x, y) to the nearest point where the map's ray at the
        outer edge of a side window (``fan``: its rays, from the camera's axis) passes from a
        wall in reading range to 0.8 m further or more, the whole window open beyond it;
        None where there is none within ``mouth_search_m``."""
        cfg = self.cfg
        angle = float(fan[np.argmax(np.abs(fan))])
        reach = cfg.wall_read_m + 1.5
        shifts = np.arange(-cfg.mouth_search_m, cfg.mouth_search_m + step / 2, step)
        r = np.array([self._window.cast(x + t * u[0], y + t * u[1], yaw, angle, reach)
                      for t in shifts])
        jumps = np.flatnonzero((r[:-1] < cfg.wall_read_m) & (r[1:] > r[:-1] + 0.8))
        for i in sorted(jumps, key=lambda i: abs(shifts[i])):
            t = float(shifts[i] + step / 2)
            beyond = x + (t + 0.1) * u[0], y + (t + 0.1) * u[1]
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
        if not self._fix(u, -innovation, cfg.reading_std_m,
                         gate=lambda s: min(cfg.gate_m, max(0.15, 2.5 * math.sqrt(s)))):
            return False
        self.fixes += 1
        return True


def corridor_leg(m: CorridorMap, x: float, y: float, yaw: float,
                 within_deg: float = 15.0) -> Leg | None:
    """The corridor (x, y) lies in, as a leg the way the drone faces (``yaw`` rad): for a
    flight with no route (following a person), the leg ``Relocaliser.update`` fixes the
    side walls against. None in a room, or where no corridor's axis lies within
    ``within_deg`` of the yaw either way."""
    for c in m.corridors:
        if not c.contains(x, y):
            continue
        _, _, ux, uy = c.axis
        off = abs(math.degrees(wrap(yaw - math.atan2(uy, ux))))
        a, b = Place(c.a, c.ends[0]), Place(c.b, c.ends[1])
        if off <= within_deg:
            return Leg(a, b, c.length, c.width)
        if off >= 180.0 - within_deg:
            return Leg(b, a, c.length, c.width)
    return None


def _leg_frame(leg: Leg, yaw: float) -> tuple[float, np.ndarray, np.ndarray]:
    """The yaw off ``leg``'s direction (rad), and that direction and its left as unit rows."""
    (x0, y0), (x1, y1) = leg.start.xy, leg.end.xy
    h = math.atan2(y1 - y0, x1 - x0)
    u = np.array([math.cos(h), math.sin(h)])
    return wrap(yaw - h), u, np.array([-u[1], u[0]])
