"""A dry run: the real flight code (``mission.fly_to``, cflib and all) against a simulated
Crazyflie in a MuJoCo world built from the map, seen through the simulated FPV camera.

    result = dry_run(load_map("maps/lab.yaml"), plan(m, "room235"), seed=1)

By default time is simulated (the lockstep clock): a minute of flight takes seconds. With
``realtime=True`` the simulator runs at wall pace on an ordinary event loop.
"""
from __future__ import annotations

import asyncio
import math
from dataclasses import dataclass, field
from typing import Callable

from ..control.avoidance import Zones
from ..control.flight import FlightConfig
from ..control.safety import SafetyConfig
from ..drone import Drone
from ..errors import GroundstationError
from ..maps import CorridorMap, Obstacle
from ..mission import FlightReport, fly_to
from ..perception import ObstacleModel, OracleDistances
from ..planner import Route
from . import clock
from .camera import Artefacts, SimCamera
from .crazyflie import SimCrazyflie
from .faults import Fault, Injector, NanModel
from .link import register, unregister
from .world import CameraSpec, MapWorld


@dataclass
class DryRunResult:
    report: FlightReport | None
    error: GroundstationError | None
    truth_miss_m: float  # true distance of the landed drone from the goal
    crashed: bool
    crash_reason: str
    trajectory: list[tuple[float, float, float]] = field(default_factory=list)  # t, x, y (true)
    clearance_m: float = math.inf  # least distance from the drone's centre to anything, airborne
    events: list[tuple[float, str]] = field(default_factory=list)
    sim_time_s: float = 0.0
    wall_s: float = 0.0
    final: dict = field(default_factory=dict)  # the simulator's truth at the end
    people: list = field(default_factory=list)  # t, [[x, y] of each person] (true), as trajectory


def dry_run(m: CorridorMap, route: Route, *, seed: int = 0, model: ObstacleModel | None = None,
            progress: Callable[[str], None] = print, camera: CameraSpec = CameraSpec(),
            fps: float = 15.0, artefacts: Artefacts = Artefacts(),
            obstacles: list[Obstacle] = (), people: list[tuple] | None = None,
            config: FlightConfig = FlightConfig(), zones: Zones = Zones(),
            safety: SafetyConfig = SafetyConfig(), mode: str = "onboard",
            faults: list[Fault] = (), realtime: bool = False,
            limit_s: float | None = None, recorder=None,
            multiranger: bool = False, ranges: bool = True,
            camera_latency: float = 0.0) -> DryRunResult:
    """Fly ``route`` in the simulator. Flight failures are returned in ``error`` (the drone is
    down by then), not raised, so callers can look at what happened. ``recorder``: a
    FlightRecorder (``fly --record``); ``multiranger``: the drone carries that deck (its ranges
    are logged, recorded and, unless not ``ranges``, bound the obstacle distances);
    ``camera_latency``: seconds the simulated receiver hands each
    frame over late (stamped with when it was taken, as ``fly --camera-latency`` does)."""
    import time
    wall0 = time.monotonic()
    start, first = route.legs[0].start, route.legs[0].end
    heading = math.degrees(math.atan2(first.xy[1] - start.xy[1], first.xy[0] - start.xy[0]))
    world = MapWorld(m, seed, obstacles=obstacles, people=people, camera=camera)
    world.drone_starts_at(start.xy[0], start.xy[1])
    sim = SimCrazyflie(seed, start=(start.xy[0], start.xy[1], 0.0, heading), world=world,
                       name=f"dry-run-{seed}", multiranger=multiranger)
    uri = register(sim, f"dry-run-{seed}")
    cam = SimCamera(world, sim, fps=fps, artefacts=artefacts, seed=seed, latency=camera_latency)
    model = model or OracleDistances()
    faults = list(faults)
    if Injector.wraps_model(faults):
        model = NanModel(model)
    injector = Injector(faults, sim, cam, model if isinstance(model, NanModel) else None,
                        progress)
    trajectory: list[tuple[float, float, float]] = []
    walkers: list = []
    clearance = [math.inf]

    async def flight():
        loop = asyncio.get_running_loop()

        async def record():
            while True:
                trajectory.append((round(loop.time(), 3), sim.body.x, sim.body.y))
                walkers.append((trajectory[-1][0],
                                [[round(x, 3), round(y, 3)] for x, y, _ in world.people_states()]))
                if sim.body.z > 0.2:
                    clearance[0] = min(clearance[0],
                                       world.clearance(sim.body.x, sim.body.y, sim.body.z))
                await asyncio.sleep(0.1)

        truth = asyncio.create_task(record())
        try:
            return await fly_to(Drone(mode=mode), uri, cam, model, m, route, progress=progress,
                                config=config, zones=zones, safety=safety, limit_s=limit_s,
                                explain_crash=lambda: f"simulator: {sim.crash_reason}"
                                if sim.crash_reason else "", on_airborne=injector.start,
                                recorder=recorder, ranges=ranges, hfov_deg=camera.hfov_deg)
        finally:
            truth.cancel()
            injector.stop()

    report, error = _simulate(flight, sim, uri, realtime)
    goal = route.legs[-1].end
    miss = math.dist((sim.body.x, sim.body.y), goal.xy)
    return DryRunResult(report, error, miss, sim.crashed, sim.crash_reason, trajectory,
                        clearance[0], list(sim.events), sim.t, time.monotonic() - wall0,
                        sim.truth(), walkers)


