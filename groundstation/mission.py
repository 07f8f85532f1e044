"""The flight to a place, as asyncio tasks: camera → perception → controller → setpoints,
with the route from the planner, the drone's telemetry and the safety supervisor.

    report = await fly_to(drone, uri, camera, model, m, route, progress=print)

The same coroutine flies a real Crazyflie (``radio://``), CrazySim or ``groundstation sim
serve`` (``udp://``) and the in-process simulator (``sim://``, lockstep or real time).

Tasks and hand-offs: the camera publishes frames (capture or render thread), perception
estimates on the newest frame (inference thread), the control loop runs at ``CONTROL_HZ`` on
the event loop and changes what the drone's setpoint task sends; nothing waits on anything
but the newest value. Every tick the supervisor (``control/safety.py``) looks at the link,
telemetry, camera, perception, battery, position and clock; what it trips on is answered here
(hold still, land, reconnect, stop) before the error reaches the caller, in one line that
says what happened and what the drone did.
"""
from __future__ import annotations

import asyncio
import contextlib
import math
import os
import signal
import sys
import time
from dataclasses import dataclass, field
from typing import Callable

from .camera import FrameSource
from .channels import Latest
from .control.avoidance import Zones
from .control.flight import Command, FlightConfig, FlightController
from .control.closing import ClosingMemory
from .control.map_obstacles import MapObstacles
from .control.obstacle_grid import ObstacleGrid
from .control.relocalise import Relocaliser
from .control.safety import (CONTINUE, DOWN, ESTOP, HOVER, LAND, RECONNECT, Observed,
                             SafetyConfig, Supervisor, Trip)
from .drone import Drone
from .errors import (ConnectError, GroundstationError, InterruptedFlight, NotAtGoalError,
                     PerceptionError)
from .maps import CorridorMap
from .perception import ObstacleModel, run_obstacle_perception
from .perception.looming import WithLooming
from .perception.parallax import WithParallax, WithSideParallax
from .planner import Route
from .types import Pose, WindowDistances

CONTROL_HZ = 20.0
PROGRESS_EVERY_S = 1.0
# CPython hands the GIL to a waiting thread only every 5 ms by default, so a result that
# reaches the loop while a cflib, capture or simulator thread runs Python waits up to that
# long: a flight hands it over sooner (a little throughput for the frame → setpoint time).
FLIGHT_SWITCH_INTERVAL_S = 0.0005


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
    map_pose: Callable[[Pose], Pose] = lambda pose: pose  # the flight's estimate correction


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
    acted = cmd.acted_on
    if d and acted and any(abs(a - b) >= 0.05 for a, b in zip(acted.as_tuple(), d.as_tuple())):
        # Read 2 m ahead and stopped: a remembered person, a box on the map or the closing
        # memory is nearer there, and the line says so rather than look wrong.
        seen += (f"  acting on L {_fmt_m(acted.left)} C {_fmt_m(acted.centre)} "
                 f"R {_fmt_m(acted.right)} m")
    battery = f"{vbat:.2f} V" if vbat is not None else "battery ?"
    return (f"{t:6.1f} s  leg {p.leg + 1}/{len(route.legs)} {leg.start.id} → {leg.end.id}  "
            f"{max(p.left_on_leg, 0):4.1f} m of leg, {p.left_total:5.1f} m to go  {seen}  "
            f"{cmd.decision.zone:<8} {battery}")


_held: list[int] = []  # SIGTERMs held for the next flight (``hold_sigterm_between_flights``)


def _hold(signum, _frame) -> None:
    if _held:  # a second one: whoever sends it wants the process gone now
        signal.signal(signum, signal.SIG_DFL)
        os.kill(os.getpid(), signum)
    _held.append(signum)


def hold_sigterm_between_flights() -> None:
    """For a process that flies one flight after another (an evaluation's worker): a SIGTERM
    that comes between flights, or while one is being set up, is held instead of killing the
    process, and the next flight takes it as soon as its own handlers are in place (it does
    not take off); a second one ends the process at once. Killed by the first, such a process
    left a recording half-written."""
    signal.signal(signal.SIGTERM, _hold)


