"""Corridor maps: a schematic of named places joined by straight corridors.

The file format (YAML, loaded with ``yaml.safe_load``) is a contract users write by hand::

    name: lab-50-20
    cruise_height: 1.0            # metres; flight height on this map
    ceiling: 2.6                  # optional, metres (default 2.6)
    places:                       # the first is the default start
      - id: dock
        xy: [0.0, 0.0]            # metres, map frame (x east, y north)
        aliases: ["home"]
    corridors:
      - between: [dock, junction]
        width: 2.0
    rooms:                        # optional free-space rectangles centred on a place
      - around: room235
        size: [4.0, 3.0]
    obstacles:                    # optional; unknown to the planner, placed by the simulator
      - box: {min: [5.0, -0.9], max: [5.6, -0.3]}
        height: 1.4
    people:                       # optional; walked by the simulator along their path, looping
      - path: [[2.0, 0.0], [12.0, 0.0]]
        speed: 1.1

Free space is the union of the corridors and the rooms; everything else is wall. A corridor
is the rectangle ``width`` wide around the segment between its places, extended by half its
width past each end, so that corridors meeting at a place leave no notch at the corner.
Every problem is reported as ``FILE: ENTRY: what is wrong; what to do``.
"""
from __future__ import annotations

import difflib
import functools
import math
import re
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import yaml

from .errors import UsageError


class MapError(UsageError):
    """A map file that cannot be used; the message names the file, the entry and the fix."""


def normalize(name: str) -> str:
    """Case- and punctuation-insensitive key: "Stefan's office" -> "stefansoffice"."""
    return re.sub(r"[^0-9a-z]", "", str(name).lower())


@dataclass(frozen=True)
class Place:
    id: str
    xy: tuple[float, float]
    aliases: tuple[str, ...] = ()


@dataclass(frozen=True)
class Corridor:
    a: str
    b: str
    width: float
    ends: tuple[tuple[float, float], tuple[float, float]]

    # Cached: the follower asks for clearances a few hundred times a control step.
    @functools.cached_property
    def length(self) -> float:
        return math.dist(*self.ends)

    @functools.cached_property
    def axis(self) -> tuple[float, float, float, float]:
        """(x0, y0, ux, uy): the first end and the unit vector toward the other."""
        (x0, y0), (x1, y1) = self.ends
        length = self.length
        ux, uy = ((x1 - x0) / length, (y1 - y0) / length) if length > 0 else (1.0, 0.0)
        return x0, y0, ux, uy

    def clearance(self, x: float, y: float) -> float:
        """Metres from (x, y) to this corridor's nearest wall, negative outside (its floor
        runs half a width past each end, to meet the corridors there)."""
        x0, y0, ux, uy = self.axis
        length = self.length
        along = (x - x0) * ux + (y - y0) * uy
        across = -(x - x0) * uy + (y - y0) * ux
        half = self.width / 2
        return min(half - abs(across), half + along, length + half - along)

    def contains(self, x: float, y: float, margin: float = 0.0) -> bool:
        return self.clearance(x, y) >= margin


@dataclass(frozen=True)
class Room:
    around: str
    center: tuple[float, float]
    size: tuple[float, float]

    def clearance(self, x: float, y: float) -> float:
        return min(self.size[0] / 2 - abs(x - self.center[0]),
                   self.size[1] / 2 - abs(y - self.center[1]))

    def contains(self, x: float, y: float, margin: float = 0.0) -> bool:
        return self.clearance(x, y) >= margin


@dataclass(frozen=True)
class Obstacle:
    min: tuple[float, float]
    max: tuple[float, float]
    height: float


@dataclass(frozen=True)
class Person:
    path: tuple[tuple[float, float], ...]
    speed: float


FIELD_RES_M = 0.04  # m, the grid of ``CorridorMap.wall_distance``


