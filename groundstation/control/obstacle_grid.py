"""What the windows have read, kept on the map: an occupancy grid of the camera's readings.

Three distances a frame say neither how wide the thing ahead is nor where it went once out
of view, and one frame cannot tell a face that fills the picture at 0.3 m from one at 0.8 m
(docs/results-depth.md, round 16). The frames before it could: they saw the face from
further off, where NSIDORA reads well. So the readings are kept as a log-odds occupancy grid
in the map frame (Moravec and Elfes's sonar grid; the windows are three wide beams), at the
corrected pose they were read from:

- The windows overlap (left: the picture's left half, centre: the middle half, right: the
  right half), so the picture splits into four sectors, each inside one or two windows.
  Nothing in a sector is nearer than the largest of its windows' readings (``bounds``):
  along each of its rays the cells short of that are free. What was read is marked on the
  fewest sectors that explain all three readings (``marked``): a 45° beam otherwise paints
  a small box across all of it.
- Evidence counts only from ``blind_m`` out, and free evidence only ``behind_m`` short of
  the reading: a far reading of a face that fills the picture does not clear the face
  remembered from further off, nor does a misread that creeps along behind it. A miss takes
  away less than a hit adds, a cell counts from three hits, and frames from one place are
  one look: NSIDORA's stray near readings, and its steady misreads while hovering, are not
  acted on. A hit is a band ``band_m`` deep (NSIDORA's classes are that far apart there).
- What the map explains (a sector's reading near the map's walls along its rays, a cell near
  them) is not marked: the corridor's walls are in every side window. What a person flag is
  on fades in ``person_tau_s``: they walk on.

The controller acts on it twice: each window's distance is handed on as the nearer of the
reading and the grid along that window's rays, and :meth:`ObstacleGrid.keep_out` cuts the
velocity's part toward what the grid holds beside the drone, out of the picture, where a
slide meets it. Opt-in (``FlightConfig.grid``, ``--grid``): it lands the creeps into
misread faces and holds the drone for walls NSIDORA misreads near, which look the same in
the readings (docs/flight.md).
"""
from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np

from ..maps import FIELD_RES_M, CorridorMap
from ..types import Pose, WindowDistances
from .map_obstacles import camera_xy, cap_closing
from .route import wrap


@dataclass(frozen=True)
class GridConfig:
    cell_m: float = 0.05
    near_m: float = 1.5  # a reading nearer than this marks what it hit (further ones are coarse)
    blind_m: float = 0.6  # no evidence either way nearer than this to the camera
    moved_m: float = 0.05  # a frame is taken in once the drone has moved this far ...
    turned_deg: float = 5.0  # ... or turned this far since the last one taken in
    reach_m: float = 3.0  # free evidence out to at most this
    hit: float = 0.6  # log-odds added where a reading puts something (± band_m) ...
    miss: float = 0.1  # ... and taken away along a ray that reads ``behind_m`` beyond it
    band_m: float = 0.08
    fewest: bool = True  # mark only the sectors that explain the readings (``marked``)
    # A misread that creeps along as the drone closes in (NSIDORA reads a face 0.8 m off at
    # 1.1 m and still at 0.7 m) passes just behind what it marked a moment before.
    behind_m: float = 0.5
    occupied: float = 1.5  # log-odds from which a cell is acted on (three hits)
    cap: float = 3.0  # log-odds kept within ±cap
    tau_s: float = 30.0  # s: log-odds fade toward 0 with this time constant
    mapped_m: float = 0.25  # a cell this near the map's walls is left to the map ...
    explained_m: float = 0.4  # ... and a sector's reading this near the walls along its rays
    body_m: float = 0.05  # cells this near the drone's centre are free: it is there
    rays: int = 8  # per sector
    # What a window a person is flagged in marks fades this fast (unless marked unflagged
    # too): they walk on. Not left unmarked: the detector also fires on box faces that fill
    # the frame (seed 0 mission 36: flagged through the whole approach).
    person_tau_s: float = 3.0
    in_view: bool = True  # the windows' distances handed on with the grid in them
    keep_m: float = 0.8  # out of the picture, what is nearer than this ...
    keep_gain: float = 1.0  # ... is closed on at most gain × (distance − stop_m) m/s
    stop_m: float = 0.25
    keep_deg: float = 35.0  # "out of the picture": this far off the camera's axis
    # Held ``stall_s`` without getting ``stall_m`` on along the route, the grid forgets what
    # it holds and stands aside until the drone is ``resume_m`` further on (``progress``).
    stall_s: float = 15.0
    stall_m: float = 0.5
    resume_m: float = 1.0
    hfov_deg: float = 90.0
    forward_m: float = 0.03  # camera ahead of the drone's centre


