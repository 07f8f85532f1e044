"""The person follower: body-frame hover setpoints (vx forward, vy left, yaw rate) that keep
the tracked person in view and a set distance ahead, one call per control tick.

How, and why:
- Where the person walked is kept as a *trail* of map-frame points (the drone's position
  estimate plus the person's range — from the box height — and bearing). The drone flies
  along the trail, not straight at the person: round a corner the straight line goes
  through the wall; the trail goes where the person could walk. With the map, it flies
  straight to the farthest trail point in a clear line (string pulling): it cuts the
  corners the person walked round, and a point it has overshot is not flown back to.
- The range is smoothed frame by frame (a frame is taken once, however many control ticks
  see it); one reading off by more than a third of it, beyond what the time since the last
  reading allows, is doubted until three in a row agree: a bad box (a passer-by's legs) must
  not make the person jump. A box the picture cuts gives no reading: feet cut off, the
  person is no further than the set distance; head cut off too, as near as its width says
  (doubted as a jump is: a loose box, or one the pitching camera cuts, is wide).
- Speed along the trail closes the error between the trail length (drone → person) and the
  set distance, plus, with ``feed_forward``, the person's own velocity: their walking speed
  (from how their position moved, smoothed) along the walking direction the heading network
  reads from the crop. A person who turns towards the drone slows it at once, before the
  range has shrunk; one walking away is followed without the steady lag a proportional loop
  alone keeps (speed / gain: 1.4 m at 1.1 m/s).
- Round a corner the person is hidden until the drone reaches it; 2 m behind, that is a
  second or two of the walk out of view at every turn. Where the person's walk (on along
  the corridor, as for a lost person below) will be out of the drone's line of sight on
  the map in ``corner_ahead_s``, and further away, the drone closes in to
  ``corner_distance`` before they turn it.
- Yaw turns the camera onto the person (proportional to the box's bearing).
- Obstacles: anything in a window nearer than the person seen now is an obstacle (with the
  person lost, anything: they may be what it reads); in the danger zone forward motion
  stops and the drone slides away from the nearer side.
- Walls on the map: where the velocity asked would take the drone within ``wall_m`` of a
  wall in ``wall_tau`` seconds (and nearer than it is now), it is turned up to 60° off
  along the wall, or slowed, or stopped: the readings can be wrong (a misread side window
  pushed it into a corridor's wall) and the map is not. The estimate is: on the camera
  alone the follow flight does not re-localise (with a Multi-ranger deck it can:
  ``following.py``, ``relocalise``), and after 20–30 m the Flow deck's is 0.2–0.3 m off,
  so the margin is 0.4 m; a side window reading in the danger zone (an inner corner being
  cut) also slows the drone to a creep. The walls are each corridor's own
  (``CorridorMap.clearance``: inner corners square, a margin more); where they leave no
  way on, the floor's own (``wall_distance``), which puts none across a slanting junction.
- Backwards (a person walking at the drone) is limited to ``back_max``: the camera does not
  see behind; people step aside for a hovering drone.
- Lost (no detection for ``lost_after_s``): for ``predict_s``, follow where the person
  should be by now (on from the last sighting at their pace, bending with the corridor as
  a walker does: a person lost at a corner is round it) as if it were them: along the trail
  and on along that walk, at the set distance, the camera towards them (at a creep where
  they were lost nearer than ``near_lost_m`` with nothing of the map between: beside the
  drone, out of the picture, not gone). The walk starts where they were read, or where a
  misread range puts them beyond a wall, on the open floor along the line of sight; and
  without the part of their velocity toward the drone (walking at it, they would still be
  in view: that part is a range read nearer and nearer). Then fly to where
  they were last seen and sweep by yawing toward the side they left by; ``land_after_s``
  after the last sighting the flight lands.
"""
from __future__ import annotations

import functools
import math
from dataclasses import dataclass

import numpy as np

from ..types import PersonTrack, Pose, WindowDistances
from .route import wrap

FOLLOWING, SEARCHING, TRAILING = "following", "searching", "trailing"
PATH_STEP_M = 0.2  # spacing of the predicted walk of a lost person
OPEN_ON_M = 1.5  # open floor ahead that a predicted walk goes on along
TURNS_DEG = (0,) + tuple(s * t for t in range(10, 91, 10) for s in (1, -1))  # smaller first
# Where a misread range may have put a person, along the line of sight (m): nearer first.
ALONG_SIGHT_M = np.array([s * 0.1 * k for k in range(1, 9) for s in (-1, 1)])