@dataclass
class CorridorMap:
    name: str
    cruise_height: float
    ceiling: float
    places: list[Place]
    corridors: list[Corridor]
    rooms: list[Room] = field(default_factory=list)
    obstacles: list[Obstacle] = field(default_factory=list)
    people: list[Person] = field(default_factory=list)
    source: str = "<map>"

    def __post_init__(self):
        self._by_key = {}
        for p in self.places:
            for key in (p.id, *p.aliases):
                self._by_key[normalize(key)] = p

    @property
    def start(self) -> Place:
        return self.places[0]

    def place(self, name: str) -> Place:
        """The place called ``name`` (id or alias, any case or punctuation)."""
        found = self._by_key.get(normalize(name))
        if found is None:
            raise MapError(f"{self.source}: no place called {name!r}{self._suggest(name)}")
        return found

    def _suggest(self, name: str) -> str:
        names = {normalize(k): k for p in self.places for k in (p.id, *p.aliases)}
        close = difflib.get_close_matches(normalize(name), list(names), n=1, cutoff=0.5)
        if close:
            return f" (did you mean {names[close[0]]!r}?)"
        return f"; places: {', '.join(p.id for p in self.places[:12])}" + (
            ", …" if len(self.places) > 12 else "")

    def is_free(self, x: float, y: float, margin: float = 0.0) -> bool:
        """True where (x, y) is in a corridor or room, at least ``margin`` from its walls."""
        return self.clearance(x, y) >= margin

    def clearance(self, x: float, y: float) -> float:
        """Metres from (x, y) to the nearest wall of the corridor or room it is deepest in
        (where two meet, the walls of the other count as open: a lower bound), negative
        outside them all."""
        return max(f.clearance(x, y) for f in (*self.corridors, *self.rooms))

    def clearances(self, xs, ys) -> np.ndarray:
        """``clearance`` at many points at once (arrays), the same numbers: every point
        against every corridor and room in one pass (the follower checks lines of sight
        point by point on the latency path)."""
        xs, ys = np.asarray(xs, float)[..., None], np.asarray(ys, float)[..., None]
        (x0, y0, ux, uy, half, length), (cx, cy, hx, hy) = self._feature_arrays()
        along = (xs - x0) * ux + (ys - y0) * uy
        across = -(xs - x0) * uy + (ys - y0) * ux
        best = np.minimum(np.minimum(half - np.abs(across), half + along),
                          length + half - along)
        if len(cx):
            rooms = np.minimum(hx - np.abs(xs - cx), hy - np.abs(ys - cy))
            best = np.concatenate([best, rooms], axis=-1)
        return best.max(axis=-1)

    def wall_distance(self, x: float, y: float) -> float:
        """Metres from (x, y) to the nearest wall of the floor as a whole, negative outside:
        where corridors and rooms meet, each is open to the others (``clearance`` counts
        their walls there, a lower bound that puts walls across a junction's floor).
        Bilinear in a distance field on a ``FIELD_RES_M`` grid, built once (within 3.5 cm
        of the geometry's distance); beyond the field, ``clearance``."""
        field, x0, y0 = self.distance_field()
        fx, fy = (x - x0) / FIELD_RES_M, (y - y0) / FIELD_RES_M
        i, j = math.floor(fx), math.floor(fy)
        if not (0 <= i < field.shape[1] - 1 and 0 <= j < field.shape[0] - 1):
            return self.clearance(x, y)
        tx, ty = fx - i, fy - j
        (a, b), (c, d) = field[j:j + 2, i:i + 2].tolist()
        return (a * (1 - tx) + b * tx) * (1 - ty) + (c * (1 - tx) + d * tx) * ty

    def distance_field(self):
        """(field, x0, y0): signed metres to the floor's edge at the centres of a
        ``FIELD_RES_M`` grid from (x0, y0) over the map's bounds and a metre round them."""
        key = (len(self.corridors), len(self.rooms))
        cached = getattr(self, "_field", None)
        if cached is not None and cached[0] == key:
            return cached[1]
        import cv2  # here: the map module loads without OpenCV (map check, the planner)
        bx0, by0, bx1, by1 = self.bounds()
        x0, y0 = bx0 - 1.0, by0 - 1.0
        xs = x0 + FIELD_RES_M * np.arange(int((bx1 + 1.0 - x0) / FIELD_RES_M) + 2)
        ys = y0 + FIELD_RES_M * np.arange(int((by1 + 1.0 - y0) / FIELD_RES_M) + 2)
        floor = np.concatenate([self.clearances(*np.meshgrid(xs, ys[k:k + 32])) >= 0
                                for k in range(0, len(ys), 32)]).astype(np.uint8)
        # Pixel centre to the nearest pixel centre across the edge, less half a pixel: the edge.
        inside = cv2.distanceTransform(floor, cv2.DIST_L2, cv2.DIST_MASK_PRECISE)
        outside = cv2.distanceTransform(1 - floor, cv2.DIST_L2, cv2.DIST_MASK_PRECISE)
        field = (np.where(floor > 0, inside, -outside) - np.where(floor > 0, 0.5, -0.5)) \
            * FIELD_RES_M
        self._field = (key, (field.astype(np.float64), float(x0), float(y0)))
        return self._field[1]

    def _feature_arrays(self):
        key = (len(self.corridors), len(self.rooms))
        cached = getattr(self, "_features", None)
        if cached is None or cached[0] != key:
            rows = [(*c.axis, c.width / 2, c.length) for c in self.corridors]
            rooms = [(r.center[0], r.center[1], r.size[0] / 2, r.size[1] / 2) for r in self.rooms]
            cached = self._features = (key, tuple(np.array(v, float) for v in zip(*rows)),
                                       tuple(np.array(v, float) for v in zip(*rooms))
                                       if rooms else tuple(np.empty(0) for _ in range(4)))
        return cached[1], cached[2]

    def bounds(self) -> tuple[float, float, float, float]:
        xs, ys = [], []
        for c in self.corridors:
            for (x, y) in c.ends:
                xs += [x - c.width, x + c.width]
                ys += [y - c.width, y + c.width]
        for r in self.rooms:
            xs += [r.center[0] - r.size[0] / 2, r.center[0] + r.size[0] / 2]
            ys += [r.center[1] - r.size[1] / 2, r.center[1] + r.size[1] / 2]
        return min(xs), min(ys), max(xs), max(ys)


