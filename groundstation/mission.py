"""The flight to a place, as asyncio tasks: camera → perception → controller → setpoint
stream, with the route from the planner and the drone's telemetry.

    report = await fly_to(drone, uri, camera, model, m, route, progress=print)

The same coroutine flies a real Crazyflie (``radio://``), CrazySim or ``groundstation sim
serve`` (``udp://``) and the in-process simulator (``sim://``, lockstep or real time).

Tasks and hand-offs: the camera publishes frames (capture or render thread), perception
estimates on the newest frame (inference thread), the control loop runs at ``CONTROL_HZ`` on
the event loop and changes what the drone's 50 Hz setpoint stream sends; nothing waits on
anything but the newest value. Any failure lands the drone (or, after a crash, leaves it
down) before the error reaches the caller.
"""
from __future__ import annotations

import asyncio
import contextlib
import math
import time
from dataclasses import dataclass, field
from typing import Callable

from .camera import FrameSource
from .channels import Latest
from .control.avoidance import Zones
from .control.flight import Command, FlightConfig, FlightController
from .drone import Drone
from .errors import ConnectError, FlightError
from .maps import CorridorMap
from .perception import ObstacleModel, run_obstacle_perception
from .planner import Route
from .types import Pose, WindowDistances

CONTROL_HZ = 20.0
PROGRESS_EVERY_S = 1.0
POSE_MAX_AGE_S = 0.5  # older than this, the control loop holds position
POSE_LOST_S = 2.0  # older than this, the link is as good as gone: land


@dataclass
class FlightReport:
    goal: str
    landed_at_goal: bool
    flight_s: float  # from take-off to touch-down, flight clock
    wall_s: float
    final: Pose | None
    miss_m: float  # distance of the final position estimate from the goal place
    path_m: float  # path flown (estimate)
    route_m: float
    events: list[tuple[float, str]] = field(default_factory=list)


def time_limit(route: Route, cruise: float) -> float:
    """How long a flight may take: three times the cruise time plus 30 s for the rest."""
    return 30.0 + 3.0 * route.length / cruise


def _fmt_m(v: float) -> str:
    return " >10" if v > 9.95 else f"{v:4.1f}"


def progress_line(t: float, cmd: Command, route: Route, d: WindowDistances | None,
                  vbat: float | None, source: str) -> str:
    p = cmd.progress
    leg = route.legs[p.leg]
    seen = (f"L {_fmt_m(d.left)} C {_fmt_m(d.centre)} R {_fmt_m(d.right)} m ({source})"
            if d else f"no view ({source})")
    battery = f"{vbat:.2f} V" if vbat is not None else "battery ?"
    return (f"{t:6.1f} s  leg {p.leg + 1}/{len(route.legs)} {leg.start.id} → {leg.end.id}  "
            f"{max(p.left_on_leg, 0):4.1f} m of leg, {p.left_total:5.1f} m to go  {seen}  "
            f"{cmd.decision.zone:<8} {battery}")


