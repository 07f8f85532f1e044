"""How late the FPV picture reaches the ground station, measured from the drone's own turns.

A 5.8 GHz receiver on USB digitises, buffers and sends each picture; OpenCV's read returns it
50–150 ms after the camera saw it. The flight stamps frames with when the picture was taken
(``--camera-latency``), so that what a frame shows is set against where the drone was then.
This measures that latency on the drone itself: while the drone turns (hovering, yawing to
a mix of three sines; or turned by hand), the gyro's turn rate comes over the radio with the
firmware's timestamps, and the picture's turn rate is the horizontal shift between frames
(OpenCV's phase correlation) over the focal length. The picture's rate is the gyro's, late:
the lag that best lines them up (normalised cross-correlation, refined between samples) is
the latency. The radio adds its own few milliseconds to the gyro's side, which the clock
offset taken as the least (arrival − firmware time) removes to within the link's jitter.

    result = await measure(drone, uri, camera, model, m, start, fly=True)
    print(result.latency_s)
"""
from __future__ import annotations

import asyncio
import math
from dataclasses import dataclass

import cv2
import numpy as np

from .errors import CameraError
from .types import Pose

WIDTH = 256  # pictures are shifted at this width (the FPV frame's; larger ones are shrunk)
MAX_LAG_S = 0.4  # no receiver worth flying with is later than this
MIN_LAG_S = -0.05  # below zero only to see a clock error, not to be clamped at zero
GRID_S = 0.0025  # both rates are resampled on this grid before they are lined up
MIN_CORRELATION = 0.8  # below it, the picture did not follow the turns well enough to tell
MIN_TURN_RAD_S = 0.15  # the turns' RMS rate needed (about 9°/s; on-board segments smooth
# the wiggle to ~16°/s RMS, a hand turns faster)
# The turn rate flown, deg/s: three sines whose sum never repeats within a lag's range.
WIGGLE = ((45.0, 0.35, 0.0), (30.0, 0.8, 1.0), (20.0, 1.45, 2.0))  # amplitude, Hz, phase


def wiggle(t: float) -> float:
    """The yaw rate (deg/s) to fly ``t`` seconds into the measurement."""
    return sum(a * math.sin(2 * math.pi * f * t + p) for a, f, p in WIGGLE)


@dataclass(frozen=True)
class Latency:
    latency_s: float  # the picture's delay behind the gyro
    correlation: float  # how well the delayed gyro explains the picture (1 = exactly)
    kept: float  # the share of the frame-to-frame shifts that agreed with the gyro
    segments_s: tuple[float, ...]  # the same measured on each third of the recording
    frames: int
    turn_rad_s: float  # RMS turn rate during the measurement

    def summary(self) -> str:
        lo, hi = min(self.segments_s), max(self.segments_s)
        return (f"camera latency {1000 * self.latency_s:.0f} ms (thirds of the recording: "
                f"{1000 * lo:.0f}–{1000 * hi:.0f} ms; correlation {self.correlation:.2f} on "
                f"{100 * self.kept:.0f} % of {self.frames} frames, turning at "
                f"{math.degrees(self.turn_rad_s):.0f}°/s RMS)")


def picture_turn_rates(frames: list[tuple[float, np.ndarray]], hfov_deg: float
                       ) -> tuple[np.ndarray, np.ndarray]:
    """(times, rad/s): how fast the picture turns between consecutive frames (``(t, BGR)``,
    counter-clockwise positive as the drone's yaw), each at the middle of its two frames;
    ``hfov_deg``: the camera's horizontal field of view."""
    times, rates = [], []
    prev = None
    window = None
    for t, image in frames:
        scale = min(1.0, WIDTH / image.shape[1])
        focal_px = image.shape[1] / 2 / math.tan(math.radians(hfov_deg) / 2)
        grey = cv2.cvtColor(image, cv2.COLOR_BGR2GRAY)
        if scale < 1.0:
            grey = cv2.resize(grey, None, fx=scale, fy=scale, interpolation=cv2.INTER_AREA)
        grey = grey.astype(np.float32)
        if window is None:
            window = cv2.createHanningWindow(grey.shape[::-1], cv2.CV_32F)
        if prev is not None and t > prev[0]:
            (dx, _dy), _response = cv2.phaseCorrelate(prev[1], grey, window)
            # Turning left (yaw up) sweeps the scene to the right: +dx.
            times.append(0.5 * (t + prev[0]))
            rates.append(math.atan2(dx, focal_px * scale) / (t - prev[0]))
        prev = (t, grey)
    return np.asarray(times), np.asarray(rates)


