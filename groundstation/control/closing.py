"""What is ahead does not get further away by flying toward it.

NSIDORA reads some surfaces wrongly and steadily: a box face that fills the frame shows no
floor line, only texture, and reads 0.6–1.0 m from 1.3 m away down to a few centimetres, so
the drone creeps into it. One frame cannot tell 0.4 m from 0.8 m there; the readings from
further off, where the floor line was in view, and the drone's own motion since can. The
centre window records where along the camera's axis each reading puts the thing ahead
(distance flown + the median of the last three readings), and the centre distance handed on
to the arbiter is the smaller of the new reading and the nearest *supported* place minus what
has been flown since. A place is supported when ``support`` recorded places lie within
``tol_m`` of each other: a face read steadily, or misread steadily as the drone closes in (the
places then creep along with it, a centimetre a frame, and the first of them stay), is
supported at once; NSIDORA's stray near readings, scattered from frame to frame, are not
(the tenth session's nearest-of-all kept them: facing a wall 1.5 m off read 0.25–1.45 m, the
drone dithered until its time ran out).

Only what the map does not explain is remembered: a reading as far as the map's own walls
along the window (within the drift of the estimate) may be a wall the drone flies beside,
which stays as far away however far it flies. The side windows are left alone for the same
reason (they look at the corridor's side walls). The memory holds for one line of flight: it
is forgotten when the drone has moved aside or turned, and when the drone has not closed in
for ``forget_s`` while reading further away (it moved, or the memory was wrong: the drone
tries again at the pace the new readings allow, which for a face misread far is not slow;
seed 1 mission 82, docs/NOTES.md). Held longer than the controller's flip (2 s), the flip
comes first: that landed all of one seed's box collisions and made as many on the other,
where the memory was a phantom and the flip slid into a misread box (twenty-eighth
session). While a person is seen in the window, and for ``person_s`` after, nothing is
recorded: a person walking ahead in a corridor does stay ahead, and remembered they would
stop the drone behind them (the ninth session's attempt timed out behind walkers). What was
recorded before is still applied: the detector also fires on a box face that fills the
frame, and wiping the memory then (the tenth session), or setting it aside, lost it just
when it mattered.

With ``--looming`` (experimental, off by default: in `eval missions` it was no safer;
docs/flight.md), a second witness needs no support: how fast the window grows in the
picture (``perception/looming.py``). Forward speed over the growth rate is the distance, on
any textured face, whatever it looks like. Each such distance is a place of its own, and the
nearest is kept like a supported one (and forgotten with them). It comes on one frame in a
few (a turn, a plain patch, too slow a creep give none): acting on it only on the frame it
came, the drone stopped and crept on by turns into a box it had measured at 0.3 m (mission
36, 1-based).

With ``--parallax`` (experimental, off by default), a third: how fast the window sweeps
across the picture while the drone slides sideways (``perception/parallax.py``), made a
distance with the sideways speed and turn between the two frames' times (from the poses of
the ticks around them), kept like a time-to-contact one. It is for the slides of avoidance
across a box's face, where time to contact measures nothing. With ``--side-parallax``
(experimental, off by default) the side windows' sweeps are made distances the same way, at
their middle's bearing, and bring the side readings nearer: the flip to the other side
slides toward what the side window misreads (seed 1 mission 18).
"""
from __future__ import annotations

import math
from collections import deque
from itertools import pairwise
from dataclasses import dataclass, replace

import numpy as np

from ..maps import CorridorMap
from ..perception.looming import looming_distance
from ..perception.parallax import SIDE_BEARING, parallax_distance
from ..types import Pose, WindowDistances
from .relocalise import CentreWindow
from .route import wrap


@dataclass(frozen=True)
class ClosingConfig:
    near_m: float = 1.5  # readings nearer than this are remembered (further ones are coarse)
    looming_m: float = 0.6  # a time-to-contact distance nearer than this is a place of its own
    parallax_m: float = 0.5  # a sideways-parallax distance nearer than this is one too ...
    parallax_of: int = 3  # ... the median of the last few (within ``parallax_s``)
    parallax_s: float = 0.4
    # The side windows' parallax is taken up to this turn rate (the centre's only to 0.25
    # rad/s): the flip turns toward the new side as it slides, at 0.25–0.35 rad/s.
    side_turn_rad_s: float = 0.5
    creep_m_s: tuple[float, float] = (0.1, 0.25)  # ... measured at these forward speeds
    mapped_m: float = 0.4  # a reading within this of the map's walls is left to the map
    aside_m: float = 0.3  # moved this far across the line of flight: forget
    turn_deg: float = 10.0  # turned this far from it: forget
    forget_s: float = 1.0  # not closing in for this long, reading further away: forget
    still_m_s: float = 0.05  # m/s along the axis counted as not closing in
    margin_m: float = 0.15  # how much further a reading must be to count as "further away"
    support: int = 4  # recorded places this close together before their place counts ...
    tol_m: float = 0.15  # ... within this many metres of each other
    keep: int = 90  # places kept per line of flight (6 s at 15 frames/s)
    person_s: float = 0.2  # nothing is recorded this long after a person was seen in the window
    hfov_deg: float = 90.0  # the camera's; the centre window is the middle half of the columns
    forward_m: float = 0.03  # camera ahead of the drone's centre


