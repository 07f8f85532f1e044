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


def dry_run(m: CorridorMap, route: Route, *, seed: int = 0, model: ObstacleModel | None = None,
            progress: Callable[[str], None] = print, camera: CameraSpec = CameraSpec(),
            fps: float = 15.0, artefacts: Artefacts = Artefacts(),
            obstacles: list[Obstacle] = (), people: list[tuple] | None = None,
            config: FlightConfig = FlightConfig(), zones: Zones = Zones(),
            safety: SafetyConfig = SafetyConfig(), mode: str = "onboard",
            faults: list[Fault] = (), realtime: bool = False,
            limit_s: float | None = None) -> DryRunResult:
    """Fly ``route`` in the simulator. Flight failures are returned in ``error`` (the drone is
    down by then), not raised, so callers can look at what happened."""
    import time
    wall0 = time.monotonic()
    start, first = route.legs[0].start, route.legs[0].end
    heading = math.degrees(math.atan2(first.xy[1] - start.xy[1], first.xy[0] - start.xy[0]))
    world = MapWorld(m, seed, obstacles=obstacles, people=people, camera=camera)
    world.drone_starts_at(start.xy[0], start.xy[1])
    sim = SimCrazyflie(seed, start=(start.xy[0], start.xy[1], 0.0, heading), world=world,
                       name=f"dry-run-{seed}")
    uri = register(sim, f"dry-run-{seed}")
    cam = SimCamera(world, sim, fps=fps, artefacts=artefacts, seed=seed)
    model = model or OracleDistances()
    faults = list(faults)
    if Injector.wraps_model(faults):
        model = NanModel(model)
    injector = Injector(faults, sim, cam, model if isinstance(model, NanModel) else None,
                        progress)
    trajectory: list[tuple[float, float, float]] = []
    clearance = [math.inf]

    async def flight():
        loop = asyncio.get_running_loop()

        async def record():
            while True:
                trajectory.append((round(loop.time(), 3), sim.body.x, sim.body.y))
                if sim.body.z > 0.2:
                    clearance[0] = min(clearance[0],
                                       world.clearance(sim.body.x, sim.body.y, sim.body.z))
                await asyncio.sleep(0.1)

        recorder = asyncio.create_task(record())
        try:
            return await fly_to(Drone(mode=mode), uri, cam, model, m, route, progress=progress,
                                config=config, zones=zones, safety=safety, limit_s=limit_s,
                                explain_crash=lambda: f"simulator: {sim.crash_reason}"
                                if sim.crash_reason else "", on_airborne=injector.start)
        finally:
            recorder.cancel()
            injector.stop()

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
    goal = route.legs[-1].end
    miss = math.dist((sim.body.x, sim.body.y), goal.xy)
    return DryRunResult(report, error, miss, sim.crashed, sim.crash_reason, trajectory,
                        clearance[0], list(sim.events), sim.t, time.monotonic() - wall0,
                        sim.truth())
