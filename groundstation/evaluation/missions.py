"""``groundstation eval missions``: N random missions flown closed-loop by the code of
``groundstation fly --dry-run`` — rendered frame, obstacle network, controller, cflib,
simulated Crazyflie — on the simulated clock.

Mission i (seeded by ``[seed, i]``): a map (round robin over ``maps``), a random start and
goal place, 0–3 random boxes in the route's corridors, each leaving a gap of at least 0.9 m
(none within 1.2 m of a place of the route: take-off, corners, landing), 0–2 extra walkers
on the route's corridors, a random building look (textures, lights). It succeeds when the drone lands within 0.5 m of the goal (true
position), without a collision, inside the time limit ``mission.time_limit`` (30 s + 5 s per
metre of route at 0.6 m/s).
"""
from __future__ import annotations

import functools
import json
import math
import os
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np

from . import fly_all, stop_if_interrupted

SUCCESS_RADIUS_M = 0.5
MAX_ROUTE_M = 60.0  # one battery
GAP_M = 0.9  # the least free width beside a random box
PEOPLE_TAIL_S = 6.0  # s of each person's walk drawn on a failed mission's picture


@dataclass
class Mission:
    index: int
    map: str
    start: str
    goal: str
    route_m: float
    world_seed: int
    obstacles: list = field(default_factory=list)  # [[x0, y0, x1, y1, height], …]
    people: list = field(default_factory=list)  # [[[x, y], [x, y]], speed]
    limit_s: float = 0.0
    map_people: bool = True  # the map's own walkers walk too


@dataclass
class Outcome:
    mission: Mission
    success: bool
    cause: str  # "" on success
    collision: bool
    flight_s: float
    path_m: float  # true path flown
    miss_m: float
    clearance_m: float
    sim_s: float
    wall_s: float
    trajectory: list = field(default_factory=list)
    people: list = field(default_factory=list)  # t, [[x, y] of each person], with trajectory
    log: list = field(default_factory=list)


def make_missions(maps: list[str], n: int, seed: int, min_route_m: float = 3.0,
                  max_route_m: float = MAX_ROUTE_M, walkers: bool = True) -> list[Mission]:
    """``walkers=False``: the same missions (places, boxes, looks) with nobody walking, so
    that two versions of the flight compared on them differ only where the change acts
    (walkers keep their own clock, and any change moves every later meeting with them)."""
    from ..control.flight import FlightConfig
    from ..maps import load_map
    from ..mission import time_limit
    from ..planner import graph, plan
    from ..training.depth_data import random_obstacles

    loaded = [(p, load_map(p)) for p in maps]
    graphs = [graph(m) for _, m in loaded]
    out = []
    for i in range(n):
        rng = np.random.default_rng([seed, i])
        path, m = loaded[i % len(loaded)]
        for _ in range(100):
            a, b = rng.choice(len(m.places), 2, replace=False)
            route = plan(m, m.places[b].id, m.places[a].id, graphs[i % len(loaded)])
            if min_route_m <= route.length <= max_route_m:
                break
        on_route = [c for c in m.corridors if {c.a, c.b} <= {p.id for p in route.places}]
        boxes = random_obstacles(m, rng, int(rng.integers(0, 4)), on_route,
                                 keep_clear=[p.xy for p in route.places], gap_m=GAP_M)
        people = [[[list(c.ends[0]), list(c.ends[1])], float(rng.uniform(0.6, 1.4))]
                  for c in (on_route[int(rng.integers(len(on_route)))]
                            for _ in range(int(rng.integers(0, 3))))]
        out.append(Mission(i, path, route.places[0].id, route.places[-1].id,
                           round(route.length, 2), int(rng.integers(1 << 30)),
                           [[*o.min, *o.max, o.height] for o in boxes],
                           people if walkers else [],
                           round(time_limit(route, FlightConfig().cruise), 1), walkers))
    return out


# ---------------------------------------------------------------------- flying one
_MODEL = None
_CONFIG = None  # the FlightConfig every mission flies with (`fly`'s options: --no-closing …)
# The simulated drone's kit, as dry_run's keywords: camera_latency (s the receiver hands frames
# over late, --camera-latency), multiranger (the deck fitted, --multiranger).
_KIT: dict = {}


def _init_worker(perception: str, detector: str = "people", config=None,
                 kit: dict | None = None) -> None:
    global _MODEL, _CONFIG, _KIT
    os.environ.setdefault("MUJOCO_GL", "egl")
    _MODEL, _CONFIG = _load_model(perception, detector), config
    _KIT = dict(kit or {})


def _load_model(perception: str, detector: str = "people"):
    """What ``fly`` flies on: NSIDORA (``perception``, a checkpoint) with the people
    ``detector`` finds in its windows (``perception.fusion``; "none": the network alone), or
    None for the oracle."""
    if perception == "oracle":
        return None
    from ..perception.fusion import with_people
    from ..perception.nsidora import NSIDORA
    return with_people(NSIDORA(perception), detector)