# ---------------------------------------------------------------------- free-space geometry
def free_rectangles(m: CorridorMap) -> list[np.ndarray]:
    """Every free rectangle as its four corners, counter-clockwise."""
    rects = []
    for c in m.corridors:
        (x0, y0), (x1, y1) = c.ends
        length = math.dist(c.ends[0], c.ends[1])
        u = np.array([(x1 - x0) / length, (y1 - y0) / length]) if length > 0 else np.array([1.0, 0])
        n = np.array([-u[1], u[0]])
        h = c.width / 2
        p0, p1 = np.array([x0, y0]) - u * h, np.array([x1, y1]) + u * h
        rects.append(np.array([p0 - n * h, p1 - n * h, p1 + n * h, p0 + n * h]))
    for r in m.rooms:
        (cx, cy), (sx, sy) = r.center, r.size
        rects.append(np.array([[cx - sx / 2, cy - sy / 2], [cx + sx / 2, cy - sy / 2],
                               [cx + sx / 2, cy + sy / 2], [cx - sx / 2, cy + sy / 2]]))
    return rects


def clip_segment(a: np.ndarray, b: np.ndarray, poly: np.ndarray) -> tuple[float, float] | None:
    """The parameter interval of segment a→b inside convex CCW ``poly`` (Cyrus–Beck)."""
    t0, t1, d = 0.0, 1.0, b - a
    for i in range(len(poly)):
        q, e = poly[i], poly[(i + 1) % len(poly)] - poly[i]
        out = np.array([e[1], -e[0]])  # outward normal of a CCW edge
        num, den = -float(out @ (a - q)), float(out @ d)
        if abs(den) < 1e-12:
            if num < 0:
                return None
            continue
        t = num / den
        if den < 0:
            t0 = max(t0, t)
        else:
            t1 = min(t1, t)
        if t0 > t1:
            return None
    return t0, t1