def _simulate(flight, sim: SimCrazyflie, uri: str, realtime: bool):
    """Run the ``flight`` coroutine function on the lockstep clock (or in real time):
    (its result or None, its GroundstationError or None)."""
    report, error = None, None
    try:
        if realtime:
            sim.start_realtime()
            report = asyncio.run(flight())
        else:
            report = clock.run(flight, sims=[sim])
    except GroundstationError as exc:
        error = exc
    finally:
        sim.stop_realtime()
        unregister(uri)
    return report, error


@dataclass
class FollowRunResult:
    report: object  # following.FollowReport | None
    error: GroundstationError | None
    in_view: float  # share of the walk the person was in the camera's view (truth)
    distance_error_m: float  # mean |true distance − set distance| while in view
    collisions: int
    crash_reason: str
    walk_m: float
    trajectory: list[tuple[float, float, float, float, float]] = field(default_factory=list)
    # t, drone x, y, person x, y (truth)
    sim_time_s: float = 0.0
    wall_s: float = 0.0
    arrivals: dict = field(default_factory=dict)  # frame capture time → when it was ready


def follow_walk(m: CorridorMap, rng, legs: int = 4, lead_m: float = 2.2, min_m: float = 8.0):
    """A walk with at least one turn along the corridors, ``min_m`` or longer, for a follow
    dry run: (path, drone start (x, y, heading°)). The drone starts at a corridor end, facing
    along the walk; the person ``lead_m`` ahead of it."""
    from ..training.heading_data import random_walk
    for _ in range(200):
        path = [tuple(p) for p in random_walk(m, rng, legs)]
        for i in range(2, len(path)):  # a dead end turns the walk back: it ends there
            if path[i] == path[i - 2]:
                path = path[:i]
                break
        first = math.dist(path[0], path[1])
        length = sum(math.dist(a, b) for a, b in zip(path, path[1:])) - lead_m
        if first < lead_m + 0.5 or length < min_m or len(path) < 3:
            continue
        (x0, y0), (x1, y1) = path[0], path[1]
        u = ((x1 - x0) / first, (y1 - y0) / first)
        walk = [(x0 + u[0] * lead_m, y0 + u[1] * lead_m)] + path[1:]
        return walk, (x0, y0, math.degrees(math.atan2(u[1], u[0])))
    raise GroundstationError(f"{m.source}: found no corridor long enough for a follow walk")