@contextlib.contextmanager
def land_on_signals(supervisor: Supervisor, drone: Drone):
    """SIGINT: land (a second one: emergency stop, now). SIGTERM: land. Restored on exit
    (to holding, in a process that holds SIGTERM between flights)."""
    loop = asyncio.get_running_loop()

    def on_sigint():
        supervisor.interrupt()
        if supervisor.interrupts >= 2:
            loop.create_task(drone.emergency_stop())

    holding = signal.getsignal(signal.SIGTERM) is _hold
    installed = []
    for sig, handler in ((signal.SIGINT, on_sigint), (signal.SIGTERM, supervisor.terminate)):
        try:
            loop.add_signal_handler(sig, handler)
            installed.append(sig)
        except (NotImplementedError, RuntimeError, ValueError):
            pass  # not the main thread (tests), or no signals on this platform
    if signal.SIGTERM in installed and _held:
        _held.clear()
        supervisor.terminate()
    try:
        yield
    finally:
        for sig in installed:
            loop.remove_signal_handler(sig)  # back to the default, which kills
        if holding and signal.SIGTERM in installed:
            signal.signal(signal.SIGTERM, _hold)


async def fly_to(drone: Drone, uri: str, camera: FrameSource, model: ObstacleModel,
                 m: CorridorMap, route: Route, *, progress: Callable[[str], None] = print,
                 config: FlightConfig = FlightConfig(), zones: Zones = Zones(),
                 safety: SafetyConfig = SafetyConfig(), connect_timeout: float = 5.0,
                 limit_s: float | None = None, explain_crash: Callable[[], str] | None = None,
                 on_airborne: Callable[[], None] | None = None,
                 recorder=None, ranges: bool = True, hfov_deg: float = 90.0) -> FlightReport:
    """Connect, check, take off, fly ``route`` and land at its end. Returns the report of a
    flight that landed at the goal; raises a GroundstationError (after landing) otherwise.
    ``ranges``, ``hfov_deg``: as :func:`airborne`'s."""
    wall0 = time.monotonic()
    goal = route.legs[-1].end
    start = route.legs[0].start
    heading = math.degrees(math.atan2(route.legs[0].end.xy[1] - start.xy[1],
                                      route.legs[0].end.xy[0] - start.xy[0]))
    limit_s = limit_s if limit_s is not None else time_limit(route, config.cruise)
    learned = not getattr(model, "exact", False)
    if learned:  # the motion witnesses, for a learned model
        for on, witness in ((config.looming, WithLooming), (config.parallax, WithParallax),
                            (config.side_parallax, WithSideParallax)):
            if on:
                model = witness(model)

    # Built on the ground: the map's distance field under it takes a second on a big map.
    grid = ObstacleGrid(m, config.grid_config) if learned and config.grid \
        else None

    async def body(distances, tasks, sup, t_takeoff):
        return await _follow(drone, camera, distances, tasks, m, route, config, zones, sup,
                             progress, t_takeoff, limit_s, model.name, learned, grid)

    async def landed(report: FlightReport, flight_s: float) -> FlightReport:
        report.flight_s = flight_s
        report.wall_s = time.monotonic() - wall0
        final = await _settled_pose(drone)
        final = report.map_pose(final) if final else None
        report.final = final
        report.miss_m = math.dist((final.x, final.y), goal.xy) if final else math.inf
        report.landed_at_goal = report.miss_m <= 0.5
        progress(f"landed {report.miss_m:.2f} m from {goal.id} after {report.flight_s:.1f} s "
                 f"of flight ({report.path_m:.1f} m flown for a {report.route_m:.1f} m route)")
        if not report.landed_at_goal:
            raise NotAtGoalError(f"landed {report.miss_m:.2f} m from {goal.id}, more than "
                                 f"the 0.5 m allowed: the position estimate drifted")
        return report

    return await airborne(drone, uri, camera, model, m, (start.xy[0], start.xy[1], heading),
                          f"{start.id} ({start.xy[0]:.1f}, {start.xy[1]:.1f})", body, landed,
                          progress=progress, safety=safety, connect_timeout=connect_timeout,
                          explain_crash=explain_crash, on_airborne=on_airborne,
                          goal=(goal.id, goal.xy), recorder=recorder, ranges=ranges,
                          hfov_deg=hfov_deg)