@dataclass(frozen=True)
class FollowConfig:
    distance: float = 2.0  # m kept to the person (along the trail)
    range_gain: float = 1.0  # m/s per metre of distance error
    yaw_gain: float = 2.5  # deg/s per degree of bearing
    yaw_rate_max: float = 120.0  # deg/s
    speed_max: float = 1.3  # m/s
    back_max: float = 0.4  # m/s backwards
    feed_forward: bool = True  # add the person's velocity along their heading
    walk_max: float = 1.8  # m/s, the most a walking speed estimate is believed
    speed_tau: float = 0.6  # s, smoothing of the person's velocity
    range_smoothing: float = 0.4  # of each new range reading taken
    range_gate: float = 0.35  # a reading this far off the range (fraction of it) is doubted ...
    range_gate_n: int = 3  # ... until this many in a row agree (a bad box, a passer-by)
    range_rate: float = 2.5  # m/s the range may change between readings (walk + flight)
    heading_tau: float = 0.5  # s, averaging of the heading estimates
    moving_min: float = 0.3  # m/s: below this the person stands, nothing to feed forward
    ff_back_max: float = 0.3  # m/s the feed-forward may take off (walking at the drone)
    crumb_m: float = 0.25  # m between trail points
    reached_m: float = 0.35  # m: a trail point this near is passed
    lost_after_s: float = 0.6  # s without a detection: trailing, then searching
    land_after_s: float = 15.0  # s without a detection: land
    search_rate: float = 40.0  # deg/s
    acquire_s: float = 5.0  # s looking straight ahead for a person not seen yet, before searching
    predict_s: float = 6.0  # s after the last sighting the camera looks where they should be
    predict_max_m: float = 8.0  # m the prediction walks on, at most
    danger: float = 0.5  # m, a window this near (and nearer than the person) stops forward motion
    side_push: float = 0.4  # m/s away from a near side
    slow: float = 1.0  # m, an obstacle nearer than this (and than the person) slows the drone
    slow_speed: float = 0.3  # m/s
    open_bearing: float = 15.0  # deg: a person seen whole this near the axis opens the way
    wall_m: float = 0.4  # m kept from the map's walls (by the drifting estimate) ...
    wall_tau: float = 0.5  # s ... by where the velocity would take the drone in this time
    near_lost_m: float = 1.2  # m: lost nearer than this in plain sight, looked for at a creep
    corner_distance: float = 1.0  # m kept while the person is about to walk out of sight ...
    corner_ahead_s: float = 1.2  # s ... round a corner: where they will be this soon is hidden
    sight_m: float = 0.1  # m a line of sight keeps from the map's walls


@dataclass(frozen=True, slots=True)
class FollowCommand:
    vx: float
    vy: float
    yaw_rate: float
    state: str
    range_m: float | None  # straight-line range to the person, last known
    lost_s: float  # how long the person has been out of sight
    feed_forward: float  # m/s of the speed that came from the heading