def fly(mission: Mission, model=None, record: str | None = None) -> Outcome:
    """One mission; ``record``: keep its flight in record/mission-NNN/ (``--record``)."""
    from ..control.flight import FlightConfig
    from ..errors import MissionTimeoutError
    from ..maps import Obstacle, load_map
    from ..planner import plan
    from ..recorder import outcome_of
    from ..sim.dryrun import dry_run

    m = load_map(mission.map)
    route = plan(m, mission.goal, mission.start)
    log: list[str] = []
    rec = None
    if record:
        from ..recorder import FlightRecorder
        rec = FlightRecorder(Path(record) / f"mission-{mission.index + 1:03d}", {
            "kind": "mission", "map": mission.map, "route": [p.id for p in route.places],
            "dry_run": True, "seed": mission.world_seed, "mission": asdict(mission)}).open()
    try:
        r = dry_run(m, route, seed=mission.world_seed,
                    model=model if model is not None else _MODEL,
                    obstacles=[Obstacle((o[0], o[1]), (o[2], o[3]), o[4])
                               for o in mission.obstacles],
                    people=[(tuple(map(tuple, p)), s) for p, s in mission.people] +
                    [(q.path, q.speed) for q in m.people if mission.map_people],
                    progress=rec.tee(log.append) if rec else log.append, limit_s=mission.limit_s,
                    config=_CONFIG or FlightConfig(), recorder=rec, **_KIT)
    except BaseException as exc:
        if rec is not None:
            rec.finish(outcome_of(exc), exc)
        raise
    if rec is not None:
        rec.finish(outcome_of(r.error), r.error)
    stop_if_interrupted(r.error)
    path = sum(math.dist(a[1:], b[1:]) for a, b in zip(r.trajectory, r.trajectory[1:]))
    if r.crashed:
        cause = f"collision: {r.crash_reason}"
    elif isinstance(r.error, MissionTimeoutError):
        cause = "timeout"
    elif r.error is not None:
        cause = f"{type(r.error).__name__}: {r.error}"
    elif r.truth_miss_m > SUCCESS_RADIUS_M:
        cause = f"landed {r.truth_miss_m:.2f} m from the goal"
    else:
        cause = ""
    flight = r.report.flight_s if r.report else r.sim_time_s
    return Outcome(mission, cause == "", cause, r.crashed, round(flight, 2), round(path, 2),
                   round(r.truth_miss_m, 3), round(r.clearance_m, 3), round(r.sim_time_s, 2),
                   round(r.wall_s, 2), [list(p) for p in r.trajectory], r.people, log)


def run(missions: list[Mission], perception: str, jobs: int = 1, on_done=None,
        detector: str = "people", config=None, record: str | None = None,
        kit: dict | None = None) -> list[Outcome]:
    """Fly every mission (``jobs`` processes); ``on_done(outcome)`` as each ends;
    ``record``: a folder to keep each mission's flight in (``FlightRecorder``); ``kit``: the
    simulated drone's (``camera_latency``, ``multiranger``: dry_run's keywords)."""
    outcomes: list[Outcome] = []

    def done(o: Outcome):
        outcomes.append(o)
        on_done and on_done(o)
    fly_all(functools.partial(fly, record=record) if record else fly, missions, jobs,
            _init_worker, (perception, detector, config, kit), done)
    return outcomes


# ---------------------------------------------------------------------- the report
def summary(outcomes: list[Outcome], wall_s: float) -> dict:
    n = len(outcomes)
    ok = [o for o in outcomes if o.success]
    causes: dict[str, int] = {}
    for o in outcomes:
        if not o.success:
            key = o.cause.split(":")[0] if not o.cause.startswith("landed") else "missed the goal"
            causes[key] = causes.get(key, 0) + 1
    ratio = [o.path_m / o.mission.route_m for o in ok if o.mission.route_m > 0]
    clear = [o.clearance_m for o in outcomes if math.isfinite(o.clearance_m)]
    per_map: dict[str, list[int]] = {}
    for o in outcomes:
        per_map.setdefault(Path(o.mission.map).stem, []).append(int(o.success))
    return {"missions": n, "success_rate": len(ok) / n if n else 0.0,
            "successes": len(ok), "collisions": sum(o.collision for o in outcomes),
            "failures": causes,
            "mean_flight_s": float(np.mean([o.flight_s for o in ok])) if ok else None,
            "path_over_route": float(np.mean(ratio)) if ratio else None,
            "min_clearance_m": min(clear) if clear else None,
            "median_min_clearance_m": float(np.median(clear)) if clear else None,
            "per_map_success": {k: sum(v) / len(v) for k, v in per_map.items()},
            "wall_s": round(wall_s, 1)}