@contextlib.contextmanager
def _switch_interval(seconds: float):
    before = sys.getswitchinterval()
    sys.setswitchinterval(seconds)
    try:
        yield
    finally:
        sys.setswitchinterval(before)


async def airborne(drone: Drone, uri: str, camera: FrameSource, model: ObstacleModel,
                   m: CorridorMap, start: tuple[float, float, float], where: str, body, landed,
                   *, progress: Callable[[str], None] = print,
                   safety: SafetyConfig = SafetyConfig(), connect_timeout: float = 5.0,
                   explain_crash: Callable[[], str] | None = None,
                   on_airborne: Callable[[], None] | None = None,
                   goal: tuple[str, tuple[float, float]] | None = None,
                   extra_tasks=(), obstacle_frames: Latest | None = None,
                   recorder=None, tracks: Latest | None = None, ranges: bool = True,
                   hfov_deg: float = 90.0):
    """The frame of every flight: connect, pre-flight checks (estimator reset at ``start`` =
    (x, y, heading°)), camera and obstacle perception, arm, take off to the map's cruise
    height; then ``await body(distances, tasks, supervisor, t_takeoff)``, land, and
    ``await landed(result, flight_s)``. A safety trip in ``body`` is answered (hold, land,
    reconnect, stop) before its one-line error is raised; anything else lands the drone.
    ``extra_tasks``: coroutine factories started with perception (their death ends the
    flight like perception's). ``obstacle_frames``: where the obstacle network takes its
    frames (default the camera's). ``recorder``: a FlightRecorder for the flight's streams
    (with ``tracks``, the people's), from the camera's start to the end. ``ranges``: where
    the drone reports a Multi-ranger deck, its ranges bound a learned model's windows
    (``perception.fusion.WithRanges``; ``hfov_deg``: the camera's field of view)."""
    loop = asyncio.get_running_loop()
    sup = Supervisor(safety, m)
    tasks: list[asyncio.Task] = []
    with land_on_signals(sup, drone), _switch_interval(FLIGHT_SWITCH_INTERVAL_S):
        progress(f"connecting to {uri} …")
        await drone.connect(uri, timeout=connect_timeout)
        try:
            status = await drone.preflight(start=start)
            progress(f"pre-flight ok: battery {status.vbat:.2f} V, Flow deck, estimator reset at "
                     f"{where} facing {start[2]:.0f}°; flying in {drone.mode} mode")
            if ranges and drone.has_multiranger and not model.exact:
                from .perception.fusion import WithRanges
                model = WithRanges(model, drone.telemetry.ranges_channel, hfov_deg)
                progress("Multi-ranger deck: its front, left and right ranges bound the "
                         "obstacle distances")
            watch = getattr(model, "watch_poses", None)  # a duck-typed model may lack it
            if watch is not None:
                watch(drone.telemetry.pose_channel)
            await camera.start()
            distances: Latest[WindowDistances] = Latest("distances")
            tasks.append(asyncio.create_task(
                run_obstacle_perception(obstacle_frames or camera.frames, model, distances),
                name="perception"))
            if recorder is not None:
                recorder.start(camera, drone.telemetry, distances, drone.setpoints, tracks,
                               progress=progress)
            for name, factory in extra_tasks:
                tasks.append(asyncio.create_task(factory(), name=name))
            _raise_if_signalled(sup, "before takeoff: the drone stayed on the ground")
            await drone.arm()
            progress(f"taking off to {m.cruise_height:.1f} m")
            t_takeoff = loop.time()
            await drone.takeoff(m.cruise_height)
            if on_airborne:
                on_airborne()
            try:
                result = await body(distances, tasks, sup, t_takeoff)
            except Trip as trip:
                outcome = await _respond(trip, drone, uri, goal, sup, progress,
                                         connect_timeout, explain_crash)
                err = trip.error(f"{trip.what}: {outcome}")
                if trip.exit_code is not None:
                    err.exit_code = trip.exit_code
                raise err from None
            await drone.land()
            try:
                report = await landed(result, loop.time() - t_takeoff)
            finally:
                _raise_if_signalled(sup, f"during the final landing: landed at "
                                    f"{_where(drone)}")
            return report
        except BaseException as exc:
            for task in tasks:
                task.cancel()
            if drone.airborne and drone.connected and not isinstance(exc, GroundstationError):
                with contextlib.suppress(Exception):
                    progress("landing where it is")
                    await drone.land()
            raise
        finally:
            for task in tasks:
                task.cancel()
            if recorder is not None:
                with contextlib.suppress(Exception):
                    await recorder.stop()
            with contextlib.suppress(Exception):
                await camera.close()
            with contextlib.suppress(Exception):
                await drone.disconnect()


