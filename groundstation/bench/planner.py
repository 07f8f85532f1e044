"""``groundstation bench planner``: route planning time against map size, on generated
buildings of 10 to 10,000 places (``mapgen``)."""
from __future__ import annotations

import time

import numpy as np

from ..mapgen import generated_map
from ..planner import graph, plan

SIZES = (10, 100, 1000, 10000)


def run(sizes=SIZES, queries: int = 30, seed: int = 0) -> dict:
    rows = []
    for n in sizes:
        m = generated_map(seed, n, validate=n <= 1000)
        t0 = time.perf_counter()
        g = graph(m)
        build = time.perf_counter() - t0
        rng = np.random.default_rng(seed)
        times, lengths = [], []
        for _ in range(queries):
            a, b = rng.choice(len(m.places), 2, replace=False)
            t0 = time.perf_counter()
            route = plan(m, m.places[b].id, m.places[a].id, g)
            times.append(time.perf_counter() - t0)
            lengths.append(len(route.legs))
        rows.append({"places": len(m.places), "corridors": len(m.corridors),
                     "graph_ms": build * 1e3, "plan_ms_p50": float(np.median(times)) * 1e3,
                     "plan_ms_max": float(np.max(times)) * 1e3,
                     "legs_mean": float(np.mean(lengths))})
    return {"planner": rows, "planner_ms_10000": rows[-1]["plan_ms_p50"]}


def format_table(r: dict) -> str:
    lines = ["planner (Dijkstra: scipy's csgraph on the networkx graph), random start and goal, generated buildings",
             f"  {'places':>7s} {'corridors':>9s} {'graph ms':>9s} {'plan ms p50':>12s} "
             f"{'max':>7s} {'legs':>6s}"]
    for row in r["planner"]:
        lines.append(f"  {row['places']:7d} {row['corridors']:9d} {row['graph_ms']:9.2f} "
                     f"{row['plan_ms_p50']:12.3f} {row['plan_ms_max']:7.3f} "
                     f"{row['legs_mean']:6.1f}")
    return "\n".join(lines)