def dry_run_follow(m: CorridorMap, *, seed: int = 0, walk=None, speed: float = 1.0,
                   distance: float = 2.0, detector: str = "people", heading_model=None,
                   model: ObstacleModel | None = None, feed_forward: bool = True,
                   progress: Callable[[str], None] = print, fps: float = 15.0,
                   artefacts: Artefacts = Artefacts(), extra_people: bool = True,
                   realtime: bool = False, start_after: float = 4.0,
                   mode: str = "onboard", recorder=None,
                   camera_latency: float = 0.0, multiranger: bool = False,
                   ranges: bool = True, relocalise: bool = False) -> FollowRunResult:
    """Follow a simulated person walking ``walk`` ((path, start) from :func:`follow_walk`,
    generated from ``seed`` if None) with the real follow flight. ``detector``: what
    ``perception.people.make_detector`` takes, or "oracle" (the exact boxes);
    ``heading_model``: a checkpoint path or None (no heading: no feed-forward);
    ``camera_latency``, ``multiranger``, ``ranges`` as :func:`dry_run`'s."""
    import time

    import numpy as np

    from ..control.follow import FollowConfig
    from ..following import follow_person
    from ..perception.heading import HeadingEstimator
    from ..perception.people import OracleDetector, PersonPerception, make_detector

    wall0 = time.monotonic()
    rng = np.random.default_rng([seed, 23])
    path, start = walk if walk is not None else follow_walk(m, rng)
    others = [(p.path, p.speed) for p in m.people] if extra_people else []
    world = MapWorld(m, seed, people=[(path, speed)] + others)
    person = world.walkers[0]
    person.wait_until = start_after
    person.travelled = person.offset = 0.0  # from the walk's start, not a random point
    world.drone_starts_at(start[0], start[1])
    sim = SimCrazyflie(seed, start=(start[0], start[1], 0.0, start[2]), world=world,
                       name=f"follow-{seed}", multiranger=multiranger)
    uri = register(sim, f"follow-{seed}")
    cam = SimCamera(world, sim, fps=fps, artefacts=artefacts, seed=seed,
                    people_truth=detector == "oracle", latency=camera_latency)
    det = OracleDetector() if detector == "oracle" else make_detector(detector)
    est = HeadingEstimator(heading_model) if heading_model else None
    people = PersonPerception(det, est, world.camera.focal_px)
    walk_s = person.length / speed
    duration = start_after + walk_s + 2.0
    trajectory, in_view, errors = [], [], []

    async def flight():

        async def record():
            while True:
                b = sim.body
                px, py, _ = world.people_states()[0]
                t = sim.t  # the simulator's clock (the loop's too in lockstep; not in real time)
                trajectory.append((round(t, 3), b.x, b.y, px, py))
                if start_after <= t <= start_after + walk_s:
                    # In real time off the loop: the world's lock is held while it renders,
                    # and this truth-keeping must not delay the ground station it measures.
                    views = await asyncio.to_thread(world.person_views, b.x, b.y, b.z, b.yaw) \
                        if realtime else world.person_views(b.x, b.y, b.z, b.yaw)
                    views = [v for v in views if v.index == 0]
                    seen = bool(views and views[0].visible and b.z > 0.3)
                    in_view.append(seen)
                    if seen:
                        errors.append(abs(math.dist((b.x, b.y), (px, py)) - distance))
                await asyncio.sleep(0.1)

        truth = asyncio.create_task(record())
        try:
            return await follow_person(
                Drone(mode=mode), uri, cam, model or OracleDistances(), people, m, start,
                duration=duration, config=FollowConfig(distance=distance,
                                                       feed_forward=feed_forward),
                progress=progress, explain_crash=lambda: f"simulator: {sim.crash_reason}"
                if sim.crash_reason else "", recorder=recorder, ranges=ranges,
                hfov_deg=world.camera.hfov_deg, relocalise=relocalise)
        finally:
            truth.cancel()

    report, error = _simulate(flight, sim, uri, realtime)
    return FollowRunResult(report, error, float(np.mean(in_view)) if in_view else 0.0,
                           float(np.mean(errors)) if errors else math.inf, int(sim.crashed),
                           sim.crash_reason, person.length, trajectory, sim.t,
                           time.monotonic() - wall0, dict(cam.arrivals))


def dry_run_latency(m: CorridorMap, *, seed: int = 0, latency: float = 0.08, fly: bool = True,
                    seconds: float = 12.0, model: ObstacleModel | None = None, fps: float = 30.0,
                    progress: Callable[[str], None] = print, realtime: bool = False):
    """``groundstation camera latency`` against a simulated drone whose receiver hands frames
    over ``latency`` s late, unstamped (as a capture not told of its latency): (the
    ``camera_latency.Latency`` measured or None, its GroundstationError or None)."""
    from .. import camera_latency

    place = m.start
    world = MapWorld(m, seed)
    world.drone_starts_at(*place.xy)
    sim = SimCrazyflie(seed, start=(place.xy[0], place.xy[1], 0.0, 0.0), world=world,
                       name=f"latency-{seed}")
    uri = register(sim, f"latency-{seed}")
    cam = SimCamera(world, sim, fps=fps, seed=seed, latency=latency, stamped=False)

    async def flight():
        return await camera_latency.measure(
            Drone(), uri, cam, model or OracleDistances(), m,
            (place.xy[0], place.xy[1], 0.0),
            hfov_deg=world.camera.hfov_deg, fly=fly, seconds=seconds, progress=progress)

    return _simulate(flight, sim, uri, realtime)