def free_distance(m: CorridorMap, x: float, y: float, angle: float, reach: float = 5.0,
                  above: float = 0.0, rects: list[np.ndarray] | None = None) -> float:
    """Metres from (x, y) along the horizontal ray at ``angle`` (rad, map frame) to the first
    wall of the free space or map obstacle taller than ``above``; ``reach`` if none is nearer.
    What a range sensor at that pose reads in an empty copy of the building. ``rects``: the
    map's ``free_rectangles``, for callers that cast many rays."""
    a = np.array([x, y], float)
    b = a + reach * np.array([math.cos(angle), math.sin(angle)])
    rects = free_rectangles(m) if rects is None else rects
    spans = sorted(s for r in rects if (s := clip_segment(a, b, r)) is not None)
    end = None
    for t0, t1 in spans:  # the free stretch from the start: overlapping spans chained
        if end is None:
            if t0 <= 1e-9:
                end = t1
        elif t0 <= end + 1e-9:
            end = max(end, t1)
    end = 0.0 if end is None else end
    for ob in m.obstacles:
        if ob.height > above:
            (x0, y0), (x1, y1) = ob.min, ob.max
            box = np.array([[x0, y0], [x1, y0], [x1, y1], [x0, y1]])
            if (s := clip_segment(a, b, box)) is not None:
                end = min(end, s[0])
    return end * reach


# ---------------------------------------------------------------------- loading and validation
class _Checker:
    def __init__(self, source: str):
        self.source = source

    def fail(self, entry: str, problem: str):
        raise MapError(f"{self.source}: {entry}: {problem}")

    def number(self, entry: str, value, *, positive=False, minimum=None) -> float:
        if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
            self.fail(entry, f"expected a number, got {value!r}")
        if positive and value <= 0:
            self.fail(entry, f"must be more than 0 (got {value})")
        if minimum is not None and value < minimum:
            self.fail(entry, f"must be at least {minimum} (got {value})")
        return float(value)

    def point(self, entry: str, value) -> tuple[float, float]:
        if not isinstance(value, (list, tuple)) or len(value) != 2:
            self.fail(entry, f"expected [x, y] in metres, got {value!r}")
        return (self.number(f"{entry}[0]", value[0]), self.number(f"{entry}[1]", value[1]))

    def mapping(self, entry: str, value, required: tuple[str, ...], optional: tuple[str, ...] = ()):
        if not isinstance(value, dict):
            self.fail(entry, f"expected a mapping with {', '.join(required)}, got {value!r}")
        for key in required:
            if key not in value:
                self.fail(entry, f"missing '{key}'")
        unknown = set(value) - set(required) - set(optional)
        if unknown:
            self.fail(entry, f"unknown key {sorted(map(str, unknown))[0]!r}; "
                             f"allowed: {', '.join(required + optional)}")
        return value

    def listing(self, entry: str, value, *, allow_empty=True) -> list:
        if value is None and allow_empty:
            return []
        if not isinstance(value, list) or (not allow_empty and not value):
            self.fail(entry, "expected a non-empty list" if not allow_empty else
                      f"expected a list, got {value!r}")
        return value