def sectors(hfov_deg: float, rays: int) -> tuple[np.ndarray, ...]:
    """Rays (rad left of the camera's axis) through the picture's four sectors, left to
    right: the left window only, left and centre, centre and right, the right window only."""
    edge = math.radians(hfov_deg / 2)
    mid = math.atan(0.5 * math.tan(edge))  # the centre window: the middle half of the columns
    bounds = (edge, mid, 0.0, -mid, -edge)
    return tuple(a + (b - a) * (np.arange(rays) + 0.5) / rays for a, b in zip(bounds, bounds[1:]))


# Which windows (left, centre, right) each sector lies in.
SECTOR_WINDOWS = ((0,), (0, 1), (1, 2), (2,))
WINDOW_SECTORS = ((0, 1), (1, 2), (2, 3))


def bounds(readings: tuple[float, float, float]) -> list[float]:
    """Each sector's nearest possible distance: the largest of its windows' readings. The
    centre read nearer than both sides (NSIDORA's windows disagree) is believed, the safe
    way, in its half on the nearer side's."""
    left, centre, right = readings
    out = [left, max(left, centre), max(centre, right), right]
    if centre < min(left, right):
        out[1 if left <= right else 2] = centre
    return out


def marked(readings: tuple[float, float, float], tol: float = 0.1) -> list[bool]:
    """Which sectors hold what the windows read, on the fewest that explain every reading (a
    window's wide beam otherwise paints a small box across all of it): the centre's thing is
    in the half whose side window agrees with it (both halves if both or neither agree);
    a side window's is in its own outer sector only where the centre reads further."""
    left, centre, right = readings
    on_left, on_right = abs(centre - left) <= tol, abs(centre - right) <= tol
    if on_left == on_right:
        half_l = half_r = centre <= min(left, right) + tol
        if centre < min(left, right) - tol:  # (as ``bounds``: the nearer side's half)
            half_l, half_r = left <= right, left > right
    else:
        half_l, half_r = on_left, on_right
    return [left < centre - tol, half_l, half_r, right < centre - tol]


