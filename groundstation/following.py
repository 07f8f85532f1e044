"""Following a person, as asyncio tasks: camera → (obstacle distances, people: detector →
tracker → heading) → follower → setpoints.

    report = await follow_person(drone, uri, camera, model, people, m, start, duration=60)

The frame of the flight (connect, checks, take-off, safety answers, landing) is the one
``mission.fly_to`` uses (``mission.airborne``); the people perception runs on its own thread
on the newest frame, like the obstacle one. The flight ends after ``duration`` seconds (land
where it is), when the person has been lost for the follower's ``land_after_s`` (land and
raise), or on a safety trip.
"""
from __future__ import annotations

import asyncio
import math
import time
from dataclasses import dataclass, field
from typing import Callable

from .camera import FrameSource
from .channels import Latest
from .control.follow import FOLLOWING, SEARCHING, TRAILING, FollowConfig, PersonFollower
from .control.relocalise import Relocaliser, RelocaliseConfig, corridor_leg
from .control.safety import CONTINUE, HOVER, Observed, SafetyConfig
from .drone import Drone
from .errors import GroundstationError
from .maps import CorridorMap
from .mission import PROGRESS_EVERY_S, airborne, check_tasks
from .perception import ObstacleModel, run_on_newest
from .types import PersonTrack

CONTROL_HZ = 20.0


class PersonLostError(GroundstationError):
    exit_code = 5


@dataclass
class FollowReport:
    flight_s: float = 0.0
    wall_s: float = 0.0
    ticks: int = 0
    in_view_ticks: int = 0  # ticks with a fresh detection of the person
    range_errors: list[float] = field(default_factory=list)  # |range − distance|, estimated
    events: list[tuple[float, str]] = field(default_factory=list)
    # (capture time of the frame a command came from, when the command was set); with the
    # drone's send times these give frame → setpoint latencies (`bench pipeline`)
    caused: list[tuple[float, float]] = field(default_factory=list)
    send_times: list[float] = field(default_factory=list)
    wall_fixes: int = 0  # readings of the side walls the position estimate was corrected by

    def latencies_s(self, arrivals: dict | None = None) -> list[float]:
        """Frame → the first setpoint sent after the command it caused: from the frame's
        capture time, or with ``arrivals`` (capture time → when the frame was ready) from
        when it reached the ground station."""
        import bisect
        out = []
        for frame_t, set_t in self.caused:
            i = bisect.bisect_left(self.send_times, set_t)
            if i < len(self.send_times):
                out.append(self.send_times[i] - (arrivals or {}).get(frame_t, frame_t))
        return out

    @property
    def in_view(self) -> float:
        return self.in_view_ticks / self.ticks if self.ticks else 0.0

    @property
    def distance_error_m(self) -> float | None:
        return sum(self.range_errors) / len(self.range_errors) if self.range_errors else None


async def run_person_perception(frames, perception, out: Latest,
                                then: Latest | None = None) -> None:
    """The people pipeline on each newest frame, on its own thread; publishes a PersonTrack
    (or None while nobody is tracked) stamped with the frame's capture time, then hands the
    frame on to ``then``."""
    await run_on_newest(frames, perception, out, "people", then)


def status_line(t: float, cmd, track: PersonTrack | None, source: str, pose=None) -> str:
    at = f"at ({pose.x:5.2f}, {pose.y:5.2f}) " if pose is not None else ""
    return at + _status(t, cmd, track, source)


