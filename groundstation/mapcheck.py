"""What a map file can get wrong that the loader accepts: `groundstation map check`.

``load_map`` refuses a file that cannot be a map (a place in a wall, a corridor to nowhere).
A map of one's own building can still be wrong in ways that only show in the air: a place no
corridor leads to, two corridors that cross with no place where they meet (the planner cannot
turn there), a place halfway along a corridor that is not one of its ends, a box that leaves
no way past. ``check`` finds them; each finding names the entry, what is wrong and what to do,
as the loader's errors do.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import networkx as nx

from .control.flight import FlightConfig
from .maps import Corridor, CorridorMap
from .planner import graph

PASS_M = 0.6  # the least free width a Crazyflie (0.1 m across, and its wobble) flies through
ON_AXIS_M = 0.05  # a place this close to a corridor's axis, between its ends, is on it


@dataclass(frozen=True)
class Finding:
    """``problem``: a flight through it fails or collides; otherwise a note worth reading."""
    problem: bool
    text: str
    at: tuple[float, float] | None = None  # where on the map, for the picture


def check(m: CorridorMap, wall_margin: float = FlightConfig.wall_margin) -> list[Finding]:
    """Every finding, problems first."""
    found = [*_unreachable(m), *_crossings(m), *_places_on_corridors(m),
             *_boxes(m), *_narrow(m, wall_margin)]
    return sorted(found, key=lambda f: not f.problem)


def _unreachable(m: CorridorMap):
    parts = sorted(nx.connected_components(graph(m)), key=lambda c: m.start.id not in c)
    for part in parts[1:]:
        ids = sorted(part)
        names = ", ".join(ids[:6]) + (", …" if len(ids) > 6 else "")
        p = next(q for q in m.places if q.id in part)
        yield Finding(True, f"places {names}: no corridor joins them to {m.start.id!r} (the "
                            f"start); add a corridor between the two parts", p.xy)


def _cross(c: Corridor, d: Corridor) -> tuple[float, float] | None:
    """Where the axes of ``c`` and ``d`` cross strictly inside both, if they do."""
    (ax, ay), (bx, by) = c.ends
    (cx, cy), (dx, dy) = d.ends
    den = (bx - ax) * (dy - cy) - (by - ay) * (dx - cx)
    if abs(den) < 1e-12:
        return None
    t = ((cx - ax) * (dy - cy) - (cy - ay) * (dx - cx)) / den
    u = ((cx - ax) * (by - ay) - (cy - ay) * (bx - ax)) / den
    eps = 1e-6
    if eps < t < 1 - eps and eps < u < 1 - eps:
        return ax + t * (bx - ax), ay + t * (by - ay)
    return None


def _crossings(m: CorridorMap):
    cs = m.corridors
    for i, c in enumerate(cs):
        for j in range(i + 1, len(cs)):
            d = cs[j]
            if {c.a, c.b} & {d.a, d.b}:
                continue
            at = _cross(c, d)
            if at and not any(math.dist(at, p.xy) < ON_AXIS_M for p in m.places):
                yield Finding(True, f"corridors[{i}] ({c.a}–{c.b}) and corridors[{j}] "
                                    f"({d.a}–{d.b}) cross at ({at[0]:.1f}, {at[1]:.1f}) with no "
                                    f"place there, so no route turns there; add a place at the "
                                    f"crossing and split both corridors at it", at)


def _places_on_corridors(m: CorridorMap):
    for i, c in enumerate(m.corridors):
        x0, y0, ux, uy = c.axis
        for p in m.places:
            if p.id in (c.a, c.b):
                continue
            along = (p.xy[0] - x0) * ux + (p.xy[1] - y0) * uy
            across = -(p.xy[0] - x0) * uy + (p.xy[1] - y0) * ux
            if 0 < along < c.length and abs(across) < ON_AXIS_M:
                yield Finding(True, f"corridors[{i}] ({c.a}–{c.b}) runs through place {p.id!r} "
                                    f"without stopping there, so routes to {p.id!r} cannot use "
                                    f"it; split it into {c.a}–{p.id} and {p.id}–{c.b}", p.xy)


def _gap_beside(c: Corridor, box) -> float | None:
    """The wider of the free widths either side of ``box`` across corridor ``c``, when the
    box's centre is in the corridor between its ends; else None."""
    x0, y0, ux, uy = c.axis
    cx, cy = (box.min[0] + box.max[0]) / 2, (box.min[1] + box.max[1]) / 2
    if not (0 <= (cx - x0) * ux + (cy - y0) * uy <= c.length and c.contains(cx, cy)):
        return None
    offsets = [-(x - x0) * uy + (y - y0) * ux
               for x in (box.min[0], box.max[0]) for y in (box.min[1], box.max[1])]
    half = c.width / 2
    return max(0.0, half - max(offsets), min(offsets) + half)


def _boxes(m: CorridorMap):
    for k, box in enumerate(m.obstacles):
        at = ((box.min[0] + box.max[0]) / 2, (box.min[1] + box.max[1]) / 2)
        for p in m.places:
            if (box.min[0] - 0.3 <= p.xy[0] <= box.max[0] + 0.3
                    and box.min[1] - 0.3 <= p.xy[1] <= box.max[1] + 0.3):
                yield Finding(True, f"obstacles[{k}]: within 0.3 m of place {p.id!r}, where the "
                                    f"drone takes off or lands; move the box or the place", at)
        # Corridors overlap at their ends: the way past is the widest any of them leaves.
        gaps = [(gap, i) for i, c in enumerate(m.corridors)
                if (gap := _gap_beside(c, box)) is not None]
        if gaps and max(gaps)[0] < PASS_M:
            gap, i = max(gaps)
            c = m.corridors[i]
            yield Finding(True, f"obstacles[{k}]: leaves {gap:.2f} m free beside it in "
                                f"corridors[{i}] ({c.a}–{c.b}), less than the {PASS_M} m a "
                                f"Crazyflie needs to pass; move it to a wall or shrink it", at)
        if box.height < m.cruise_height:
            yield Finding(False, f"obstacles[{k}]: {box.height:g} m high, below the cruise "
                                 f"height ({m.cruise_height:g} m): the camera's obstacle windows "
                                 f"look over it and the drone flies over it", at)


def _narrow(m: CorridorMap, wall_margin: float):
    for i, c in enumerate(m.corridors):
        if c.width < 2 * wall_margin:
            mid = ((c.ends[0][0] + c.ends[1][0]) / 2, (c.ends[0][1] + c.ends[1][1]) / 2)
            yield Finding(False, f"corridors[{i}] ({c.a}–{c.b}): {c.width:g} m wide, under "
                                 f"{2 * wall_margin:g} m (twice the flight's wall margin): the "
                                 f"drone keeps to the middle and cannot steer round anything "
                                 f"there", mid)


def summary(m: CorridorMap) -> str:
    """One line: what the map holds."""
    length = sum(c.length for c in m.corridors)
    narrowest = min(m.corridors, key=lambda c: c.width)
    return (f"{m.name}: {len(m.places)} places, {len(m.corridors)} corridors ({length:.0f} m, "
            f"narrowest {narrowest.width:g} m: {narrowest.a}–{narrowest.b}), {len(m.rooms)} "
            f"rooms, {len(m.obstacles)} boxes, {len(m.people)} walkers, cruise "
            f"{m.cruise_height:g} m under a {m.ceiling:g} m ceiling; start {m.start.id!r}")

