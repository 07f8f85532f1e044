"""The flight controller: route following plus obstacle arbitration, to body-frame hover
setpoints (vx forward, vy left, yaw rate), one call per control tick.

How the two combine, and why:
- The drone flies *along the leg* in the map frame (speed from the arbitration, the distance
  left and the turn ahead) and holds a lateral offset from the leg's centre line with a
  proportional term. The camera faces down the leg, so what it sees is what the drone flies
  into; at a corner the drone stops and turns before it goes on.
- Avoidance moves that offset toward the free side while anything is in the decision or
  danger zone — all the way to the room that side has, since three distances cannot say how
  wide the thing ahead is — and biases the heading toward that side (so the camera looks into
  the gap it is taking). The offset is held for ``hold_m`` flown along the leg after the last
  obstacle reading, then decays with distance flown: a box seen ahead is still beside the
  drone when the camera no longer sees it, and its far corner is passed a box length later.
- When the offset has used up the room on the chosen side and the way is still blocked, the
  other side is tried.
- Close to the goal the offset and the bias fade out: the drone must land on the place.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, replace

from ..planner import Route
from ..types import Pose, WindowDistances
from .avoidance import BLIND, DANGER, SAFE, Arbiter, Decision, Zones
from .closing import ClosingConfig, ClosingMemory
from .map_obstacles import MapObstacles
from .obstacle_grid import GridConfig, ObstacleGrid
from .person_memory import PersonMemory
from .relocalise import Relocaliser
from .route import Progress, RouteFollower, wrap


@dataclass(frozen=True)
class FlightConfig:
    cruise: float = 0.6  # m/s along the route in the safe zone
    lateral_max: float = 0.45  # m/s sideways
    accel: float = 0.4  # m/s², braking before a corner or the goal
    corner_speed: float = 0.15  # m/s into a turn of more than ``corner_deg``
    corner_deg: float = 20.0
    yaw_gain: float = 2.0  # deg/s per degree of heading error
    yaw_rate_max: float = 90.0  # deg/s
    heading_gate_deg: float = 35.0  # no forward motion while the heading is off by more
    cross_gain: float = 1.2  # 1/s, lateral velocity per metre of offset error
    offset_rate: float = 0.5  # m/s the avoidance offset moves at full urgency
    offset_decay_m: float = 2.5  # m of safe flight (after ``hold_m``) to forget 63 % of the offset
    hold_m: float = 1.5  # m flown along the leg after the last obstacle before the offset decays
    wall_margin: float = 0.6  # m kept between the drone's centre and a corridor wall (see Zones.safe)
    max_bias_deg: float = 20.0  # heading turned toward the free side at full urgency
    flip_after_s: float = 1.5  # s stopped at the edge of the room before trying the other side
    flip_progress_m: float = 0.5  # m got on along the leg that forgets the time stopped
    goal_fade_m: float = 1.2  # offset and bias fade to zero over the last metres
    arrive_m: float = 0.15  # goal reached this close (along and across the last leg) ...
    settled_m_s: float = 0.1  # ... moving slower than this (the land command stops it there)
    settle_s: float = 3.0  # or after this long within ``settle_m`` of it (held off by something)
    settle_m: float = 0.4
    relocalise: bool = True  # fix the estimate on the map's side walls (relocalise.py)
    closing: bool = True  # check a learned model's readings against the approach (closing.py)
    closing_config: ClosingConfig = ClosingConfig()  # ... with these settings
    person_memory_s: float = 3.0  # a person seen near stands there this long after (person_memory.py)
    looming: bool = False  # time to contact in the closing memory (closing.py; experimental)
    parallax: bool = False  # sideways parallax in the closing memory (closing.py; experimental)
    side_parallax: bool = False  # ... and on the side windows (closing.py; experimental)
    grid: bool = False  # the readings kept on the map (obstacle_grid.py; experimental)
    grid_config: GridConfig = GridConfig()  # ... with these settings


@dataclass(frozen=True, slots=True)
class Command:
    vx: float  # m/s body forward
    vy: float  # m/s body left
    yaw_rate: float  # deg/s
    progress: Progress
    decision: Decision
    offset: float  # m, the lateral offset held from the leg's centre line
    arrived: bool
    # What the arbiter decided on: the readings with the people memory, the map's own
    # obstacles, the grid and the closing memory put in (None: no readings yet).
    acted_on: WindowDistances | None = None


class FlightController:
    """``relocaliser``: corrects the drone's position estimate on the map's walls (see
    ``relocalise``); every pose the controller uses is the corrected one (``map_pose``).
    ``closing``: what the arbiter is given instead of the readings themselves (see
    ``closing``): None for exact ones. ``known``: the map's own obstacles, put into the
    readings (``map_obstacles``). A person seen near is remembered where they stood for
    ``person_memory_s``: in the readings, and kept out of the drone's way (``person_memory``).
    ``grid``: the readings kept on the map (``obstacle_grid``), put in the same two ways."""

    def __init__(self, route: Route, zones: Zones = Zones(), config: FlightConfig = FlightConfig(),
                 relocaliser: Relocaliser | None = None, closing: ClosingMemory | None = None,
                 known: MapObstacles | None = None, grid: ObstacleGrid | None = None):
        self.follower = RouteFollower(route)
        self.relocaliser = relocaliser
        self.closing = closing
        self.known = known
        self.grid = grid
        self.people = PersonMemory(config.person_memory_s) if config.person_memory_s > 0 else None
        self.arbiter = Arbiter(zones)
        self.cfg = config
        self.offset = 0.0
        self._leg = 0
        self._t: float | None = None
        self._cornered_s, self._cornered_at = 0.0, 0.0
        self._along: float | None = None
        self._clear_m = math.inf  # m flown along the leg since the last obstacle reading
        self._near_goal_t: float | None = None  # first tick within ``settle_m`` of the goal
        self._heading: float | None = None  # rad, the last tick's leg (for the turn onto the next)

    def map_pose(self, pose: Pose) -> Pose:
        return self.relocaliser.correct(pose) if self.relocaliser else pose

    def step(self, pose: Pose, distances: WindowDistances | None, now: float) -> Command:
        cfg = self.cfg
        if self.relocaliser:
            self.relocaliser.update(pose, distances, self.follower.current)
        pose = self.map_pose(pose)
        if self.grid:
            self.grid.see(distances, pose)
        if self.people:
            self.people.see(distances, pose)
            distances = self.people(distances, pose)
        if self.known:
            distances = self.known(distances, pose)
        if self.grid:
            distances = self.grid(distances, pose)
        if self.closing:
            distances = self.closing(distances, pose)
        dt = 0.0 if self._t is None else min(max(now - self._t, 0.0), 0.2)
        self._t = now
        prog = self.follower.update(pose.x, pose.y)
        if self.grid:
            self.grid.progress(prog.left_total, now)
        if prog.leg != self._leg:  # a new leg: its own centre line, nothing to avoid yet
            turn = math.inf if self._heading is None else \
                abs(math.degrees(wrap(prog.heading - self._heading)))
            self._leg, self.offset, self._along, self._clear_m = prog.leg, 0.0, None, math.inf
            # Nor a side, round a corner: one chosen for the last leg's end wall, kept onto
            # the new leg, is a side of *that* leg (seed 1 mission 20: chosen left facing
            # south at a corner, it became "south" going west, toward the box the right window
            # was clear of). Straight on past a place, it still holds: forgotten there, the
            # drone chose afresh beside a walker and slid into them (seed 1 mission 46).
            if turn > cfg.corner_deg:
                self.arbiter.side = 0.0
        self._heading = prog.heading
        flown = 0.0 if self._along is None else max(0.0, prog.along - self._along)
        self._along = prog.along
        leg = self.follower.current
        fade = min(1.0, max(0.0, prog.left_total / cfg.goal_fade_m)) if self.follower.last_leg \
            else 1.0
        room = max(0.0, leg.width / 2 - cfg.wall_margin) * fade
        # At the edge of the room on the chosen side, that side's window reads the wall the
        # drone has moved to: no sign of a wrong choice (the flip below is for that case).
        chosen = self.arbiter.side
        decision = self.arbiter.decide(distances, now,
                                       switch=not _at_edge(self.arbiter.side, prog.cross, room))
        leg_error = abs(math.degrees(wrap(prog.heading - math.radians(pose.yaw))))
        if leg_error > cfg.heading_gate_deg and chosen == 0.0 and self.arbiter.side != 0.0:
            # Turned away from the leg (at a corner), the camera's left is not the leg's
            # left: choose once it faces down the leg. Meanwhile hold where it is.
            self.arbiter.side = 0.0
            decision = replace(decision, side=0.0)

        # The lateral offset: pushed by avoidance to the chosen side's room, held while the
        # obstacle is passed, then forgotten with distance flown.
        if decision.zone in (SAFE, BLIND):  # (a side of 0 otherwise: hold the offset)
            self._clear_m += flown
            if self._clear_m > cfg.hold_m:
                self.offset *= math.exp(-flown / cfg.offset_decay_m)
        elif decision.side:
            self._clear_m = 0.0
            target = decision.side * room
            step = cfg.offset_rate * max(decision.urgency, 0.5) * dt
            self.offset += max(-step, min(step, target - self.offset))
        else:
            # Held (close beside, on the side away from the chosen one): where it is. The
            # offset it was moving to would carry it on toward what is that close (mission
            # 76, 1-based: two walkers 0.3 m to the right, the drone slid into them).
            self._clear_m = 0.0
            self.offset = prog.cross
        self.offset = max(-room, min(room, self.offset))
        # Out of room on the chosen side and stopped by what is ahead (or held by something
        # close beside) for ``flip_after_s`` in all, without getting on: try the other side.
        # Creeping on in the decision zone does not count: at the edge of the room that is
        # how a box beside the path is passed, and flipping there flies into it.
        side = self.arbiter.side
        at_edge = _at_edge(side, prog.cross, room)
        if decision.zone in (SAFE, BLIND) or not at_edge or \
                prog.along - self._cornered_at > cfg.flip_progress_m:
            self._cornered_s, self._cornered_at = 0.0, prog.along
        elif decision.zone == DANGER or decision.side == 0.0:  # stopped, or held
            self._cornered_s += dt
            if self._cornered_s > cfg.flip_after_s:
                self.arbiter.side = -side
                self._cornered_s, self._cornered_at = 0.0, prog.along

        # Heading: down the leg, turned toward the free side while avoiding.
        # The bias fades as the offset uses up the room on that side: turned toward a wall
        # it would only see the wall.
        spare = (room - decision.side * self.offset) / room if room > 0 else 0.0
        bias = math.radians(cfg.max_bias_deg) * decision.side * decision.urgency * fade * \
            min(1.0, max(0.0, spare))
        heading_error = math.degrees(wrap(prog.heading + bias - math.radians(pose.yaw)))
        yaw_rate = max(-cfg.yaw_rate_max, min(cfg.yaw_rate_max, cfg.yaw_gain * heading_error))

        # Speed along the leg.
        end_speed = 0.0 if self.follower.last_leg else (
            cfg.cruise if math.degrees(self.follower.turn_after()) < cfg.corner_deg
            else cfg.corner_speed)
        to_go = max(prog.left_on_leg, 0.0)
        speed = min(cfg.cruise * decision.speed_scale,
                    math.sqrt(end_speed ** 2 + 2 * cfg.accel * to_go))
        if leg_error > cfg.heading_gate_deg + cfg.max_bias_deg * abs(decision.side):
            speed = min(speed, 0.0)  # turn first (backing off is still allowed)
        elif speed > 0:
            speed *= max(0.0, math.cos(math.radians(leg_error)))
        arrived = self._arrived(prog, pose, now)
        if self.follower.last_leg:  # come to rest on the goal, not past it
            speed = min(speed, cfg.cross_gain * to_go)
        if arrived or (self.follower.last_leg and prog.left_on_leg < 0):
            speed = min(speed, 0.0) if not arrived else 0.0
            if prog.left_on_leg < 0:  # overshot: come back
                speed = max(-0.2, cfg.cross_gain * prog.left_on_leg)

        lateral = -cfg.cross_gain * (prog.cross - self.offset)
        lateral = max(-cfg.lateral_max, min(cfg.lateral_max, lateral))

        # Map-frame velocity → body frame.
        h, yaw = prog.heading, math.radians(pose.yaw)
        wx = speed * math.cos(h) - lateral * math.sin(h)
        wy = speed * math.sin(h) + lateral * math.cos(h)
        if self.people:
            wx, wy = self.people.keep_out(wx, wy, pose)
        if self.known:
            wx, wy = self.known.keep_out(wx, wy, pose)
        if self.grid:
            wx, wy = self.grid.keep_out(wx, wy, pose)
        vx = wx * math.cos(yaw) + wy * math.sin(yaw)
        vy = -wx * math.sin(yaw) + wy * math.cos(yaw)
        if decision.zone == DANGER:
            # Nothing carries the drone toward what is that close ahead: not the cross-track
            # term either, which at a corner points down the old leg (mission 30, 1-based:
            # the estimate 0.6 m short of the corner, the new leg's line pulled the drone into
            # the end wall it was facing, 0.47 m off).
            vx = min(vx, 0.0)
        return Command(vx, vy, yaw_rate, prog, decision, self.offset, arrived, distances)

    def _arrived(self, prog: Progress, pose: Pose, now: float) -> bool:
        """At the goal: within ``arrive_m`` of it and settled (landing from 0.35 m/s, as an
        along-track test alone allowed, slid 0.2–0.4 m on: missions 80 and 91 of the
        thirteenth session landed 0.52 and 0.54 m off); or ``settle_s`` within ``settle_m``."""
        cfg = self.cfg
        if not self.follower.last_leg:
            return False
        off = math.hypot(max(prog.left_on_leg, 0.0), prog.cross)
        if off >= cfg.settle_m:
            self._near_goal_t = None
            return False
        if self._near_goal_t is None:
            self._near_goal_t = now
        settled = math.hypot(pose.vx, pose.vy) < cfg.settled_m_s
        return (off < cfg.arrive_m and settled) or now - self._near_goal_t >= cfg.settle_s


def _at_edge(side: float, cross: float, room: float) -> bool:
    """Moved (within 5 cm) all the way to the room on the chosen ``side``."""
    return side != 0.0 and side * cross >= room - 0.05