def gyro_turn_rates(poses: list[Pose]) -> tuple[np.ndarray, np.ndarray]:
    """(times, rad/s) from the logged yaw, on the ground station's clock by the firmware's
    timestamps (offset by the least arrival − firmware time: the link's fastest delivery)."""
    fw = np.asarray([p.fw_ms for p in poses], np.float64)
    fw += np.concatenate([[0], np.cumsum(np.diff(fw) < 0)]) * float(1 << 24)  # 24-bit wrap
    arrived = np.asarray([p.t for p in poses])
    t = fw / 1000.0 + np.min(arrived - fw / 1000.0)
    yaw = np.unwrap(np.radians([p.yaw for p in poses]))
    keep = np.diff(t) > 0
    return 0.5 * (t[1:] + t[:-1])[keep], (np.diff(yaw)[keep] / np.diff(t)[keep])


def best_lag(gyro: tuple[np.ndarray, np.ndarray], picture: tuple[np.ndarray, np.ndarray],
             max_lag: float = MAX_LAG_S, min_lag: float = MIN_LAG_S) -> tuple[float, float, int]:
    """(lag s, correlation, shifts kept): the delay by which the gyro's rate best matches the
    picture's.
    Shifts the phase correlation got wrong (a plain wall, a torn frame, a person crossing)
    are left out: those far off the best-lagged gyro (3 robust σ), and the lag found again."""
    tg, rg = gyro
    tp, rp = picture
    keep = np.ones(len(tp), bool)
    for _ in range(3):
        lag, score = _lag(tg, rg, tp[keep], rp[keep], min_lag, max_lag)
        residual = rp - np.interp(tp - lag, tg, rg)
        spread = 1.4826 * np.median(np.abs(residual[keep] - np.median(residual[keep])))
        keep = np.abs(residual) <= max(3 * spread, 0.05)
    return lag, score, int(keep.sum())


def _lag(tg, rg, tp, rp, min_lag, max_lag) -> tuple[float, float]:
    start, end = max(tp[0], tg[0] + max_lag), min(tp[-1], tg[-1] + min_lag)
    if end - start < 1.0:
        raise ValueError("under a second of turning seen by both the gyro and the camera")
    grid = np.arange(start, end, GRID_S)
    seen = np.interp(grid, tp, rp)
    seen = (seen - seen.mean()) / (seen.std() + 1e-12)
    lags = np.arange(min_lag, max_lag + GRID_S / 2, GRID_S)
    scores = np.empty(len(lags))
    for i, lag in enumerate(lags):
        g = np.interp(grid - lag, tg, rg)
        scores[i] = float(np.mean(seen * (g - g.mean()) / (g.std() + 1e-12)))
    k = int(np.argmax(scores))
    lag = lags[k]
    if 0 < k < len(lags) - 1:  # the parabola through the peak and its neighbours
        a, b, c = scores[k - 1], scores[k], scores[k + 1]
        if a - 2 * b + c < 0:
            lag += 0.5 * GRID_S * (a - c) / (a - 2 * b + c)
    return float(lag), float(scores[k])


def estimate(poses: list[Pose], frames: list[tuple[float, np.ndarray]], hfov_deg: float = 90.0
             ) -> Latency:
    """The latency from a recording of turns; CameraError when it cannot be told, saying why."""
    if len(frames) < 30 or len(poses) < 30:
        raise CameraError(f"too short a recording ({len(frames)} frames, {len(poses)} poses): "
                          f"measure for 10 s or more")
    gyro = gyro_turn_rates(poses)
    picture = picture_turn_rates(frames, hfov_deg)
    turn = float(np.sqrt(np.mean(gyro[1] ** 2)))
    if turn < MIN_TURN_RAD_S:
        raise CameraError(f"the drone hardly turned ({math.degrees(turn):.0f}°/s RMS, "
                          f"{math.degrees(MIN_TURN_RAD_S):.0f} needed): turn it left and right, "
                          f"about a quarter turn each way, once a second")
    try:
        lag, corr, kept = best_lag(gyro, picture)
        third = (picture[0][-1] - picture[0][0]) / 3
        parts = []
        for k in range(3):
            lo, hi = picture[0][0] + k * third, picture[0][0] + (k + 1) * third + MAX_LAG_S
            sel = (picture[0] >= lo) & (picture[0] <= hi)
            parts.append(best_lag(gyro, (picture[0][sel], picture[1][sel]))[0])
    except ValueError as exc:
        raise CameraError(f"{exc}: measure for 10 s or more, turning all the while") from None
    if corr < MIN_CORRELATION or kept < 0.5 * len(picture[0]):
        raise CameraError(f"the picture did not follow the turns (correlation {corr:.2f} on "
                          f"{100 * kept / len(picture[0]):.0f} % of the frames; "
                          f"{MIN_CORRELATION} on half needed): point the camera at a lit, textured "
                          f"scene a metre or more away, and check --fov")
    return Latency(lag, corr, kept / len(picture[0]), tuple(parts), len(frames), turn)