class ClosingMemory:
    """Call with each control tick's distances and pose; returns the distances to act on.
    ``m``: the map whose walls need no remembering (None: remember whatever is near)."""

    def __init__(self, m: CorridorMap | None = None, height: float = 0.0,
                 config: ClosingConfig = ClosingConfig()):
        self.cfg = config
        self._window = CentreWindow(m, height, config.hfov_deg, config.forward_m) \
            if m is not None else None
        self._recent: deque[float] = deque(maxlen=3)
        self._places: deque[float] = deque(maxlen=config.keep)
        self._person_t = -math.inf
        self._seen_t: float | None = None
        self._last: Pose | None = None
        self.looming = math.inf  # m: the last frame's time to contact × forward speed
        self.parallax = math.inf  # m: the sideways speed over the sweep (median of the last few)
        self._sweeps: deque[tuple[float, float]] = deque(maxlen=config.parallax_of)
        self._side_sweeps = (deque(maxlen=config.parallax_of), deque(maxlen=config.parallax_of))
        self.beside = (math.inf, math.inf)  # m: the side windows' parallax (left, right)
        self._poses: deque[Pose] = deque(maxlen=64)  # the last ticks' poses (motion between frames)
        self._frame_t: float | None = None
        self._restart(None)

    def _restart(self, pose: Pose | None) -> None:
        self._recent.clear()  # read from elsewhere
        self.axis = math.radians(pose.yaw) if pose else 0.0
        self.flown = 0.0  # m along the axis since the line began
        self.aside = 0.0  # m across it
        self._forget()

    def _forget(self) -> None:
        self._places.clear()
        self._trusted = math.inf  # m along the axis from the line's start: the nearest looming
        self.ahead = math.inf  # m along the axis from the line's start: _nearest_supported
        self._further_since: float | None = None

    def _moved(self, pose: Pose) -> None:
        if self._last is None:
            self._restart(pose)
        else:
            dx, dy = pose.x - self._last.x, pose.y - self._last.y
            ux, uy = math.cos(self.axis), math.sin(self.axis)
            self.flown += dx * ux + dy * uy
            self.aside += -dx * uy + dy * ux
            turned = abs(math.degrees(wrap(math.radians(pose.yaw) - self.axis)))
            if abs(self.aside) > self.cfg.aside_m or turned > self.cfg.turn_deg:
                self._restart(pose)
        self._last = pose
        self._poses.append(pose)

    def _pose_at(self, t: float) -> Pose | None:
        """The pose at ``t`` from the ticks' poses, linearly between the two around it."""
        poses = self._poses
        if not poses or t < poses[0].t:
            return None
        for a, b in pairwise(poses):
            if a.t <= t <= b.t:
                w = 0.0 if b.t == a.t else (t - a.t) / (b.t - a.t)
                yaw = a.yaw + w * math.degrees(wrap(math.radians(b.yaw - a.yaw)))
                return replace(a, t=t, x=a.x + w * (b.x - a.x), y=a.y + w * (b.y - a.y), yaw=yaw)
        return poses[-1]

    def _motion(self, d: WindowDistances) -> tuple[float, float, float] | None:
        """The drone's sideways and forward speed (m/s, left positive) and turn rate (rad/s)
        between the last frame and this one, from the ticks' poses; None if unknown."""
        t0, self._frame_t = self._frame_t, d.t
        if t0 is None or d.t <= t0:
            return None
        a, b = self._pose_at(t0), self._pose_at(d.t)
        if a is None or b is None:
            return None
        dt, yaw = d.t - t0, math.radians(0.5 * (a.yaw + b.yaw))
        left = (-(b.x - a.x) * math.sin(yaw) + (b.y - a.y) * math.cos(yaw)) / dt
        forward = ((b.x - a.x) * math.cos(yaw) + (b.y - a.y) * math.sin(yaw)) / dt
        return left, forward, wrap(math.radians(b.yaw - a.yaw)) / dt

    def _sideways(self, d: WindowDistances, motion) -> float:
        """Metres to what sweeps across the centre window as the drone slides, from the drone's
        own motion between this frame and the last (``perception/parallax.py``); inf if none."""
        if d.sweep is None or motion is None:
            return math.inf
        return parallax_distance(d.sweep, motion[0], motion[2])

    def _beside(self, d: WindowDistances, motion) -> tuple[float, float]:
        """The side windows' parallax distances (left, right), as ``_nearby`` keeps them."""
        out = []
        for k, sign in enumerate((1.0, -1.0)):
            sweep, r = d.side_sweeps[k] if d.side_sweeps else None, math.inf
            # Only in a slide: flying straight on, the side windows' walls expand rather
            # than sweep, and what is straight ahead of the motion does not move at all.
            if motion is not None and sweep is not None and not d.people[2 * k] and \
                    abs(motion[0]) >= 0.1:
                r = parallax_distance(sweep, motion[0], motion[2], forward_m_s=motion[1],
                                      bearing_rad=sign * SIDE_BEARING,
                                      max_turn_rad_s=self.cfg.side_turn_rad_s)
            out.append(self._nearby(self._side_sweeps[k], d.t, r))
        return out[0], out[1]

    def _nearby(self, window: deque, t: float, r: float) -> float:
        """``r`` (a parallax distance, inf for none) added to ``window``; the median of those
        within ``parallax_s`` (two or more) if nearer than ``parallax_m``, else inf."""
        cfg = self.cfg
        while window and window[0][0] < t - cfg.parallax_s:
            window.popleft()
        if math.isfinite(r):
            window.append((t, r))
        med = float(np.median([x for _, x in window])) if len(window) >= 2 else math.inf
        return med if med < cfg.parallax_m else math.inf

    def mapped(self, pose: Pose) -> float:
        """Metres to the map's nearest wall in the centre window from ``pose``."""
        if self._window is None:
            return math.inf
        return min(self._window.ranges(pose.x, pose.y, math.radians(pose.yaw),
                                       self.cfg.near_m + self.cfg.mapped_m))

    def _read(self, d: WindowDistances, pose: Pose) -> None:
        cfg = self.cfg
        if d.people[1]:
            self._person_t = d.t
        self._recent.append(d.centre)
        med = float(np.median(self._recent))
        forward = pose.vx * math.cos(self.axis) + pose.vy * math.sin(self.axis)
        closing = forward >= cfg.still_m_s
        # How fast the window grows, with the speed, says how far it is (looming.py), on any
        # face with texture and whatever it looks like: a place of its own, no support needed.
        # A walker coming closer grows faster still, and reads nearer: as it should.
        # Only near, where NSIDORA too sees something near, at the decision zone's creep (where
        # it measures well) and with nobody in the window: across a whole flight the growth
        # of walls, floor and passing walkers also reads near now and then, and trusted
        # everywhere those stops made the missions slower and no safer (seventeenth session).
        loom = looming_distance(d.expansion, forward)
        creeping = cfg.creep_m_s[0] <= forward <= cfg.creep_m_s[1]
        self.looming = loom if loom < cfg.looming_m and med < cfg.near_m and creeping and \
            not d.people[1] else math.inf
        # Sliding sideways, how fast the window sweeps across the picture says how far it is
        # (parallax.py): the same witness for the slides past a box's face. The same limits:
        # near, with nobody in the window; a median of the last few against a stray match.
        motion = self._motion(d)
        side = self._sideways(d, motion)
        self.beside = self._beside(d, motion)
        par = self._nearby(self._sweeps, d.t, math.inf if d.people[1] else side)
        self.parallax = par if med < cfg.near_m else math.inf
        for witness in (self.looming, self.parallax):
            if witness < math.inf:
                self._trusted = min(self._trusted, self.flown + witness)
                self.ahead = min(self.ahead, self._trusted)
        # Only closing in tells a reading wrong; only a thing the map does not show; and not
        # a person, who may be walking away. (Forgetting, below, goes on regardless: a
        # walker waits for a drone that hovers just ahead of them.)
        if med < cfg.near_m and closing and med < self.mapped(pose) - cfg.mapped_m and \
                not self.person_near(d.t):
            self._places.append(self.flown + med)
            self.ahead = min(self._nearest_supported(), self._trusted)
        if not closing and med > self.ahead - self.flown + cfg.margin_m:
            if self._further_since is None:
                self._further_since = d.t
            if d.t - self._further_since >= cfg.forget_s:
                self._forget()
        else:
            self._further_since = None

    def _nearest_supported(self) -> float:
        """The nearest place ``support`` recorded places agree on (their median)."""
        n, places = self.cfg.support, sorted(self._places)
        for i in range(len(places) - n + 1):
            if places[i + n - 1] - places[i] <= self.cfg.tol_m:
                return places[i + n // 2]
        return math.inf

    def person_near(self, t: float) -> bool:
        return t - self._person_t < self.cfg.person_s

    def __call__(self, d: WindowDistances | None, pose: Pose) -> WindowDistances | None:
        self._moved(pose)
        if d is None:
            return None
        if d.t != self._seen_t:  # a new frame's reading (ticks outnumber frames)
            self._seen_t = d.t
            self._read(d, pose)
        return replace(d, left=min(d.left, self.beside[0]), right=min(d.right, self.beside[1]),
                       centre=min(d.centre, self.looming, self.parallax,
                                  max(0.0, self.ahead - self.flown)))