class ObstacleGrid:
    """``see(d, pose)`` takes a frame's readings (raw, as the camera gave them) into the grid;
    ``grid(d, pose)`` gives the distances to act on; ``keep_out`` the velocity."""

    def __init__(self, m: CorridorMap, config: GridConfig = GridConfig()):
        self.cfg = c = config  # (the map's own boxes are put in by map_obstacles.py)
        x0, y0, x1, y1 = m.bounds()
        self.x0, self.y0 = x0 - 1.0, y0 - 1.0
        self.nx = int((x1 + 1.0 - self.x0) / c.cell_m) + 1
        self.ny = int((y1 + 1.0 - self.y0) / c.cell_m) + 1
        self.logodds = np.zeros((self.ny, self.nx), np.float32)
        self.stamp = np.zeros((self.ny, self.nx), np.float64)  # s, last change of each cell
        self.tau = np.full((self.ny, self.nx), c.tau_s, np.float32)  # s, each cell's fade
        self.sector_rays = sectors(c.hfov_deg, c.rays)
        self.window_rays = tuple(np.concatenate([self.sector_rays[s] for s in ws])
                                 for ws in WINDOW_SECTORS)
        # Cell centres near the map's walls (or outside its floor): left to the map. From
        # the map's own distance field (built once a map; the floor as a whole).
        field, fx0, fy0 = m.distance_field()
        i = np.round((self.x0 + c.cell_m * (np.arange(self.nx) + 0.5) - fx0) / FIELD_RES_M)
        j = np.round((self.y0 + c.cell_m * (np.arange(self.ny) + 0.5) - fy0) / FIELD_RES_M)
        i = np.clip(i.astype(int), 0, field.shape[1] - 1)
        j = np.clip(j.astype(int), 0, field.shape[0] - 1)
        wall_m = field[j[:, None], i[None, :]]
        self.mapped, self.wall = wall_m < c.mapped_m, wall_m < 0.0
        k = int(math.ceil(c.body_m / c.cell_m))  # the drone's own cells, as offsets
        offs = np.arange(-k, k + 1) * c.cell_m
        self._body = np.array([(dx, dy) for dx in offs for dy in offs
                               if math.hypot(dx, dy) <= c.body_m])
        self._seen_t: float | None = None
        self._best: tuple[float, float] | None = None  # m to go, s: the last time it got on
        self.aside_at: float | None = None  # m to go where the grid stood aside (None: acting)
        self.stood_aside = 0  # times it has
        self._taken: tuple[float, float, float] | None = None  # x, y, yaw of the last frame taken in
        self._now = 0.0

    # ------------------------------------------------------------------ cells
    def _cells(self, xy: np.ndarray) -> np.ndarray:
        """Flat indices of the cells under the points ``xy`` (n × 2), -1 off the grid."""
        i = np.floor((xy[:, 0] - self.x0) / self.cfg.cell_m).astype(np.int64)
        j = np.floor((xy[:, 1] - self.y0) / self.cfg.cell_m).astype(np.int64)
        inside = (i >= 0) & (i < self.nx) & (j >= 0) & (j < self.ny)
        return np.where(inside, j * self.nx + i, -1)

    def _value(self, flat: np.ndarray, now: float) -> np.ndarray:
        """The log-odds of cells ``flat`` at ``now``, faded since their last change."""
        lo, st, tau = (a.ravel()[flat] for a in (self.logodds, self.stamp, self.tau))
        return lo * np.exp(-np.maximum(now - st, 0.0) / tau)

    def _add(self, flat: np.ndarray, delta: float, now: float, tau: float | None = None) -> None:
        """``delta`` added to cells ``flat``; a hit (``tau``: its fade) keeps the slower of
        its own fade and the one the cell holds."""
        flat = np.unique(flat[flat >= 0])
        if not len(flat):
            return
        before = self._value(flat, now)
        self.logodds.ravel()[flat] = np.clip(before + delta, -self.cfg.cap, self.cfg.cap)
        self.stamp.ravel()[flat] = now
        if tau is not None:
            self.tau.ravel()[flat] = np.where(before > 0, np.maximum(self.tau.ravel()[flat], tau),
                                              tau)

    def occupied(self, xy: np.ndarray, now: float | None = None) -> np.ndarray:
        """Whether the cells under the points ``xy`` (n × 2) are held occupied."""
        flat = self._cells(np.asarray(xy, float).reshape(-1, 2))
        out = np.zeros(len(flat), bool)
        ok = flat >= 0
        out[ok] = self._value(flat[ok], self._now if now is None else now) > self.cfg.occupied
        return out

    # ------------------------------------------------------------------ stalls
    def progress(self, left_m: float, now: float) -> None:
        """Where the drone is along its route (``left_m`` to go at ``now``). A wall misread
        near looks in the readings like a face misread far, and the grid holds both: the
        drone swaps sides in front of a gap until its time runs out. Stuck for ``stall_s``,
        the grid forgets all it holds and stands aside until the drone has got ``resume_m``
        on: the readings alone then fly it, as without the grid. A creep into a face is
        progress, so it is held for."""
        c = self.cfg
        if self.aside_at is not None:
            if left_m < self.aside_at - c.resume_m:
                self.aside_at, self._best = None, (left_m, now)
            return
        if self._best is None or left_m < self._best[0] - c.stall_m:
            self._best = (left_m, now)
        elif c.stall_s > 0 and now - self._best[1] > c.stall_s:
            self.aside_at, self._taken = left_m, None
            self.stood_aside += 1
            self.logodds[:] = 0.0

    @property
    def acting(self) -> bool:
        return self.aside_at is None

    # ------------------------------------------------------------------ reading
    def see(self, d: WindowDistances | None, pose: Pose) -> None:
        """Take a frame's readings, read from the (map-frame) ``pose``, into the grid."""
        if d is None or d.t == self._seen_t or not self.acting:  # (ticks outnumber frames)
            return
        self._seen_t = self._now = now = d.t
        c = self.cfg
        # Successive frames from one place misread alike: they are one look, not many.
        if self._taken is not None:
            x, y, yaw = self._taken
            if math.hypot(pose.x - x, pose.y - y) < c.moved_m and \
                    abs(math.degrees(wrap(math.radians(pose.yaw - yaw)))) < c.turned_deg:
                return
        self._taken = (pose.x, pose.y, pose.yaw)
        o, yaw = camera_xy(pose, c.forward_m), math.radians(pose.yaw)
        free, hits = [], {c.tau_s: [], c.person_tau_s: []}
        readings = d.as_tuple()
        sectors = zip(self.sector_rays, SECTOR_WINDOWS, bounds(readings),
                      marked(readings) if c.fewest else [True] * 4)
        for rays, windows, bound, mark in sectors:
            if math.isnan(bound):
                continue
            u = np.stack([np.cos(yaw + rays), np.sin(yaw + rays)], axis=1)  # rays × 2
            steps = np.arange(c.blind_m, min(bound - c.behind_m, c.reach_m), c.cell_m * 0.7)
            if len(steps):
                free.append((o + steps[:, None, None] * u[None]).reshape(-1, 2))
            if mark and c.blind_m <= bound < c.near_m and \
                    self._walls(o, u, bound + c.explained_m) > bound + c.explained_m:
                # NSIDORA's classes are 0.07–0.12 m apart here and its readings jump by one
                # from frame to frame: a hit is a band that thick, or no cell is hit twice.
                band = bound + np.arange(-c.band_m, c.band_m + 1e-9, c.cell_m * 0.7)
                fade = c.person_tau_s if any(d.people[w] for w in windows) else c.tau_s
                hits[fade].append((o + band[:, None, None] * u[None]).reshape(-1, 2))
        if free:
            self._add(self._cells(np.concatenate(free)), -c.miss, now)
        for fade, marks in hits.items():
            if marks:
                flat = self._cells(np.concatenate(marks))
                flat = flat[flat >= 0]
                self._add(flat[~self.mapped.ravel()[flat]], c.hit, now, fade)
        self._clear_body(pose, now)

    def _walls(self, o: np.ndarray, u: np.ndarray, reach: float) -> float:
        """Metres from ``o`` to the map's nearest wall along the rays ``u`` (rays × 2),
        within ``reach`` (inf beyond)."""
        steps = np.arange(0.0, reach, 0.5 * self.cfg.cell_m)
        flat = self._cells((o + steps[:, None, None] * u[None]).reshape(-1, 2))
        wall = np.where(flat >= 0, self.wall.ravel()[np.maximum(flat, 0)], True)
        wall = wall.reshape(len(steps), len(u)).any(axis=1)
        return float(steps[np.argmax(wall)]) if wall.any() else math.inf

    def _clear_body(self, pose: Pose, now: float) -> None:
        flat = self._cells(self._body + (pose.x, pose.y))
        flat = flat[flat >= 0]
        held = flat[self._value(flat, now) > 0]
        self.logodds.ravel()[held] = 0.0
        self.stamp.ravel()[held] = now

    # ------------------------------------------------------------------ acting
    def ranges(self, pose: Pose, reach: float = 2.5) -> tuple[float, float, float]:
        """Metres to the nearest occupied cell along each window's rays from ``pose``."""
        c = self.cfg
        o, yaw = camera_xy(pose, c.forward_m), math.radians(pose.yaw)
        steps = np.arange(0.5 * c.cell_m, reach, 0.5 * c.cell_m)
        out = []
        for rays in self.window_rays:
            u = np.stack([np.cos(yaw + rays), np.sin(yaw + rays)], axis=1)
            pts = o + steps[:, None, None] * u[None]  # steps × rays × 2
            held = self.occupied(pts.reshape(-1, 2)).reshape(len(steps), len(rays)).any(axis=1)
            out.append(float(steps[np.argmax(held)]) if held.any() else math.inf)
        return out[0], out[1], out[2]

    def __call__(self, d: WindowDistances | None, pose: Pose) -> WindowDistances | None:
        """``d`` with what the grid holds in its windows (after :meth:`see`; as it is
        without ``in_view``)."""
        if d is None or not self.cfg.in_view or not self.acting:
            return d
        left, centre, right = self.ranges(pose)
        return replace(d, left=min(d.left, left), centre=min(d.centre, centre),
                       right=min(d.right, right))

    def keep_out(self, wx: float, wy: float, pose: Pose) -> tuple[float, float]:
        """The map-frame velocity (``wx``, ``wy``) with its speed toward what the grid holds
        within ``keep_m``, away from the camera's axis by more than ``keep_deg``, capped at
        ``keep_gain`` × (distance − ``stop_m``): nearest per 15° of bearing."""
        c = self.cfg
        if not self.acting:
            return wx, wy
        k = int(math.ceil(c.keep_m / c.cell_m))
        i0 = int((pose.x - self.x0) / c.cell_m)
        j0 = int((pose.y - self.y0) / c.cell_m)
        ii, jj = np.meshgrid(np.arange(max(i0 - k, 0), min(i0 + k + 1, self.nx)),
                             np.arange(max(j0 - k, 0), min(j0 + k + 1, self.ny)))
        flat = (jj * self.nx + ii).ravel()
        if not len(flat):
            return wx, wy
        held = self._value(flat, self._now) > c.occupied
        if not held.any():
            return wx, wy
        flat = flat[held]
        dx = self.x0 + c.cell_m * (flat % self.nx + 0.5) - pose.x
        dy = self.y0 + c.cell_m * (flat // self.nx + 0.5) - pose.y
        dist = np.hypot(dx, dy)
        bearing = np.degrees(np.angle(np.exp(1j * (np.arctan2(dy, dx) - math.radians(pose.yaw)))))
        near = (dist < c.keep_m) & (dist > 1e-6) & (np.abs(bearing) > c.keep_deg)
        if not near.any():
            return wx, wy
        dx, dy, dist, bearing = dx[near], dy[near], dist[near], bearing[near]
        bins = np.floor((bearing + 180.0) / 15.0).astype(int)
        for b in np.unique(bins):
            n = np.flatnonzero(bins == b)
            n = n[np.argmin(dist[n])]
            wx, wy = cap_closing(wx, wy, dx[n] / dist[n], dy[n] / dist[n],
                                 max(0.0, c.keep_gain * (dist[n] - c.stop_m)))
        return wx, wy
