"""Routes over a corridor map: Dijkstra on the graph of places, corridors weighted by their
Euclidean length, as the indoor assistant of the thesis plans "fly to room 235".

The graph is networkx's (``graph``); the search is scipy's compiled Dijkstra
(``scipy.sparse.csgraph.dijkstra``, already installed with cflib) on the graph's adjacency
matrix, built once per graph and kept in it: 1.8 ms on 10,000 places, where networkx's own
``dijkstra_path`` takes ~20 ms and its A* ~8 ms (``groundstation bench planner``). The routes
are networkx's shortest paths (tested against ``nx.dijkstra_path_length``)."""
from __future__ import annotations

from dataclasses import dataclass

import networkx as nx
import numpy as np
from scipy.sparse.csgraph import dijkstra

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
    _matrix(g)
    return g


def plan(m: CorridorMap, goal: str, start: str | None = None, g: nx.Graph | None = None) -> Route:
    """The shortest route from ``start`` (default: the map's first place) to ``goal``."""
    a = m.place(start) if start is not None else m.start
    b = m.place(goal)
    g = g if g is not None else graph(m)
    if a.id == b.id:
        return Route(())
    nodes, index, adjacency = _matrix(g)
    dist, pred = dijkstra(adjacency, directed=False, indices=index[a.id],
                          return_predecessors=True)
    if not np.isfinite(dist[index[b.id]]):
        raise NoRouteError(f"{m.source}: no corridor connects {a.id!r} to {b.id!r}; "
                           f"add a corridor between them to the map")
    ids = [index[b.id]]
    while ids[-1] != index[a.id]:
        ids.append(int(pred[ids[-1]]))
    ids = [nodes[i] for i in reversed(ids)]
    return Route(tuple(Leg(g.nodes[u]["place"], g.nodes[v]["place"], g[u][v]["weight"],
                           g[u][v]["width"]) for u, v in zip(ids, ids[1:])))


def _matrix(g: nx.Graph):
    """(node ids, id → row, CSR adjacency of corridor lengths), built once and kept in the
    graph (a planner's graph is not changed after ``graph`` made it)."""
    if "csr" not in g.graph:
        nodes = list(g.nodes)
        adjacency = nx.to_scipy_sparse_array(g, nodelist=nodes, weight="weight", format="csr")
        g.graph["csr"] = (nodes, {n: i for i, n in enumerate(nodes)}, adjacency)
    return g.graph["csr"]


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