def _status(t: float, cmd, track: PersonTrack | None, source: str) -> str:
    if cmd.state == SEARCHING:
        return (f"{t:6.1f} s  searching: person out of sight for {cmd.lost_s:4.1f} s, "
                f"yawing {cmd.yaw_rate:+.0f}°/s")
    if cmd.state == TRAILING:
        return (f"{t:6.1f} s  person out of sight for {cmd.lost_s:4.1f} s: flying on to where "
                f"they were last seen (vx {cmd.vx:+.2f} m/s, yaw {cmd.yaw_rate:+4.0f}°/s)")
    rng = f"{cmd.range_m:4.1f} m" if cmd.range_m is not None else "  ? m"
    head = f"heading {math.degrees(track.heading):+4.0f}°" if track and track.heading is not None \
        else "heading ?"
    box = "box " + ",".join(f"{v:.0f}" for v in track.box) + " " if track else ""
    return (f"{t:6.1f} s  following #{track.id if track else '?'}: {rng} away, {box}bearing "
            f"{math.degrees(track.bearing) if track else 0:+4.0f}°, {head}  →  vx {cmd.vx:+.2f} "
            f"vy {cmd.vy:+.2f} m/s, yaw {cmd.yaw_rate:+4.0f}°/s  ({source})")


async def follow_person(drone: Drone, uri: str, camera: FrameSource, model: ObstacleModel,
                        people, m: CorridorMap, start: tuple[float, float, float], *,
                        duration: float = 60.0, config: FollowConfig = FollowConfig(),
                        progress: Callable[[str], None] = print,
                        safety: SafetyConfig = SafetyConfig(), connect_timeout: float = 5.0,
                        explain_crash: Callable[[], str] | None = None,
                        on_airborne: Callable[[], None] | None = None,
                        recorder=None, ranges: bool = True,
                        hfov_deg: float = 90.0, relocalise: bool = False) -> FollowReport:
    """Take off at ``start`` (x, y, heading°), follow the person ``people`` tracks for
    ``duration`` seconds, land. Raises PersonLostError (after landing) when the person stays
    out of sight for the follower's ``land_after_s``. ``ranges``, ``hfov_deg``: as
    ``mission.airborne``'s (a Multi-ranger deck's ranges bound the obstacle distances).
    ``relocalise``: where a Multi-ranger deck's ranges are used, correct the Flow deck's
    drifting estimate on the corridors' side walls, as the mission flight does
    (``control/relocalise.py``): the follower keeps off the map's walls by that estimate.
    Off by default: over the 136 walks it fixed a collision the drift caused and lost three
    walks elsewhere (docs/results-heading.md, thirty-eighth session)."""
    wall0 = time.monotonic()
    # The map's distance field (up to a second to build) before the flight, not in a step.
    await asyncio.to_thread(m.wall_distance, *m.start.xy)
    tracks: Latest[PersonTrack | None] = Latest("people")
    # The obstacle network reads each frame after the people pipeline has: on 2 cores the two
    # networks side by side slowed the detector, whose track is what the setpoint waits for
    # (``bench pipeline``); walls are slow, and 4 ms later does not matter to them.
    tracked: Latest = Latest("frames the people pipeline is done with")
    report = FollowReport()

    async def body(distances, tasks, sup, t_takeoff):
        loop = asyncio.get_running_loop()
        follower = PersonFollower(config, free=lambda x, y: m.is_free(x, y, margin=0.25),
                                  clearance=m.clearance, clearances=m.clearances,
                                  frees=lambda xs, ys: m.clearances(xs, ys) >= 0.25,
                                  floor_clearance=m.wall_distance)
        # With the deck only: its side ranges bound the side windows, and the fixes pulled the
        # estimate toward the truth; on NSIDORA's side windows alone, the person in them, they
        # pushed it away (office walk 101: 0.18 → 0.13 m off on average with the deck,
        # 0.18 → 0.20 m without).
        reloc = Relocaliser(m, m.cruise_height, RelocaliseConfig(hfov_deg=hfov_deg)) \
            if relocalise and ranges and drone.has_multiranger else None
        if reloc is not None:
            progress("the corridors' side walls the Multi-ranger deck reads correct the "
                     "position estimate")
        tm = drone.telemetry
        period = 1.0 / CONTROL_HZ
        next_tick = next_line = loop.time()
        holding, last_frame = "", None
        while loop.time() - t_takeoff < duration:
            now = loop.time()
            tick = now >= next_tick - 1e-9  # else woken by a new person track
            if tick:
                next_tick += period
            check_tasks(tasks)
            pose, status, d = tm.pose_channel.value, tm.status_channel.value, distances.value
            if reloc is not None and pose is not None:
                # The person stands in the middle of the picture, in both side windows: only
                # walls nearer than them are read.
                here = reloc.correct(pose)
                reloc.update(pose, d, corridor_leg(m, here.x, here.y, math.radians(here.yaw)),
                             follower.range if follower.range is not None else math.inf)
                pose = reloc.correct(pose)
                report.wall_fixes = reloc.side_fixes
            link = tm.link_channel.value
            verdict = sup.check(Observed(
                now, drone.connected, drone.lost_reason, link.quality if link else None, pose,
                status, camera.health(now), d, math.inf, math.inf, now - t_takeoff,
                reloc.spread(now, sup.cfg.estimate_jump_s) if reloc is not None else 0.0))
            track = tracks.value
            if track is not None and now - track.t > 1.0:
                track = None
            if verdict == HOVER:
                drone.set_hover(0.0, 0.0, 0.0, m.cruise_height)
                if sup.holding != holding and not holding:
                    progress(f"safety: {sup.holding} — holding still")
                holding = sup.holding
            else:
                assert verdict == CONTINUE
                holding = ""
                cmd = follower.step(pose, track, d, now)
                drone.set_hover(cmd.vx, cmd.vy, cmd.yaw_rate, m.cruise_height)
                if track is not None and track.seen and track.t != last_frame:
                    last_frame = track.t
                    report.caused.append((track.t, loop.time()))
                if tick:
                    report.ticks += 1
                    if cmd.state == FOLLOWING and track is not None and track.seen:
                        report.in_view_ticks += 1
                        if cmd.range_m is not None:
                            report.range_errors.append(abs(cmd.range_m - config.distance))
                if cmd.state != FOLLOWING and cmd.lost_s > config.land_after_s:
                    raise _Lost(cmd.lost_s, follower.range is not None)
                if now >= next_line:
                    next_line = now + PROGRESS_EVERY_S
                    progress(status_line(now - t_takeoff, cmd, track, people.name, pose))
            # Event-driven: a new person track is acted on at once, not at the next tick.
            seen = tracks.version
            try:  # (wait_for's extra task is part of every follow flight's timing: kept)
                await asyncio.wait_for(tracks.next(seen), max(0.0, next_tick - loop.time()))
            except asyncio.TimeoutError:
                pass
        report.send_times = list(drone.send_times)
        return report

    async def landed(rep: FollowReport, flight_s: float) -> FollowReport:
        rep.flight_s, rep.wall_s = flight_s, time.monotonic() - wall0
        err = rep.distance_error_m
        progress(f"landed after {flight_s:.1f} s: the person was detected in "
                 f"{100 * rep.in_view:.0f} % of the control ticks, mean range error (as "
                 f"estimated) " + (f"{err:.2f} m" if err is not None else "n/a")
                 + (f"; position estimate corrected on {rep.wall_fixes} frames of the walls"
                    if rep.wall_fixes else ""))
        return rep

    class _Lost(Exception):
        def __init__(self, s, seen):
            self.s, self.seen = s, seen

    async def guarded(distances, tasks, sup, t_takeoff):
        try:
            return await body(distances, tasks, sup, t_takeoff)
        except _Lost as lost:
            what = (f"lost sight of the person for {lost.s:.0f} s" if lost.seen
                    else f"saw nobody in {lost.s:.0f} s")
            progress(f"{what}: landing")
            await drone.land()
            raise PersonLostError(f"{what}: landed where it was searching; stand in front of "
                                  f"the camera, 1.5-4 m away, before take-off") from None

    return await airborne(
        drone, uri, camera, model, m, start, f"({start[0]:.1f}, {start[1]:.1f})", guarded,
        landed, progress=progress, safety=safety, connect_timeout=connect_timeout,
        explain_crash=explain_crash, on_airborne=on_airborne,
        obstacle_frames=tracked, recorder=recorder, tracks=tracks, ranges=ranges,
        hfov_deg=hfov_deg,
        extra_tasks=[("people", lambda: run_person_perception(camera.frames, people, tracks,
                                                              tracked))])