def start_logs(out: Path) -> None:
    """A fresh ``out``: an empty missions.jsonl for ``write_log`` to add to."""
    out.mkdir(parents=True, exist_ok=True)
    (out / "missions.jsonl").write_text("")


def write_log(out: Path, o: Outcome) -> None:
    """As each mission ends (a stopped run keeps what it flew): its line in missions.jsonl,
    mission-NNN.log (its progress lines) and, when it failed, a PNG of its trajectory."""
    row = asdict(o)
    row.pop("log")
    with (out / "missions.jsonl").open("a") as fh:
        fh.write(json.dumps(row) + "\n")
    number = o.mission.index + 1  # 1-based, as the progress lines, --only and eval compare
    (out / f"mission-{number:03d}.log").write_text("\n".join(o.log) + "\n")
    if not o.success:
        plot(o, out / f"mission-{number:03d}.png")


def plot(o: Outcome, path: Path, scale: float = 25.0) -> None:
    """The map (free space light, boxes dark), the planned route, the true trajectory, the
    start (green), goal (red) and end (blue), and each person's last ``PEOPLE_TAIL_S`` of
    walk (orange, a dot where they were at the end), drawn with OpenCV."""
    import cv2

    from ..mapdraw import draw
    from ..maps import load_map
    from ..planner import plan

    m = load_map(o.mission.map)
    img, px = draw(m, scale, boxes=[tuple(b[:4]) for b in o.mission.obstacles])
    h = img.shape[0]
    route = plan(m, o.mission.goal, o.mission.start)
    cv2.polylines(img, [np.array([px(*p.xy) for p in route.places], np.int32)], False,
                  (200, 170, 120), 1)
    if len(o.trajectory) > 1:
        cv2.polylines(img, [np.array([px(t[1], t[2]) for t in o.trajectory], np.int32)], False,
                      (200, 80, 0), 2)
        cv2.circle(img, px(*o.trajectory[-1][1:]), 5, (255, 0, 0), -1)
    if o.people:
        t_end = o.people[-1][0]
        tail = [xy for t, xy in o.people if t >= t_end - PEOPLE_TAIL_S]
        for k in range(len(tail[0])):
            cv2.polylines(img, [np.array([px(*xy[k]) for xy in tail], np.int32)], False,
                          (0, 140, 255), 1)
            cv2.circle(img, px(*tail[-1][k]), 4, (0, 140, 255), -1)
    cv2.circle(img, px(*route.places[0].xy), 5, (0, 160, 0), -1)
    cv2.circle(img, px(*route.places[-1].xy), 5, (0, 0, 220), -1)
    cv2.putText(img, f"mission {o.mission.index + 1}: {o.mission.start} -> {o.mission.goal}: "
                     f"{o.cause}"[:110], (10, h - 20),
                cv2.FONT_HERSHEY_SIMPLEX, 0.4, (255, 255, 255), 1)
    cv2.imwrite(str(path), img)


def evaluate(maps: list[str], n: int, seed: int, perception: str, jobs: int = 1,
             out: Path | None = None, progress=print, detector: str = "people",
             config=None, walkers: bool = True, only: list[int] | None = None,
             record: str | None = None, camera_latency: float = 0.0,
             multiranger: bool = False, **route_limits) -> dict:
    """``only``: fly just these of the ``n`` missions (1-based numbers, as `eval compare`
    reports them): the same missions as in the whole run, each seeded by its own number.
    ``camera_latency``: s the simulated receiver hands frames over late (stamped);
    ``multiranger``: every drone carries that deck, whose ranges bound the windows."""
    missions = make_missions(maps, n, seed, walkers=walkers, **route_limits)
    if only:
        missions = [missions[k - 1] for k in sorted(set(only))]
        n = len(missions)
    t0 = time.monotonic()
    done = [0]

    if out is not None:
        start_logs(Path(out))

    def report(o: Outcome):
        if out is not None:
            write_log(Path(out), o)
        done[0] += 1
        what = "ok" if o.success else o.cause
        which = f" mission {o.mission.index + 1}," if only else ""  # its number in the run
        progress(f"[{done[0]:3d}/{n}]{which} {Path(o.mission.map).stem}: {o.mission.start} → "
                 f"{o.mission.goal} ({o.mission.route_m:.0f} m, {len(o.mission.obstacles)} "
                 f"boxes, {len(o.mission.people)} walkers): {what}; {o.flight_s:.0f} s, "
                 f"{o.miss_m:.2f} m off, clearance {o.clearance_m:.2f} m, {o.wall_s:.0f} s wall")
    outcomes = run(missions, perception, jobs, report, detector, config,
                   str(record) if record else None,
                   {"camera_latency": camera_latency, "multiranger": multiranger})
    result = summary(outcomes, time.monotonic() - t0)
    result.update(camera_latency_s=camera_latency, multiranger=multiranger)
    if out is not None:
        (Path(out) / "summary.json").write_text(json.dumps(result, indent=1))
    return result