def check_tasks(tasks) -> None:
    """A dead helper task ends the flight with its error."""
    for task in tasks:
        if task.done():
            exc = task.exception()
            what = str(exc) if exc else f"{task.get_name()} stopped"
            raise Trip(PerceptionError if task.get_name() in ("perception", "people")
                       else GroundstationError, what, LAND)


async def _follow(drone, camera, distances, tasks, m, route, config, zones, sup, progress,
                  t_takeoff, limit_s, source, learned, grid) -> FlightReport:
    # The memories check a learned model's readings; exact ones need none.
    loop = asyncio.get_running_loop()
    ctrl = FlightController(route, zones, config,
                            Relocaliser(m, m.cruise_height) if config.relocalise else None,
                            ClosingMemory(m, m.cruise_height, config.closing_config)
                            if learned and config.closing else None,
                            MapObstacles(m, m.cruise_height), grid)
    tm = drone.telemetry
    period = 1.0 / CONTROL_HZ
    next_tick = next_line = loop.time()
    last_xy, path, holding = None, 0.0, ""
    goal = route.legs[-1].end
    checked = aside = 0
    while True:
        now = loop.time()
        check_tasks(tasks)
        raw, status, d = tm.pose_channel.value, tm.status_channel.value, distances.value
        pose = ctrl.map_pose(raw) if raw else None
        if d is not None and distances.version != checked:
            checked = distances.version
            sup.check_estimate(d.as_tuple(), d.source or source)
        left = ctrl.follower.update(pose.x, pose.y).left_total if pose else route.length
        link = tm.link_channel.value
        verdict = sup.check(Observed(
            now, drone.connected, drone.lost_reason, link.quality if link else None, pose,
            status, camera.health(now), d, left, limit_s, now - t_takeoff,
            ctrl.relocaliser.spread(now, sup.cfg.estimate_jump_s) if ctrl.relocaliser else 0.0))
        if verdict == HOVER:
            drone.set_hover(0.0, 0.0, 0.0)
            if sup.holding != holding and not holding:
                progress(f"safety: {sup.holding} — holding still")
            holding = sup.holding
        else:
            if holding:
                progress(f"safety: {holding.split(' for ')[0]} cleared — going on")
                holding = ""
            cmd = ctrl.step(raw, d, now)
            if grid and grid.stood_aside != aside:
                aside = grid.stood_aside
                progress(f"grid: no way on for {grid.cfg.stall_s:.0f} s — it forgets what it "
                         f"held and stands aside for {grid.cfg.resume_m:.1f} m")
            if cmd.arrived:
                drone.set_hover(0.0, 0.0, 0.0)
                return FlightReport(goal.id, False, 0.0, 0.0, pose, math.inf, path, route.length,
                                    map_pose=ctrl.map_pose)
            drone.set_hover(cmd.vx, cmd.vy, cmd.yaw_rate, m.cruise_height)
            if last_xy is not None:
                path += math.dist(last_xy, (pose.x, pose.y))
            last_xy = (pose.x, pose.y)
            if now >= next_line:
                next_line = now + PROGRESS_EVERY_S
                progress(progress_line(now - t_takeoff, cmd, route, d,
                                       status.vbat if status else None, source))
        assert verdict in (CONTINUE, HOVER)
        next_tick += period
        await asyncio.sleep(max(0.0, next_tick - loop.time()))