async def fly_to(drone: Drone, uri: str, camera: FrameSource, model: ObstacleModel,
                 m: CorridorMap, route: Route, *, progress: Callable[[str], None] = print,
                 config: FlightConfig = FlightConfig(), zones: Zones = Zones(),
                 connect_timeout: float = 5.0, limit_s: float | None = None,
                 explain_crash: Callable[[], str] | None = None) -> FlightReport:
    """Connect, check, take off, fly ``route`` and land at its end. Returns the report of a
    flight that landed at the goal; raises a GroundstationError (after landing) otherwise."""
    loop = asyncio.get_running_loop()
    wall0 = time.monotonic()
    goal = route.legs[-1].end
    start = route.legs[0].start
    heading = math.degrees(math.atan2(route.legs[0].end.xy[1] - start.xy[1],
                                      route.legs[0].end.xy[0] - start.xy[0]))
    limit_s = limit_s if limit_s is not None else time_limit(route, config.cruise)
    progress(f"connecting to {uri} …")
    await drone.connect(uri, timeout=connect_timeout)
    tasks: list[asyncio.Task] = []
    try:
        status = await drone.preflight(start=(start.xy[0], start.xy[1], heading))
        progress(f"pre-flight ok: battery {status.vbat:.2f} V, Flow deck, estimator reset at "
                 f"{start.id} ({start.xy[0]:.1f}, {start.xy[1]:.1f}) facing {heading:.0f}°")
        await camera.start()
        distances: Latest[WindowDistances] = Latest("distances")
        tasks.append(asyncio.create_task(run_obstacle_perception(camera.frames, model, distances),
                                         name="perception"))
        await drone.arm()
        progress(f"taking off to {m.cruise_height:.1f} m")
        t_takeoff = loop.time()
        await drone.takeoff(m.cruise_height)
        report = await _follow(drone, camera, distances, tasks, m, route, config, zones,
                               progress, t_takeoff, limit_s, model.name, explain_crash)
        await drone.land()
        report.flight_s = loop.time() - t_takeoff
        report.wall_s = time.monotonic() - wall0
        final = await _settled_pose(drone)
        report.final = final
        report.miss_m = math.dist((final.x, final.y), goal.xy) if final else math.inf
        report.landed_at_goal = report.miss_m <= 0.5
        progress(f"landed {report.miss_m:.2f} m from {goal.id} after {report.flight_s:.1f} s "
                 f"of flight ({report.path_m:.1f} m flown for a {report.route_m:.1f} m route)")
        if not report.landed_at_goal:
            raise FlightError(f"landed {report.miss_m:.2f} m from {goal.id}, more than the "
                              f"0.5 m allowed: the position estimate drifted or the route was "
                              f"blocked")
        return report
    except BaseException:
        for task in tasks:
            task.cancel()
        if drone.airborne and drone.connected:
            with contextlib.suppress(Exception):
                progress("landing where it is")
                await drone.land()
        raise
    finally:
        for task in tasks:
            task.cancel()
        with contextlib.suppress(Exception):
            await camera.close()
        with contextlib.suppress(Exception):
            await drone.disconnect()


async def _follow(drone, camera, distances, tasks, m, route, config, zones, progress,
                  t_takeoff, limit_s, source, explain_crash) -> FlightReport:
    loop = asyncio.get_running_loop()
    ctrl = FlightController(route, zones, config)
    tm = drone.telemetry
    period = 1.0 / CONTROL_HZ
    next_tick = loop.time()
    next_line = loop.time()
    last_xy, path = None, 0.0
    goal = route.legs[-1].end
    while True:
        now = loop.time()
        for task in tasks:  # a dead helper task ends the flight with its error
            if task.done():
                task.result()
                raise FlightError(f"{task.get_name()} stopped unexpectedly")
        if not drone.connected:
            raise ConnectError(f"link lost: {drone.lost_reason}")
        status = tm.status_channel.value
        if status is not None and (status.crashed or status.locked):
            why = explain_crash() if explain_crash else ""
            raise FlightError("the Crazyflie reports a crash; it is down" + (f" ({why})" if why
                                                                                else ""))
        pose = tm.pose_channel.value
        if pose is None or now - pose.t > POSE_LOST_S:
            raise ConnectError("no position telemetry for 2 s: the link is failing")
        if now - t_takeoff > limit_s:
            raise FlightError(f"did not reach {goal.id} within {limit_s:.0f} s "
                              f"({ctrl.follower.update(pose.x, pose.y).left_total:.1f} m short)")
        if now - pose.t > POSE_MAX_AGE_S:
            drone.set_hover(0.0, 0.0, 0.0)
        else:
            cmd = ctrl.step(pose, distances.value, now)
            if cmd.arrived:
                drone.set_hover(0.0, 0.0, 0.0)
                return FlightReport(goal.id, False, 0.0, 0.0, pose, math.inf, path, route.length)
            drone.set_hover(cmd.vx, cmd.vy, cmd.yaw_rate, m.cruise_height)
            if last_xy is not None:
                path += math.dist(last_xy, (pose.x, pose.y))
            last_xy = (pose.x, pose.y)
            if now >= next_line:
                next_line += PROGRESS_EVERY_S
                progress(progress_line(now - t_takeoff, cmd, route, distances.value,
                                       status.vbat if status else None, source))
        next_tick += period
        await asyncio.sleep(max(0.0, next_tick - loop.time()))


async def _settled_pose(drone: Drone) -> Pose | None:
    with contextlib.suppress(Exception):
        return await asyncio.wait_for(drone.telemetry.pose_channel.next(), 1.0)
    return drone.telemetry.pose_channel.value