class PersonFollower:
    """``free(x, y)``: whether a map point is open floor (the corridor map's test, with a
    margin): trail points a bad range puts inside a wall are not flown to; ``frees``, the
    same for arrays of points, if given. ``clearance(x, y)``: metres from a map point to the
    nearest wall (``CorridorMap.clearance``); ``clearances``, the same for arrays of points
    (``CorridorMap.clearances``), if given; ``floor_clearance(x, y)``, to the nearest wall of
    the floor as a whole (``CorridorMap.wall_distance``), if given."""

    def __init__(self, config: FollowConfig = FollowConfig(), free=None, clearance=None,
                 clearances=None, frees=None, floor_clearance=None):
        self.cfg = config
        self.free, self.clearance, self.floor_clearance = free, clearance, floor_clearance
        # Lines of sight and open runs test many points at once, on the latency path (a
        # point at a time they took 1–2 ms a step); without the map's array forms, one by one.
        self.clearances = clearances or (np.vectorize(clearance, otypes=[float])
                                         if clearance is not None else None)
        self.frees = frees or (np.vectorize(free, otypes=[bool]) if free is not None else None)
        self.range: float | None = None
        self.trail: list[tuple[float, float]] = []  # map frame, oldest first; last = the person
        self._last_bearing = 0.0
        self._seen_t: float | None = None
        self._doubted = 0  # range readings in a row far off the range
        self._range_t = 0.0  # when the last range reading was taken
        self._pos: tuple[float, float, float] | None = None  # t, x, y of the person
        self._seen_from: tuple[float, float] | None = None  # the drone, at the last sighting
        self._vel = (0.0, 0.0)
        self._last_vel = (0.0, 0.0)  # the person's velocity at the last sighting
        self._path_from: float | None = None  # the sighting the predicted walk starts at
        self._path: list[tuple[float, float]] = []
        self._heading_xy: tuple[float, float] | None = None
        self._heading_t: float | None = None
        self._start: float | None = None
        self._open_t = -math.inf  # when the person was last seen whole near the axis
        self._soon: tuple = (None, [])  # (what it was walked out from, the walk) for _hiding_soon

    # ------------------------------------------------------------ what was seen
    def _observe(self, pose: Pose, tr: PersonTrack) -> None:
        if not tr.seen or tr.t == self._seen_t:
            return  # a prediction, or the frame the last tick already took
        self._seen_t = tr.t
        self._last_bearing = tr.bearing
        self._seen_from = (pose.x, pose.y)
        rng = tr.range_m
        if tr.feet_angle is not None and tr.feet_angle > 0.05 and tr.width_range_m is None:
            # Where the feet meet the floor (the camera's height known) says the range better
            # than the box's height: a detector's box is often the right place at the wrong
            # scale, its bottom edge rarely wrong. Not for a box the picture cuts at the
            # top: at cruise height a person whose head is out of the picture is too near
            # for their feet to be in it, so its bottom edge is not where they stand
            # (unseen6262 walk 305: a person turned back at the drone, 0.6 m off, read at
            # 1.9 m from it, and the drone crept on into them).
            ground = pose.z / math.tan(tr.feet_angle)
            if 0.5 < ground < 10.0:
                rng = ground
        if rng is None:
            if self.range is not None:
                # Feet out of the picture: nearer than where they would show (about the set
                # distance at cruise height), so never a reason to close in. Head cut off,
                # they are nearer still: the box's width says about how near (ring walk 0:
                # a person turning back at the walk's end read 2.0 m at 0.4 m, and the drone
                # landed on them). Not for the feet alone: a walker's box is wider than
                # their shoulders, and read so a person at 2.4 m was 1.2-1.4 m.
                # Doubted as any reading is (unseen8181 walk 1402: one loose box cut at the
                # top read 0.84 m for 2.2; held there, the drone waited for a person
                # walking away round a corner). It leaves ``_range_t`` where the last
                # height reading put it: a width only ever brings the range nearer, and is
                # too rough to restart the next reading's allowance from.
                if tr.cut_below:
                    self.range = min(self.range, self.cfg.distance)
                if tr.width_range_m is not None and tr.width_range_m < self.range and \
                        not self._doubt(tr.width_range_m, tr.t):
                    self.range = tr.width_range_m
                    self._to_trail(*self._at(pose, tr))  # the way to them ends there
            return
        if self._doubt(rng, tr.t):
            return
        self._range_t = tr.t
        # Box heights are noisy (a detector's box, a stride): the range is smoothed.
        self.range = rng if self.range is None else \
            self.range + self.cfg.range_smoothing * (rng - self.range)
        x, y = self._at(pose, tr)
        if self._pos is not None and tr.t > self._pos[0]:
            dt = tr.t - self._pos[0]
            k = min(1.0, dt / self.cfg.speed_tau)
            vx, vy = (x - self._pos[1]) / dt, (y - self._pos[2]) / dt
            self._vel = (self._vel[0] + k * (vx - self._vel[0]),
                         self._vel[1] + k * (vy - self._vel[1]))
        self._pos = (tr.t, x, y)
        self._last_vel = self._vel
        self._to_trail(x, y)

    def _doubt(self, rng: float, t: float) -> bool:
        """Whether a range reading is left untaken. A person does not jump: one box off by
        a third (a passer-by's legs, a wall's edge) is not taken; a few in a row are
        (unseen4242 walk 200: one box read 3.9 m for 2.4, and the drone sped up past a
        walker; unseen77 walk 102: 0.8 m for 2.2, and the walk predicted from it turned
        back); then the range starts again from them. Since the last reading taken, the
        range may have changed at up to ``range_rate`` (feet cut off give no reading)."""
        if self.range is not None and abs(rng - self.range) > \
                self.cfg.range_gate * self.range + self.cfg.range_rate * (t - self._range_t):
            self._doubted += 1
            if self._doubted < self.cfg.range_gate_n:
                return True
            self.range = None
        self._doubted = 0
        return False

    def _at(self, pose: Pose, tr: PersonTrack) -> tuple[float, float]:
        """Where the person is on the map, at the range along the track's bearing."""
        a = math.radians(pose.yaw) - tr.bearing
        return pose.x + self.range * math.cos(a), pose.y + self.range * math.sin(a)

    def _to_trail(self, x: float, y: float) -> None:
        if self.free is not None and not self.free(x, y):
            # A range that puts them nearer a wall than the free test allows: the open floor
            # beside it (ring walk 101: a person who turned back at the drone, read 0.25 m
            # inside the margin, was left off the trail, whose end still lay 1.9 m beyond
            # them; the drone flew on to it at 1.3 m/s, into them). Inside a wall: not a
            # place to fly to.
            floor = self._onto_floor(x, y)
            if floor is None:
                return
            x, y = floor
        # A person walking back the way they came shortens the trail: points they have
        # come back past go.
        while len(self.trail) >= 2 and math.dist(self.trail[-2], (x, y)) < \
                math.dist(self.trail[-2], self.trail[-1]):
            self.trail.pop()
        if not self.trail or math.dist(self.trail[-1], (x, y)) >= self.cfg.crumb_m:
            self.trail.append((x, y))
        else:
            self.trail[-1] = (x, y)

    def _smoothed_heading(self, tr: PersonTrack, yaw: float) -> float | None:
        """The walking direction in the map frame, averaged on the circle over about
        ``heading_tau`` (one crop's estimate is noisy, and front and back get mixed up)."""
        if tr.heading is not None and tr.seen and tr.t != self._heading_t:
            a = tr.heading + yaw - math.pi / 2  # camera-relative → map frame
            dt = 0.0 if self._heading_t is None else tr.t - self._heading_t
            k = 1.0 if self._heading_xy is None else min(1.0, dt / self.cfg.heading_tau)
            hx, hy = self._heading_xy or (0.0, 0.0)
            self._heading_xy = (hx + k * (math.cos(a) - hx), hy + k * (math.sin(a) - hy))
            self._heading_t = tr.t
        if self._heading_xy is None or math.hypot(*self._heading_xy) < 0.3:
            return None  # no estimate, or the estimates disagree
        return math.atan2(self._heading_xy[1], self._heading_xy[0])

    def predicted(self, lost_s: float) -> tuple[float, float] | None:
        """Where the person should be ``lost_s`` after the last sighting: on from there at
        their pace (a slow walk at least), along the way they were moving, turning where the
        corridor bends (the map's free test) as a walker does."""
        if self._pos is None:
            return None
        if self._path_from != self._pos[0]:  # walked out once per sighting, then looked up
            self._path_from, self._path = self._pos[0], self._walk_on(self.cfg.predict_max_m,
                                                                       lost=True)
        vx, vy = self._last_vel
        k = int(min(max(math.hypot(vx, vy), 0.6) * lost_s, self.cfg.predict_max_m) / PATH_STEP_M)
        return self._path[min(k, len(self._path) - 1)]

    def _walk_on(self, most_m: float, lost: bool = False) -> list[tuple[float, float]]:
        """The walk from the last sighting, ``PATH_STEP_M`` a point, ``most_m`` long at most:
        straight on while the next metre and a half is open floor, else the smallest turn
        that opens as much ahead, else the turn with the longest open run (the way the
        corridor goes on); a dead end ends it. From the open floor nearest the sighting.
        For a person ``lost``, without the part of their velocity toward the drone: walking
        at it they would still be in the picture, so that part is the range misread (lab
        walk 3: a person turning a corner 1.8 m ahead read nearer and nearer, 2.0 to 1.3 m,
        seemed to walk back at the drone; lost, their walk was predicted back past it, and
        the drone flew back along it)."""
        _, x, y = self._pos
        vx, vy = self._last_vel
        if lost and self._seen_from is not None:
            dx, dy = x - self._seen_from[0], y - self._seen_from[1]
            d = math.hypot(dx, dy)
            toward = -(vx * dx + vy * dy) / d if d > 1e-6 else 0.0
            if toward > 0:
                vx, vy = vx + toward * dx / d, vy + toward * dy / d
        if math.hypot(vx, vy) >= self.cfg.moving_min:
            heading = math.atan2(vy, vx)
        elif self._heading_xy is not None and math.hypot(*self._heading_xy) >= 0.3:
            heading = math.atan2(self._heading_xy[1], self._heading_xy[0])
        else:
            return [(x, y)]  # standing still: where they were
        steps = int(most_m / PATH_STEP_M)
        if self.free is None:  # no map: straight on
            return [(x + k * PATH_STEP_M * math.cos(heading),
                     y + k * PATH_STEP_M * math.sin(heading)) for k in range(steps + 1)]
        x, y = self._onto_floor(x, y) or (x, y)
        side = -1.0 if self._last_bearing > 0 else 1.0  # map-frame turn toward that side
        path = [(x, y)]

        def open_runs(angles, most=3.0):  # metres of open floor each way, in 0.3 m steps
            ds = _steps(most)
            cos = np.array([[math.cos(a)] for a in angles])
            sin = np.array([[math.sin(a)] for a in angles])
            free = self.frees(x + ds * cos, y + ds * sin)
            first_shut = np.where(free[:, :-1].all(axis=1), len(ds) - 1, np.argmin(free, axis=1))
            return ds[first_shut] - 0.3

        known = 0.0  # metres of open floor known ahead along the heading (one look, 3 m)
        for _ in range(steps):
            turn = 0
            if known < OPEN_ON_M:
                known = float(open_runs([heading])[0])
            if known < OPEN_ON_M:
                runs_m = open_runs([heading + math.radians(t * side) for t in TURNS_DEG])
                runs = dict(zip(TURNS_DEG, runs_m.tolist()))
                # The smallest turn that opens the way on, else the longest run (the first
                # of them: smaller turns win). Not the longest run first, in 30° turns: where
                # a narrow corridor slants on from a wide one, none of them lay along it, and
                # the walk turned back into the wide one (ring walk 101).
                turn = next((t for t in TURNS_DEG if runs[t] >= OPEN_ON_M), None)
                if turn is None:
                    turn = max(runs, key=runs.get)
                if runs[turn] < 0.3:
                    break
                known = runs[turn]
            heading += math.radians(turn * side)
            x, y = x + PATH_STEP_M * math.cos(heading), y + PATH_STEP_M * math.sin(heading)
            known -= PATH_STEP_M
            path.append((x, y))
        return path

    def _onto_floor(self, x: float, y: float) -> tuple[float, float] | None:
        """An open floor point (the free test's margin from the walls) for a sighting at
        (x, y): (x, y) itself where it is open; else along the line of sight from the drone,
        else the nearest within 0.5 m; None where none is. A sighting's range is often a few
        tenths off, and a person read nearer a wall than the free test allows walked on
        nowhere from there (office walk 2: 0.12 m from the far wall of the corridor the
        person had turned into; the prediction stayed put, and the drone flew at the wall
        looking the wrong way)."""
        if self.free(x, y):
            return x, y
        if self._seen_from is not None:
            # Along the line of sight first: the bearing is good to a degree or two, the
            # range is what a box misreads (ring walk 101: a person turning into a narrow
            # corridor 1.8 m ahead read 0.4 m beyond its wall; the nearest floor was the wide
            # corridor's they had left, and their walk was predicted on along it).
            sx, sy = self._seen_from
            d = math.hypot(x - sx, y - sy)
            if d > 1e-6:
                xs, ys = x + ALONG_SIGHT_M * (x - sx) / d, y + ALONG_SIGHT_M * (y - sy) / d
                ok = np.flatnonzero(self.frees(xs, ys) & (d + ALONG_SIGHT_M > 0.3))
                if len(ok):
                    return float(xs[ok[0]]), float(ys[ok[0]])
        r = np.repeat(np.arange(0.1, 0.51, 0.1), 16)
        a = np.tile(np.linspace(0.0, 2 * math.pi, 16, endpoint=False), 5)
        xs, ys = x + r * np.cos(a), y + r * np.sin(a)
        ok = np.flatnonzero(self.frees(xs, ys))
        return (float(xs[ok[0]]), float(ys[ok[0]])) if len(ok) else None

    def walking_speed(self) -> float:
        return min(self.cfg.walk_max, math.hypot(*self._vel))

    def _clear(self, a, b) -> bool:
        """Whether the straight line a → b is open floor (the map's free test every 0.15 m)."""
        n = max(1, int(math.dist(a, b) / 0.15))
        k = np.arange(1, n + 1, dtype=float)
        return bool(self.frees(a[0] + (b[0] - a[0]) * k / n,
                               a[1] + (b[1] - a[1]) * k / n).all())

    def _keeps(self, a, b, margin: float) -> bool:
        """Whether the line a → b keeps ``margin`` from the map's walls (every 0.1 m)."""
        n = max(1, int(math.dist(a, b) / 0.1))
        k = np.arange(1, n, dtype=float)
        return bool((self.clearances(a[0] + (b[0] - a[0]) * k / n,
                                     a[1] + (b[1] - a[1]) * k / n) >= margin).all())

    def _in_sight(self, a, b) -> bool:
        return self._keeps(a, b, self.cfg.sight_m)

    def _hiding_soon(self, pose: Pose) -> bool:
        """Whether the person, on along their walk for ``corner_ahead_s``, will be out of the
        drone's line of sight on the map, further away: about to turn a corner. (Someone
        walking back at the drone is never a reason to close in: unseen1218 walk 205, a
        dead end's turn, the drone flew into them.)"""
        if self.free is None or self.clearance is None or self._pos is None:
            return False
        # The walk changes with a sighting only; the control ticks between reuse it.
        key = (self._pos, self._vel, self._last_vel, self._heading_xy, self._last_bearing)
        if self._soon[0] != key:
            pace = max(self.walking_speed(), 0.6)
            self._soon = (key, self._walk_on(pace * self.cfg.corner_ahead_s))
        walk = self._soon[1]
        here = (pose.x, pose.y)
        return math.dist(here, walk[-1]) > math.dist(here, walk[0]) and \
            not self._in_sight(here, walk[-1])

    def _farthest_clear(self, here, points) -> int:
        """The index of the farthest of ``points`` the drone can fly to in a straight line
        (0 without a map, or when none is)."""
        if self.free is not None:
            for k in range(len(points) - 1, 0, -1):
                if self._clear(here, points[k]):
                    return k
        return 0

    def _trail_ahead(self, pose: Pose) -> tuple[tuple[float, float] | None, float]:
        """The next trail point to fly to and the trail's length from the drone to its end."""
        here = (pose.x, pose.y)
        # Passed points go; so do points behind a later one the drone is already nearer,
        # and those before the farthest one in a clear line.
        while len(self.trail) > 1 and (math.dist(here, self.trail[0]) < self.cfg.reached_m or
                                       math.dist(here, self.trail[1]) <
                                       math.dist(self.trail[0], self.trail[1])):
            self.trail.pop(0)
        del self.trail[:self._farthest_clear(here, self.trail)]
        if not self.trail:
            return None, 0.0
        return self.trail[0], _length(here, self.trail)

    def _phantom(self, pose: Pose, target: tuple[float, float] | None):
        """The way to ``target``, where the lost person should be now (``predicted``): the
        trail, then their predicted walk up to it; as (next point, length), or None."""
        if target is None or len(self._path) < 2:
            return None
        route = self.trail + self._path[1:self._path.index(target) + 1]
        here = (pose.x, pose.y)
        k = self._farthest_clear(here, route)
        return route[k], _length(here, route[k:])

    # ------------------------------------------------------------ the command
    def step(self, pose: Pose, track: PersonTrack | None, distances: WindowDistances | None,
             now: float) -> FollowCommand:
        cfg = self.cfg
        if track is not None:
            self._observe(pose, track)
        if self._start is None:
            self._start = now
        # Out of sight since the last sighting (or since the first step, for nobody seen yet).
        lost = now - (self._seen_t if self._seen_t is not None else self._start)
        visible = track is not None and lost <= cfg.lost_after_s
        yaw = math.radians(pose.yaw)
        point, length = self._trail_ahead(pose)
        ff, walked = 0.0, False
        if visible:
            # Round a corner the person is hidden until the drone reaches it: 2 m behind,
            # that is 2 s of a walk out of sight (issue 5's walks below 90 % in view were
            # that, corner by corner). Close in before they turn it.
            distance = cfg.corner_distance if self._hiding_soon(pose) else cfg.distance
            speed = cfg.range_gain * (length - distance) if point is not None else 0.0
            walk = self._smoothed_heading(track, yaw)
            if cfg.feed_forward and walk is not None and len(self.trail) >= 1 and \
                    self.walking_speed() >= cfg.moving_min:
                # The person's velocity along the trail's last direction (towards them):
                # walking away adds speed, walking at the drone takes it off.
                end = self.trail[-1]
                ref = self.trail[-2] if len(self.trail) >= 2 else (pose.x, pose.y)
                d = math.dist(ref, end)
                if d > 1e-6:
                    ux, uy = (end[0] - ref[0]) / d, (end[1] - ref[1]) / d
                    ff = self.walking_speed() * (math.cos(walk) * ux + math.sin(walk) * uy)
                    ff = max(-cfg.ff_back_max, ff)  # a front/back mix-up must not send it away
                    speed += ff
            bearing = track.bearing
            yaw_rate = -cfg.yaw_gain * math.degrees(bearing)
            state = FOLLOWING
        else:
            target = self.predicted(lost) if lost < cfg.predict_s else None
            phantom = self._phantom(pose, target)
            if phantom is not None:
                # Following where they should be, as if seen: at the set distance and their pace.
                point, length = phantom
                pace = min(cfg.walk_max, max(0.6, math.hypot(*self._last_vel)))
                hidden = self.clearance is not None and \
                    not self._in_sight((pose.x, pose.y), target)
                distance = cfg.corner_distance if hidden else cfg.distance
                speed = max(0.0, cfg.range_gain * (length - distance) + pace) \
                    if length > cfg.reached_m else 0.0
                if not hidden and self.range is not None and self.range < cfg.near_lost_m:
                    # Lost this near with nothing of the map between: beside the drone, out
                    # of the picture, not gone (unseen1313 walk 402: lost at 0.8 m, the
                    # phantom chased at 1.3 m/s into the person, who had stopped). Look first.
                    speed = min(speed, cfg.slow_speed)
            else:
                # On to the last sighting at the person's walking pace, never faster than
                # the trail's length calls for.
                speed = min(cfg.range_gain * length, max(0.3, self.walking_speed())) \
                    if point is not None and length > cfg.reached_m else 0.0
            look = None if target is None or math.dist(target, (pose.x, pose.y)) < 0.5 else \
                -wrap(math.atan2(target[1] - pose.y, target[0] - pose.x) - yaw)
            walked = point is not None and point in self.trail  # where they walked
            if point is not None and speed > 0:
                state = TRAILING  # on to where they were last seen
                bearing = -wrap(math.atan2(point[1] - pose.y, point[0] - pose.x) - yaw)
                if look is not None and abs(wrap(look - bearing)) < math.radians(60):
                    bearing = look  # facing where they should be, if the way is near it
                yaw_rate = -cfg.yaw_gain * math.degrees(bearing)
            else:
                state = SEARCHING
                self._vel = (0.0, 0.0)
                if self._seen_t is None and now - self._start < cfg.acquire_s:
                    yaw_rate = 0.0  # not seen yet: look where the person should be first
                elif look is not None:
                    yaw_rate = max(-cfg.search_rate * 1.5, min(
                        cfg.search_rate * 1.5, -cfg.yaw_gain * math.degrees(look)))
                else:
                    yaw_rate = (-1.0 if self._last_bearing > 0 else 1.0) * cfg.search_rate
                speed = 0.0
        speed = max(-cfg.back_max, min(cfg.speed_max, speed))
        # Along the trail (backwards: straight away from the person).
        if point is not None and speed > 0:
            direction = math.atan2(point[1] - pose.y, point[0] - pose.x)
        elif speed < 0 and self.trail:
            end = self.trail[-1]
            direction = math.atan2(end[1] - pose.y, end[0] - pose.x)
        else:
            direction, speed = yaw, 0.0
        rel = wrap(direction - yaw)
        vx, vy = speed * math.cos(rel), speed * math.sin(rel)
        if abs(math.degrees(rel)) > 60 and speed > 0:  # turn towards the way first
            vx, vy = vx * 0.3, vy * 0.3
        if distances is not None and now - distances.t < 0.5:
            left, centre, right = distances.as_tuple()
            # Nearer than the person seen now is something else; the person lost, anything
            # near is (office walk 4, deck and re-localiser: lost at 0.68 m, the last range
            # exempted every reading past 0.08 m, and the drone flew at 1.3 m/s into the
            # person it read at 0.25 m).
            person_near = ((self.range if self.range is not None else cfg.distance)
                           if visible else math.inf) - 0.6
            # The person seen whole near the middle of the picture: the way straight to them
            # is open (they would be hidden otherwise), so a nearer reading in the centre
            # window is its edges (the walls of a narrow corridor) or a misreading, and does
            # not slow the drone that flies at them; nor on the way to a point of the trail,
            # which they walked a moment ago. It still stops the drone in the danger zone.
            # The detector misses a far person in every other frame or so: the last such
            # sighting holds the way open for ``lost_after_s`` (ring walk 5 crept at 0.3 m/s
            # behind a person 4 m ahead on alternate frames, and lost them at the corner).
            if visible and track.seen and track.range_m is not None and \
                    abs(track.bearing) < math.radians(cfg.open_bearing):
                self._open_t = now
            way_open = walked or visible and now - self._open_t <= cfg.lost_after_s
            if centre < person_near:  # something between the drone and the person
                if centre < cfg.danger:
                    vx = min(vx, 0.0)
                elif centre < cfg.slow and not way_open:
                    vx = min(vx, cfg.slow_speed)
            if left < cfg.danger and left < person_near:
                vy -= cfg.side_push
            if right < cfg.danger and right < person_near:
                vy += cfg.side_push
            if min(left, right) < cfg.danger and min(left, right) < person_near:
                # Something that near ahead-beside: the inner corner of a turn being cut (ring
                # walk 5: at 1 m/s past a corner read at 0.25 m, into it, the estimate 0.25 m
                # off), a person stepped aside. No faster than a creep past it.
                vx = min(vx, cfg.slow_speed)
        if self.clearance is not None:
            vx, vy = self._within_walls(pose, vx, vy)
        yaw_rate = max(-cfg.yaw_rate_max, min(cfg.yaw_rate_max, yaw_rate))
        return FollowCommand(vx, vy, yaw_rate, state, self.range, lost, ff)

    def _within_walls(self, pose: Pose, vx: float, vy: float) -> tuple[float, float]:
        """The body-frame velocity, turned, slowed or stopped where it would take the drone
        within ``wall_m`` of a map wall in ``wall_tau`` s, nearer than it is now."""
        speed = math.hypot(vx, vy)
        if speed < 1e-6:
            return vx, vy
        cfg = self.cfg
        way = math.atan2(vy, vx)
        yaw = math.radians(pose.yaw)
        # Each corridor's own walls first (their inner corners square: a margin the drifting
        # estimate needs); where they leave no way, the floor's own, which where corridors
        # meet at a slant has none across the junction (unseen99 walk 1004: held 14 s by
        # one while the person walked on).
        for clearance in (self.clearance, self.floor_clearance):
            if clearance is None:
                continue
            here = clearance(pose.x, pose.y)
            for scale in (1.0, 0.5, 0.25):
                for turn in (0, 30, -30, 60, -60):
                    a = way + math.radians(turn)
                    d = scale * speed * cfg.wall_tau
                    ahead = (pose.x + d * math.cos(yaw + a), pose.y + d * math.sin(yaw + a))
                    if clearance(*ahead) >= min(cfg.wall_m, here):
                        s = scale * speed
                        return s * math.cos(a), s * math.sin(a)
        return 0.0, 0.0


@functools.cache
def _steps(most: float) -> np.ndarray:
    """The distances ``_walk_on`` tests a direction at, 0.3 m apart up to ``most``, summed
    as the loop they replace summed them, and then the first one past ``most``."""
    ds, d = [], 0.3
    while d <= most:
        ds.append(d)
        d += 0.3
    out = np.array(ds + [d])
    out.flags.writeable = False  # cached: shared by every call
    return out


def _length(here, points) -> float:
    """Metres from ``here`` through ``points`` in order."""
    return math.dist(here, points[0]) + sum(math.dist(a, b) for a, b in zip(points, points[1:]))