def parse_map(data, source: str = "<map>") -> CorridorMap:
    """Validate a decoded YAML document and build the map."""
    ck = _Checker(source)
    doc = ck.mapping("top level", data, ("name", "cruise_height", "places", "corridors"),
                     ("ceiling", "rooms", "obstacles", "people", "description"))
    name = doc["name"]
    if not isinstance(name, str) or not name.strip():
        ck.fail("name", "expected a non-empty text")
    ceiling = ck.number("ceiling", doc.get("ceiling", 2.6), positive=True)
    cruise = ck.number("cruise_height", doc["cruise_height"], positive=True)
    if not 0.3 <= cruise <= ceiling - 0.3:
        ck.fail("cruise_height", f"{cruise} m must be between 0.3 m and 0.3 m below the "
                                 f"ceiling ({ceiling} m)")
    places: list[Place] = []
    seen: dict[str, str] = {}
    for i, raw in enumerate(ck.listing("places", doc["places"], allow_empty=False)):
        entry = f"places[{i}]"
        raw = ck.mapping(entry, raw, ("id", "xy"), ("aliases",))
        pid = raw["id"]
        if not isinstance(pid, (str, int)) or not normalize(pid):
            ck.fail(f"{entry}.id", f"expected a name with letters or digits, got {pid!r}")
        aliases = raw.get("aliases") or []
        if not isinstance(aliases, list) or not all(isinstance(a, (str, int)) for a in aliases):
            ck.fail(f"{entry}.aliases", "expected a list of names")
        for key in (str(pid), *map(str, aliases)):
            k = normalize(key)
            if not k:
                ck.fail(entry, f"the name {key!r} has no letters or digits")
            if k in seen and seen[k] != str(pid):
                ck.fail(entry, f"the name {key!r} is already used by place {seen[k]!r}; "
                               f"names must be unique (ignoring case and punctuation)")
            if k in seen and key == str(pid):
                ck.fail(entry, f"duplicate place id {key!r}")
            seen[k] = str(pid)
        places.append(Place(str(pid), ck.point(f"{entry}.xy", raw["xy"]),
                            tuple(map(str, aliases))))
    by_id = {p.id: p for p in places}

    def known(entry: str, ref) -> Place:
        if str(ref) not in by_id:
            close = difflib.get_close_matches(str(ref), list(by_id), n=1)
            hint = f" (did you mean {close[0]!r}?)" if close else "; add it under places"
            ck.fail(entry, f"unknown place {ref!r}{hint}")
        return by_id[str(ref)]

    corridors = []
    for i, raw in enumerate(ck.listing("corridors", doc["corridors"], allow_empty=False)):
        entry = f"corridors[{i}]"
        raw = ck.mapping(entry, raw, ("between", "width"))
        pair = raw["between"]
        if not isinstance(pair, list) or len(pair) != 2:
            ck.fail(f"{entry}.between", f"expected [place, place], got {pair!r}")
        a, b = known(f"{entry}.between", pair[0]), known(f"{entry}.between", pair[1])
        if a.id == b.id:
            ck.fail(f"{entry}.between", f"a corridor needs two different places, got {a.id!r} twice")
        width = ck.number(f"{entry}.width", raw["width"], positive=True)
        if width < 0.6:
            ck.fail(f"{entry}.width", f"{width} m is too narrow for a Crazyflie to fly (0.6 m at least)")
        if math.dist(a.xy, b.xy) == 0:
            ck.fail(entry, f"places {a.id!r} and {b.id!r} are at the same point")
        corridors.append(Corridor(a.id, b.id, width, (a.xy, b.xy)))
    rooms = []
    for i, raw in enumerate(ck.listing("rooms", doc.get("rooms"))):
        entry = f"rooms[{i}]"
        raw = ck.mapping(entry, raw, ("around", "size"))
        p = known(f"{entry}.around", raw["around"])
        size = ck.point(f"{entry}.size", raw["size"])
        if min(size) <= 0:
            ck.fail(f"{entry}.size", f"both extents must be more than 0, got {list(size)}")
        rooms.append(Room(p.id, p.xy, size))
    obstacles = []
    for i, raw in enumerate(ck.listing("obstacles", doc.get("obstacles"))):
        entry = f"obstacles[{i}]"
        raw = ck.mapping(entry, raw, ("box", "height"))
        box = ck.mapping(f"{entry}.box", raw["box"], ("min", "max"))
        lo, hi = ck.point(f"{entry}.box.min", box["min"]), ck.point(f"{entry}.box.max", box["max"])
        if not (lo[0] < hi[0] and lo[1] < hi[1]):
            ck.fail(f"{entry}.box", f"min {list(lo)} must be below max {list(hi)} on both axes")
        obstacles.append(Obstacle(lo, hi, ck.number(f"{entry}.height", raw["height"], positive=True)))
    people = []
    for i, raw in enumerate(ck.listing("people", doc.get("people"))):
        entry = f"people[{i}]"
        raw = ck.mapping(entry, raw, ("path", "speed"))
        path = ck.listing(f"{entry}.path", raw["path"], allow_empty=False)
        if len(path) < 2:
            ck.fail(f"{entry}.path", "a walk needs at least two points")
        pts = tuple(ck.point(f"{entry}.path[{j}]", q) for j, q in enumerate(path))
        speed = ck.number(f"{entry}.speed", raw["speed"], positive=True)
        if speed > 3.0:
            ck.fail(f"{entry}.speed", f"{speed} m/s is faster than people walk indoors (3 m/s at most)")
        people.append(Person(pts, speed))

    m = CorridorMap(name.strip(), cruise, ceiling, places, corridors, rooms, obstacles, people,
                    source)
    for i, p in enumerate(places):
        if not m.is_free(*p.xy):
            ck.fail(f"places[{i}]", f"{p.id!r} at {list(p.xy)} is outside every corridor and "
                                    f"room; connect it with a corridor or put a room around it")
    for i, person in enumerate(people):
        for j, q in enumerate(person.path):
            if not m.is_free(*q):
                ck.fail(f"people[{i}].path[{j}]", f"{list(q)} is inside a wall")
        for j, (q0, q1) in enumerate(zip(person.path, person.path[1:])):
            steps = max(2, int(math.dist(q0, q1) / 0.1))
            for k in range(steps + 1):
                u = k / steps
                x, y = q0[0] + u * (q1[0] - q0[0]), q0[1] + u * (q1[1] - q0[1])
                if not m.is_free(x, y):
                    ck.fail(f"people[{i}].path", f"the walk from {list(q0)} to {list(q1)} goes "
                                                 f"through a wall near ({x:.1f}, {y:.1f}); add "
                                                 f"a point at the corner")
    return m


SHIPPED_MAPS = Path(__file__).resolve().parent.parent / "maps"


def load_map(path: str | Path) -> CorridorMap:
    """Load and validate a map file; raises MapError with a one-line message. A relative path
    that does not exist is also looked for among the shipped maps (``maps/``), with or without
    its ``.yaml``: ``load_map("office")`` is the shipped office floor."""
    path = Path(path)
    if not path.exists() and not path.is_absolute():
        for shipped in (SHIPPED_MAPS / path.name, SHIPPED_MAPS / f"{path.name}.yaml"):
            if shipped.exists():
                path = shipped
                break
    try:
        text = path.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise MapError(f"{path}: no such map file; the shipped maps are in maps/") from None
    except (OSError, UnicodeDecodeError) as e:
        raise MapError(f"{path}: cannot read the map file ({e.__class__.__name__}: {e})") from None
    try:
        data = yaml.safe_load(text)
    except yaml.YAMLError as e:
        mark = getattr(e, "problem_mark", None)
        where = f"line {mark.line + 1}" if mark else "YAML"
        problem = getattr(e, "problem", None) or str(e).splitlines()[0]
        raise MapError(f"{path}: {where}: not valid YAML ({problem})") from None
    return parse_map(data, str(path))