async def record(drone, camera, seconds: float, turn: bool = False,
                 height: float | None = None, check=None
                 ) -> tuple[list[Pose], list[tuple[float, np.ndarray]]]:
    """``seconds`` of poses and frames; ``turn``: fly the wiggle (the drone is airborne and
    streaming) — ``check()`` is asked each tick whether to hold still instead (safety)."""
    loop = asyncio.get_running_loop()
    poses: list[Pose] = []
    frames: list[tuple[float, np.ndarray]] = []

    async def keep_poses():
        async for pose in drone.telemetry.pose_channel:
            poses.append(pose)

    async def keep_frames():
        async for frame in camera.frames:
            frames.append((frame.t, frame.image))

    tasks = [asyncio.create_task(keep_poses()), asyncio.create_task(keep_frames())]
    try:
        t0 = loop.time()
        while (now := loop.time()) - t0 < seconds:
            if turn:
                hold = check() if check else False
                drone.set_hover(0.0, 0.0, 0.0 if hold else wiggle(now - t0), height)
            await asyncio.sleep(0.02)
        if turn:
            drone.set_hover(0.0, 0.0, 0.0, height)
    finally:
        for task in tasks:
            task.cancel()
    return poses, frames


async def measure(drone, uri: str, camera, model, m, start: tuple[float, float, float], *,
                  hfov_deg: float = 90.0, fly: bool = True, seconds: float = 12.0,
                  progress=print, safety=None, connect_timeout: float = 5.0) -> Latency:
    """Measure on ``drone`` at ``uri``: ``fly`` takes off at ``start`` (x, y, heading°) on map
    ``m`` and turns in place at its cruise height, with ``model`` watching for obstacles and
    the safety supervisor as in every flight; otherwise the drone stays down and a person
    turns it by hand. The camera must be stamped as it reads (no latency given)."""
    from .control.safety import HOVER, Observed, SafetyConfig
    from .mission import airborne, check_tasks

    if not fly:
        progress(f"connecting to {uri} …")
        await drone.connect(uri, timeout=connect_timeout)
        try:
            await camera.start()
            progress(f"recording {seconds:.0f} s: turn the drone left and right by hand, about "
                     f"a quarter turn each way, once a second, camera facing the room")
            poses, frames = await record(drone, camera, seconds)
        finally:
            await camera.close()
            await drone.disconnect()
        return estimate(poses, frames, hfov_deg)

    async def body(distances, tasks, sup, t_takeoff):
        loop = asyncio.get_running_loop()
        tm = drone.telemetry

        def hold() -> bool:
            check_tasks(tasks)
            now, link = loop.time(), tm.link_channel.value
            return sup.check(Observed(
                now, drone.connected, drone.lost_reason, link.quality if link else None,
                tm.pose_channel.value, tm.status_channel.value, camera.health(now),
                distances.value, math.inf, math.inf, now - t_takeoff)) == HOVER

        progress(f"turning in place for {seconds:.0f} s")
        return await record(drone, camera, seconds, turn=True, height=m.cruise_height,
                            check=hold)

    async def landed(recorded, flight_s: float) -> Latency:
        progress(f"landed after {flight_s:.1f} s; lining up the gyro and the picture")
        return estimate(*recorded, hfov_deg)

    return await airborne(drone, uri, camera, model, m, start,
                          f"({start[0]:.1f}, {start[1]:.1f})", body, landed,
                          progress=progress, safety=safety or SafetyConfig(),
                          connect_timeout=connect_timeout)