async def _respond(trip: Trip, drone: Drone, uri: str, goal, sup: Supervisor, progress,
                   connect_timeout, explain_crash) -> str:
    """Do what the trip calls for; returns what the drone did, for the one-line error.
    ``goal``: (name, (x, y)) of a flight's goal, or None."""

    def where() -> str:
        return _where(drone)

    def short() -> str:
        p = drone.telemetry.pose_channel.value
        if p is None or goal is None:
            return ""
        return f", {math.dist((p.x, p.y), goal[1]):.1f} m from {goal[0]}"

    if trip.action == DOWN:
        why = explain_crash() if explain_crash else ""
        progress(f"safety: {trip.what} — the drone is down")
        await drone.stop_sending()
        return f"the drone is down at {where()}" + (f" ({why})" if why else "")
    if trip.action == ESTOP:
        progress(f"safety: {trip.what} — emergency stop, motors off")
        await drone.emergency_stop()
        return f"emergency stop: motors off at {where()}; the drone fell and needs checking"
    if trip.action == RECONNECT:
        return await _reconnect_and_land(trip, drone, uri, sup, progress, connect_timeout,
                                         where, short)
    # LAND
    if not drone.connected:
        return await _reconnect_and_land(trip, drone, uri, sup, progress, connect_timeout,
                                         where, short)
    progress(f"safety: {trip.what} — landing at {where()}")
    with contextlib.suppress(asyncio.CancelledError):
        await drone.land()
    if sup.interrupts >= 2:
        trip.exit_code = 131
        return f"emergency stop during the landing: motors off at {where()}"
    st = await drone.status_now(0.5)
    if st is not None and st.crashed:
        why = explain_crash() if explain_crash else ""
        return f"the landing at {where()} ended in a crash" + (f" ({why})" if why else "")
    return f"landed at {where()}{short()}"


async def _reconnect_and_land(trip, drone, uri, sup, progress, connect_timeout, where, short):
    loop = asyncio.get_running_loop()
    lost_at = loop.time()
    if drone.mode == "onboard":
        progress(f"safety: {trip.what} — the drone is holding its position on its own; "
                 f"reconnecting")
    else:
        progress(f"safety: {trip.what} — without setpoints the firmware levels the drone after "
                 f"0.5 s and stops its motors after 2 s; reconnecting")
    last = drone.telemetry.pose_channel.value
    while loop.time() - lost_at < sup.cfg.reconnect_s:
        try:
            await drone.reconnect(timeout=min(connect_timeout, 2.0))
        except ConnectError:
            await asyncio.sleep(0.5)
            continue
        status = await drone.status_now()
        if status is not None and (status.crashed or status.locked):
            return (f"reconnected after {loop.time() - lost_at:.1f} s to a drone that is down "
                    f"(crashed or locked) near {where()}")
        gone = loop.time() - lost_at
        progress(f"safety: reconnected after {gone:.1f} s — landing")
        await drone.land()
        return f"reconnected after {gone:.1f} s and landed at {where()}{short()}"
    pos = f"({last.x:.2f}, {last.y:.2f})" if last else "its last position"
    if drone.mode == "onboard":
        return (f"no answer for {sup.cfg.reconnect_s:g} s: the drone is hovering on its own at "
                f"{pos} until its battery runs low; get within radio range, or switch it off")
    return (f"no answer for {sup.cfg.reconnect_s:g} s: without setpoints the firmware has "
            f"stopped the motors near {pos}")


def _raise_if_signalled(sup: Supervisor, when: str) -> None:
    """A Ctrl-C or SIGTERM that came where the safety checks of the flight's body do not
    answer it (before takeoff, during the final landing): whoever sent it (a user, an
    evaluation) still means it."""
    if sup.interrupts or sup.terminated:
        what = "terminated (SIGTERM)" if sup.terminated else "interrupted (Ctrl-C)"
        raise InterruptedFlight(f"{what} {when}", 143 if sup.terminated else 130)


def _where(drone: Drone) -> str:
    p = drone.telemetry.pose_channel.value
    return f"({p.x:.2f}, {p.y:.2f})" if p else "(position unknown)"


async def _settled_pose(drone: Drone) -> Pose | None:
    with contextlib.suppress(Exception):
        return await drone.telemetry.pose_channel.next(timeout=1.0)
    return drone.telemetry.pose_channel.value
