"""Routes over a corridor map: shortest paths on the graph of places, corridors weighted by
their Euclidean length (networkx), as the indoor assistant of the thesis plans "fly to room
235".

The search is Dijkstra's, guided: networkx's A* with the straight-line distance to the goal
as heuristic. Corridors are straight, so a corridor is never shorter than the straight line
between its ends: the heuristic is consistent and A* is Dijkstra on reduced costs — the same
shortest routes (tested against ``nx.dijkstra_path``), found after settling fewer places (on
10,000 places about 4× faster; ``groundstation bench planner``)."""
from __future__ import annotations

import math
from dataclasses import dataclass

import networkx as nx

from .errors import UsageError
from .maps import CorridorMap, Place


class NoRouteError(UsageError):
    pass


@dataclass(frozen=True)
class Leg:
    start: Place
    end: Place
    length: float
    width: float


@dataclass(frozen=True)
class Route:
    legs: tuple[Leg, ...]

    @property
    def length(self) -> float:
        return sum(leg.length for leg in self.legs)

    @property
    def places(self) -> list[Place]:
        return [self.legs[0].start] + [leg.end for leg in self.legs] if self.legs else []


def graph(m: CorridorMap) -> nx.Graph:
    g = nx.Graph()
    g.add_nodes_from((p.id, {"place": p}) for p in m.places)
    for c in m.corridors:
        # Two corridors between the same places: the shorter one wins.
        if not g.has_edge(c.a, c.b) or g[c.a][c.b]["weight"] > c.length:
            g.add_edge(c.a, c.b, weight=c.length, width=c.width)
    return g


def plan(m: CorridorMap, goal: str, start: str | None = None, g: nx.Graph | None = None) -> Route:
    """The shortest route from ``start`` (default: the map's first place) to ``goal``."""
    a = m.place(start) if start is not None else m.start
    b = m.place(goal)
    g = g if g is not None else graph(m)
    if a.id == b.id:
        return Route(())
    nodes = g.nodes

    def straight_line(u, v):
        (x0, y0), (x1, y1) = nodes[u]["place"].xy, nodes[v]["place"].xy
        return math.hypot(x1 - x0, y1 - y0)
    try:
        ids = nx.astar_path(g, a.id, b.id, heuristic=straight_line, weight="weight")
    except nx.NetworkXNoPath:
        raise NoRouteError(f"{m.source}: no corridor connects {a.id!r} to {b.id!r}; "
                           f"add a corridor between them to the map") from None
    return Route(tuple(Leg(nodes[u]["place"], nodes[v]["place"], g[u][v]["weight"],
                           g[u][v]["width"]) for u, v in zip(ids, ids[1:])))


def tour(m: CorridorMap, start: str | None = None, g: nx.Graph | None = None) -> Route:
    """A route through every place reachable from ``start``: a depth-first walk of the
    shortest-path tree, going back along the corridors it came by. For testing a whole map
    in one flight."""
    a = m.place(start) if start is not None else m.start
    g = g if g is not None else graph(m)
    _, paths = nx.single_source_dijkstra(g, a.id, weight="weight")
    tree = nx.Graph()
    for path in paths.values():
        nx.add_path(tree, path)
    walk = [a.id]
    for u, v, kind in nx.dfs_labeled_edges(tree, a.id):
        if u != v and kind in ("forward", "reverse"):
            walk.append(v if kind == "forward" else u)
    last_new = max(walk.index(p) for p in set(walk))
    walk = walk[:last_new + 1]  # no need to walk back from the last new place
    by_id = {p.id: p for p in m.places}
    return Route(tuple(Leg(by_id[u], by_id[v], g[u][v]["weight"], g[u][v]["width"])
                       for u, v in zip(walk, walk[1:])))


def split(route: Route, max_length: float) -> list[Route]:
    """Cut a route into consecutive routes of at most ``max_length`` metres each (a leg longer
    than that stays whole): flights that each fit a battery."""
    parts, legs, length = [], [], 0.0
    for leg in route.legs:
        if legs and length + leg.length > max_length:
            parts.append(Route(tuple(legs)))
            legs, length = [], 0.0
        legs.append(leg)
        length += leg.length
    if legs:
        parts.append(Route(tuple(legs)))
    return parts
