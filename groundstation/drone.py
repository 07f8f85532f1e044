"""An asyncio Crazyflie on top of cflib, shaped like MAVSDK-Python's ``System``::

    drone = Drone()
    await drone.connect("radio://0/80/2M/E7E7E7E7E7", timeout=5)
    await drone.preflight(start=(0.0, 0.0, 0.0))
    await drone.takeoff(1.0)
    drone.set_hover(vx=0.3, yaw_rate=0, z=1.0)        # the 50 Hz stream now sends this
    async for pose in drone.telemetry.pose(): ...
    await drone.land()
    await drone.disconnect()

The same class flies ``radio://``, ``udp://`` (CrazySim, ``groundstation sim serve``) and
``sim://`` (in-process simulator) URIs. cflib calls back from its own threads; every value is
handed to the event loop with ``call_soon_threadsafe`` and stamped with the loop's clock.

Flight modes, and why (``docs/safety.md`` has the whole study): take-off and landing use the
on-board high-level commander. Cruising has two modes, both driven by :meth:`set_hover`:

- ``onboard`` (the default): every 100 ms a short *linear* ``go_to`` (0.3 s long) from where
  the on-board planner is now to where the commanded velocity leads. The firmware flies each
  segment on its own at constant speed and holds its end: if the link drops, the drone stops
  within 0.3 s (under 0.2 m at cruise speed) and hovers there instead of falling.
- ``stream``: hover setpoints at ``rate_hz``, guarded by the firmware's commander watchdog
  (level after 500 ms without one, motors off after 2 s): a dropped link brings the drone
  down. Kept for comparison and for firmware without linear ``go_to`` (protocol < 8).

Before handing back to the high-level commander the stream sends notify-setpoint-stop, as the
firmware requires. Motors are never cut while airborne except by :meth:`emergency_stop`.
"""
from __future__ import annotations

import asyncio
import collections
import contextlib
import logging
import math
import os
import threading
import time

from cflib.crazyflie import Crazyflie
from cflib.crazyflie.log import LogConfig

from .channels import Latest
from .errors import ConnectError, FlightError, PreflightError
from .sim import clock
from .sim.link import install as install_sim_driver
from .types import HoverSetpoint, LinkQuality, Pose, Ranges, Status

log = logging.getLogger(__name__)

DEFAULT_RATE_HZ = 50.0
ONBOARD_HZ = 10.0  # on-board segments sent per second
ONBOARD_SEGMENT_S = 0.3  # each segment's duration: how far the drone coasts if the link drops
REANCHOR_M = 0.3  # re-plan from the estimate if the planner drifted this far from it
MODES = ("onboard", "stream")
MIN_VBAT = 3.6  # V under no load: below this a Crazyflie 2.1 has under a minute of hover left


def _toc_cache_dir() -> str | None:
    """Where cflib caches TOCs between connections (keyed by their CRC)."""
    base = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
    path = os.path.join(base, "groundstation", "toc")
    try:
        os.makedirs(path, exist_ok=True)
        return path
    except OSError:
        return None


def scan(address: int | None = None) -> tuple[list[tuple[str, str]], bool]:
    """The Crazyflies cflib can reach: a Crazyradio's channels (at ``address``, default
    E7E7E7E7E7), USB, and UDP peers on 127.0.0.1:19850 onwards (``sim serve``, CrazySim).
    Returns ([(uri, what cflib says about it)], whether a Crazyradio was found)."""
    import io

    import cflib.crtp

    cflib.crtp.init_drivers()
    said = io.StringIO()
    with contextlib.redirect_stdout(said):  # cflib prints its "no dongle" to stdout
        found = cflib.crtp.scan_interfaces(address)
    return [(uri, info) for uri, info in found], "Cannot find a Crazyradio" not in said.getvalue()


def usb_backend():
    """pyusb's libusb backend as cflib finds it (the libusb that ships in ``libusb-package``,
    else the system's), or None."""
    try:
        import libusb_package
        backend = libusb_package.get_libusb1_backend()
    except ImportError:
        backend = None
    if backend is None:
        import usb.backend.libusb1
        backend = usb.backend.libusb1.get_backend()
    return backend


def usb_problem() -> str | None:
    """Why no Crazyradio can be seen on USB whatever is plugged in, or None."""
    try:
        if usb_backend() is None:
            return "pyusb finds no libusb: install libusb-1.0 (Debian: libusb-1.0-0)"
    except ImportError:
        return "pyusb is missing: reinstall cflib (`python3 -m pip install -e .`)"
    return None


def _first_line(msg: str) -> str:
    return (msg or "unknown error").strip().splitlines()[0]


class Telemetry:
    """Latest-value streams of what the drone reports."""

    def __init__(self):
        self.pose_channel: Latest[Pose] = Latest("pose")
        self.status_channel: Latest[Status] = Latest("status")
        self.ranges_channel: Latest[Ranges] = Latest("ranges")
        self.link_channel: Latest[LinkQuality] = Latest("link")

    def pose(self):
        return self.pose_channel.__aiter__()

    def status(self):
        return self.status_channel.__aiter__()

    def battery(self):
        return self.status_channel.__aiter__()

    def ranges(self):
        return self.ranges_channel.__aiter__()

    def link(self):
        return self.link_channel.__aiter__()


async def _reply(fut: asyncio.Future, timeout: float):
    """``await fut`` (resolved from cflib's threads), or TimeoutError after ``timeout`` wall
    seconds: asyncio's own timers stand still while a simulated clock is held."""
    loop = asyncio.get_running_loop()

    def expire():
        if not fut.done():
            fut.set_exception(TimeoutError())

    def on_timer():
        with contextlib.suppress(RuntimeError):
            loop.call_soon_threadsafe(expire)

    timer = threading.Timer(timeout, on_timer)
    timer.daemon = True
    timer.start()
    try:
        return await fut
    finally:
        timer.cancel()


class Drone:
    """One Crazyflie. ``rate_hz``: setpoint stream rate; ``telemetry_hz``: pose log rate."""

    def __init__(self, rate_hz: float = DEFAULT_RATE_HZ, telemetry_hz: float = 50.0,
                 mode: str = "onboard"):
        if not 1.0 <= rate_hz <= 500.0:
            raise ValueError("rate_hz must be between 1 and 500")
        if mode not in MODES:
            raise ValueError(f"mode must be one of {', '.join(MODES)}")
        self.mode = mode
        self.rate_hz = rate_hz
        self.telemetry_hz = telemetry_hz
        self.telemetry = Telemetry()
        self.uri = ""
        self.cf: Crazyflie | None = None
        self.params: dict[str, str] = {}
        self.connect_time_s: float | None = None
        self.send_times: collections.deque[float] = collections.deque(maxlen=100_000)
        self.airborne = False
        self.bad_telemetry = 0  # log packets dropped for non-finite values
        self._hover = HoverSetpoint(0.0)
        self.setpoints: Latest[HoverSetpoint] = Latest("setpoints")  # each change, for records
        self._changed: asyncio.Event | None = None  # set_hover → the stream sends at once
        self._stream_task: asyncio.Task | None = None
        self._loop: asyncio.AbstractEventLoop | None = None
        self._lost: asyncio.Event | None = None
        self.lost_reason = ""
        self._log_configs: list[LogConfig] = []
        self._quality: float | None = None
        self._latency: float | None = None

    # ------------------------------------------------------------------ connection
    async def connect(self, uri: str, timeout: float = 5.0) -> None:
        """Open the link and download the TOCs and parameters, or raise ConnectError within
        ``timeout`` seconds (cflib alone would wait for ever)."""
        # On the simulated clock the handshake takes no simulated time (its replies are
        # synchronous), so every dry run takes off at the same instant.
        await self._open(uri, timeout, clock.held)

    async def _open(self, uri: str, timeout: float, pace) -> None:
        install_sim_driver()
        loop = self._loop = asyncio.get_running_loop()
        self._lost = asyncio.Event()
        self.uri = uri
        cf = self.cf = Crazyflie(rw_cache=_toc_cache_dir())
        done: asyncio.Future = loop.create_future()

        def resolve(exc: Exception | None) -> None:
            if not done.done():
                done.set_exception(exc) if exc else done.set_result(None)

        def threadsafe(fn, *args):
            with contextlib.suppress(RuntimeError):
                loop.call_soon_threadsafe(fn, *args)

        cf.fully_connected.add_callback(lambda _uri: threadsafe(resolve, None))
        cf.connection_failed.add_callback(
            lambda _uri, msg: threadsafe(resolve, ConnectError(
                f"cannot connect to {uri}: {_first_line(msg)}")))
        cf.connection_lost.add_callback(lambda _uri, msg: threadsafe(self._on_lost, msg))
        cf.link_statistics.link_quality_updated.add_callback(
            lambda q: threadsafe(self._on_link_stat, q, None))
        cf.link_statistics.latency_updated.add_callback(
            lambda ms: threadsafe(self._on_link_stat, None, ms))
        started = time.monotonic()
        with pace():
            cf.open_link(uri)
            try:
                await _reply(done, timeout)
            except TimeoutError:
                await self._close_link()
                raise ConnectError(
                    f"no answer from {uri} within {timeout:g} s: check that the Crazyflie is on, "
                    f"the Crazyradio is plugged in and the URI's channel and address match") from None
            except ConnectError:
                await self._close_link()
                raise
            self.connect_time_s = time.monotonic() - started
            self.params = {f"{g}.{n}": v for g, names in cf.param.values.items()
                           for n, v in names.items()}
            self._start_logging()
        log.info("connected to %s in %.3f s", uri, self.connect_time_s)

    @property
    def has_multiranger(self) -> bool:
        """The connected drone reports a Multi-ranger deck (its ranges are then logged)."""
        return self.params.get("deck.bcMultiranger") == "1"

    @property
    def connected(self) -> bool:
        return (self.cf is not None and self.cf.link is not None and self._lost is not None
                and not self._lost.is_set())

    def _on_lost(self, msg: str) -> None:
        self.lost_reason = _first_line(msg)
        self._lost.set()
        self.telemetry.link_channel.publish(LinkQuality(self._loop.time(), 0.0, None, False,
                                                        self.lost_reason))

    def _on_link_stat(self, quality, latency_ms) -> None:
        if quality is not None:
            self._quality = float(quality)
        if latency_ms is not None:
            self._latency = float(latency_ms)
        self.telemetry.link_channel.publish(
            LinkQuality(self._loop.time(), self._quality, self._latency))

    async def link_lost(self) -> str:
        """Wait until the link drops; returns cflib's reason."""
        await self._lost.wait()
        return self.lost_reason

    def _start_logging(self) -> None:
        cf, loop, tm = self.cf, self._loop, self.telemetry
        period = max(10, int(round(1000.0 / self.telemetry_hz / 10.0)) * 10)

        def block(name, period_ms, variables, make):
            conf = LogConfig(name=name, period_in_ms=period_ms)
            for var, typ in variables:
                conf.add_variable(var, typ)

            def on_data(ts, data, _conf):
                # Garbage in a log packet (a NaN, an infinity) never reaches the flight.
                if not all(math.isfinite(v) for v in data.values()):
                    self.bad_telemetry += 1
                    return
                with contextlib.suppress(RuntimeError):
                    loop.call_soon_threadsafe(lambda: make(loop.time(), ts, data))
            conf.data_received_cb.add_callback(on_data)
            cf.log.add_config(conf)
            conf.start()
            self._log_configs.append(conf)

        block("pose", period, [("stateEstimate.x", "float"), ("stateEstimate.y", "float"),
                               ("stateEstimate.z", "float"), ("stateEstimate.yaw", "float"),
                               ("stateEstimate.vx", "float"), ("stateEstimate.vy", "float")],
              lambda t, ts, d: tm.pose_channel.publish(Pose(
                  t, d["stateEstimate.x"], d["stateEstimate.y"], d["stateEstimate.z"],
                  d["stateEstimate.yaw"], d["stateEstimate.vx"], d["stateEstimate.vy"], ts)))
        block("status", 100, [("pm.vbat", "float"), ("pm.state", "int8_t"),
                              ("pm.batteryLevel", "uint8_t"), ("supervisor.info", "uint16_t"),
                              ("range.zrange", "uint16_t")],
              lambda t, ts, d: tm.status_channel.publish(Status(
                  t, d["pm.vbat"], d["pm.state"], d["pm.batteryLevel"], d["supervisor.info"],
                  d["range.zrange"] / 1000.0, ts)))
        if self.has_multiranger:
            def rng(v):
                return None if v >= 4000 or v == 0 else v / 1000.0
            names = ("front", "back", "left", "right", "up")
            block("ranges", 50, [(f"range.{n}", "uint16_t") for n in names],
                  lambda t, ts, d: tm.ranges_channel.publish(Ranges(
                      t, *(rng(d[f"range.{n}"]) for n in names), ts)))

    # ------------------------------------------------------------------ parameters
    async def set_param(self, name: str, value, timeout: float = 2.0) -> str:
        """Write a parameter and wait for the drone's echo; returns the value it reports."""
        if name not in self.params:
            raise KeyError(f"{name} is not a parameter of this Crazyflie")
        loop = self._loop
        got: asyncio.Future = loop.create_future()
        group, pname = name.split(".", 1)

        def on_update(_name, value_s):
            with contextlib.suppress(RuntimeError):
                loop.call_soon_threadsafe(lambda: got.done() or got.set_result(value_s))
        self.cf.param.add_update_callback(group=group, name=pname, cb=on_update)
        try:
            # cflib sends it from its parameter thread: the simulated clock waits for the echo.
            with clock.held():
                self.cf.param.set_value(name, value)
                value_s = await _reply(got, timeout)
        except TimeoutError:
            raise ConnectError(f"no answer writing {name}: the link is not responding") from None
        finally:
            self.cf.param.remove_update_callback(group=group, name=pname, cb=on_update)
        self.params[name] = value_s
        return value_s

    # ------------------------------------------------------------------ pre-flight
    async def preflight(self, *, start: tuple[float, float, float] | None = None,
                        min_vbat: float = MIN_VBAT, require_flow_deck: bool = True) -> Status:
        """Refuse to fly with a clear reason: no Flow deck, a flat battery, a locked or crashed
        drone. ``start`` = (x, y, yaw°) sets where the position estimate begins (the map's
        start place) and resets the estimator there."""
        if require_flow_deck and self.params.get("deck.bcFlow2") != "1":
            raise PreflightError("no Flow deck detected (deck.bcFlow2 = 0): fit a Flow deck v2, "
                                 "which position hold needs")
        status = await self._fresh_status()
        if status.locked:
            raise PreflightError("the Crazyflie is locked (emergency stop or watchdog): "
                                 "power-cycle it before flying")
        if status.crashed:
            raise PreflightError("the Crazyflie reports a crash: check it and power-cycle it")
        if status.vbat < min_vbat:
            raise PreflightError(f"battery at {status.vbat:.2f} V, below the {min_vbat:.2f} V "
                                 f"needed to fly: charge or swap it")
        if start is not None:
            x, y, yaw = start
            await self.set_param("kalman.initialX", x)
            await self.set_param("kalman.initialY", y)
            await self.set_param("kalman.initialYaw", math.radians(yaw))  # radians, as the firmware
        await self.set_param("kalman.resetEstimation", 1)
        await self.set_param("kalman.resetEstimation", 0)
        await asyncio.sleep(0.5)  # let the estimator settle (its variance falls within ~0.3 s)
        return status

    async def _fresh_status(self, timeout: float = 2.0) -> Status:
        try:
            return await self.telemetry.status_channel.next(timeout=timeout)
        except TimeoutError:
            raise ConnectError("no telemetry from the Crazyflie: the link is not responding") from None

    async def arm(self) -> None:
        """Ask the supervisor to arm (brushed CF2.x auto-arm; the request is harmless there)."""
        self.cf.supervisor.send_arming_request(True)
        await asyncio.sleep(0.1)

    # ------------------------------------------------------------------ flight
    async def takeoff(self, height: float = 1.0, velocity: float = 0.5) -> Pose:
        """Climb to ``height`` with the high-level commander, then start the setpoint stream
        hovering there. Returns the pose at the top."""
        if not 0.2 <= height <= 3.0:
            raise ValueError("takeoff height must be between 0.2 and 3.0 m")
        self._require_link()
        duration = max(height / velocity, 1.0)
        self.cf.high_level_commander.takeoff(height, duration, yaw=None)  # keep heading
        self.airborne = True
        await asyncio.sleep(duration + 0.3)
        pose = await self._fresh_pose()
        if abs(pose.z - height) > 0.25:
            raise FlightError(f"take-off did not reach {height:.2f} m (at {pose.z:.2f} m): "
                              f"check the propellers and the battery")
        self._hover = HoverSetpoint(self._loop.time(), 0.0, 0.0, 0.0, height)
        self.setpoints.publish(self._hover)
        self._changed = asyncio.Event()
        self._stream_task = asyncio.create_task(self._stream(), name="setpoint-stream")
        return pose

    def set_hover(self, vx: float = 0.0, vy: float = 0.0, yaw_rate: float = 0.0,
                  z: float | None = None) -> None:
        """Change what the setpoint stream sends. In stream mode a changed setpoint goes out
        at once (the stream's period starts again from it), so a command reaches the drone
        within the time of one send, not of one stream period; in onboard mode from the
        next segment on."""
        if not all(math.isfinite(v) for v in (vx, vy, yaw_rate)) or (
                z is not None and not math.isfinite(z)):
            raise ValueError("hover setpoint values must be finite")
        z = self._hover.z if z is None else z
        old = self._hover
        self._hover = HoverSetpoint(self._loop.time(), vx, vy, yaw_rate, z)
        if (old.vx, old.vy, old.yaw_rate, old.z) != (vx, vy, yaw_rate, z):
            self.setpoints.publish(self._hover)
            if self._changed is not None:
                self._changed.set()

    @property
    def hover(self) -> HoverSetpoint:
        return self._hover

    async def _stream(self) -> None:
        if self.mode == "onboard":
            return await self._fly_onboard()
        loop, period = self._loop, 1.0 / self.rate_hz
        deadline = loop.time()
        changed = self._changed
        while True:
            sp = self._hover
            changed.clear()
            if self.cf.link is not None:
                self.cf.commander.send_hover_setpoint(sp.vx, sp.vy, sp.yaw_rate, sp.z)
            self.send_times.append(loop.time())
            deadline += period
            delay = deadline - loop.time()
            if delay < -period:  # fell behind (a stalled loop): re-anchor instead of bursting
                deadline = loop.time()
                delay = 0.0
            try:  # the period ends, or a new setpoint cuts it short
                # asyncio.timeout, not wait_for: on Python 3.11 wait_for swallows a cancel
                # that comes with a new setpoint, and _stop_stream then waits for ever on a
                # stream that goes on sending (the drone hovers until its battery is flat).
                async with asyncio.timeout(max(delay, 0.0)):
                    await changed.wait()
                deadline = loop.time()
            except TimeoutError:
                pass

    async def _fly_onboard(self) -> None:
        """Chain linear on-board segments that follow the commanded hover velocity. The start
        of each segment is where the previous one has brought the on-board planner now (known
        from what was sent), so the speed is exactly the commanded one."""
        loop, period, h = self._loop, 1.0 / ONBOARD_HZ, ONBOARD_SEGMENT_S
        plan = None  # (t0, start xyz, goal xyz, yaw0°, yaw1°) of the last segment sent
        deadline = loop.time()
        while True:
            now, sp = loop.time(), self._hover
            pose = self.telemetry.pose_channel.value
            if pose is not None and self.cf.link is not None:
                if plan is None:
                    here, yaw_here = (pose.x, pose.y, pose.z), pose.yaw
                else:
                    t0, a, b, y0, y1 = plan
                    u = min(max((now - t0) / h, 0.0), 1.0)
                    here = tuple(p + (q - p) * u for p, q in zip(a, b))
                    yaw_here = y0 + (y1 - y0) * u
                    if math.dist(here[:2], (pose.x, pose.y)) > REANCHOR_M:
                        here, yaw_here = (pose.x, pose.y, pose.z), pose.yaw
                yaw = math.radians(pose.yaw)  # set_hover's body frame is the estimate's
                wx = sp.vx * math.cos(yaw) - sp.vy * math.sin(yaw)
                wy = sp.vx * math.sin(yaw) + sp.vy * math.cos(yaw)
                goal = (here[0] + wx * h, here[1] + wy * h, sp.z)
                yaw_goal = yaw_here + sp.yaw_rate * h
                self.cf.high_level_commander.go_to(*goal, math.radians(yaw_goal), h,
                                                   relative=False, linear=True)
                plan = (now, here, goal, yaw_here, yaw_goal)
                self.send_times.append(now)
            deadline += period
            delay = deadline - loop.time()
            if delay < -period:
                deadline, delay = loop.time(), 0.0
            await asyncio.sleep(max(delay, 0.0))

    async def _stop_stream(self) -> None:
        task, self._stream_task = self._stream_task, None
        if task is not None:
            task.cancel()
            # asyncio.wait, not a suppressed ``await task``: a cancel of the caller itself
            # (a flight being stopped) still reaches it.
            await asyncio.wait({task})

    async def hold(self, z: float | None = None) -> None:
        """Stop moving, keep height."""
        self.set_hover(0.0, 0.0, 0.0, z)

    async def land(self, velocity: float = 0.4, attempts: int = 4) -> None:
        """Hand over to the high-level commander (notify-setpoint-stop first) and land. The
        land command is sent again until telemetry shows the drone on its way down (a lossy
        link can swallow it), and the landing is confirmed from the telemetry; a landing that
        cannot be confirmed raises FlightError."""
        self._require_link()
        pose = self.telemetry.pose_channel.value
        z = pose.z if pose else self._hover.z
        await self._stop_stream()
        duration = max(z / velocity, 1.0)
        for _ in range(attempts):
            if not self.connected:
                break
            self.cf.commander.send_notify_setpoint_stop()
            self.cf.high_level_commander.land(0.0, duration, yaw=None)
            await asyncio.sleep(0.5)
            now = self.telemetry.pose_channel.value
            if now is None or now.z < z - 0.05 or now.z < 0.1:
                break
        await asyncio.sleep(max(duration - 0.5, 0.0) + 0.5)
        for _ in range(attempts):
            now = self.telemetry.pose_channel.value
            if now is None or now.z < 0.1 or not self.connected:
                break
            self.cf.high_level_commander.land(0.0, max(now.z / velocity, 1.0), yaw=None)
            await asyncio.sleep(max(now.z / velocity, 1.0) + 0.5)
        if self.connected:
            self.cf.high_level_commander.stop()
        self.airborne = False
        await asyncio.sleep(0.2)
        now = self.telemetry.pose_channel.value
        fresh = now is not None and self._loop.time() - now.t < 1.0
        if fresh and now.z > 0.15:
            raise FlightError(f"the landing is not confirmed: telemetry says {now.z:.2f} m up")

    async def emergency_stop(self) -> None:
        """Cut the motors now (the supervisor then locks the drone until a power-cycle)."""
        await self._stop_stream()
        if self.cf is not None and self.cf.link is not None:
            self.cf.supervisor.send_emergency_stop()
        self.airborne = False

    async def _fresh_pose(self, timeout: float = 2.0) -> Pose:
        try:
            return await self.telemetry.pose_channel.next(timeout=timeout)
        except TimeoutError:
            raise ConnectError("no position telemetry: the link is not responding") from None

    def _require_link(self) -> None:
        if not self.connected:
            raise ConnectError(f"not connected to a Crazyflie ({self.lost_reason or 'no link'})")

    async def stop_sending(self) -> None:
        """Stop commanding (the drone is down): nothing more is sent, nothing to land."""
        await self._stop_stream()
        self.airborne = False

    async def status_now(self, timeout: float = 1.0) -> Status | None:
        """The next status report, or None if none comes within ``timeout``."""
        with contextlib.suppress(TimeoutError):
            return await self.telemetry.status_channel.next(timeout=timeout)
        return None

    async def reconnect(self, timeout: float = 2.0) -> None:
        """Open the link again after it was lost (the drone may still be flying: nothing is
        sent to it but the connection handshake). Raises ConnectError when it does not answer."""
        await self._stop_stream()
        self._log_configs.clear()
        await self._close_link()
        # At wall pace on the simulated clock: whether it answers depends on time passing.
        await self._open(self.uri, timeout, clock.realtime)

    # ------------------------------------------------------------------ shutdown
    async def disconnect(self) -> None:
        """Land if airborne, stop streaming and logging, close the link."""
        if self.airborne and self.connected:
            await self.land()
        await self._stop_stream()
        for conf in self._log_configs:
            with contextlib.suppress(Exception):
                conf.stop()
        self._log_configs.clear()
        await self._close_link()

    async def _close_link(self) -> None:
        cf, self.cf = self.cf, None
        if cf is not None:
            # close_link joins cflib's incoming thread (up to 1 s): keep it off the loop.
            await asyncio.get_running_loop().run_in_executor(None, cf.close_link)
            self.cf = None

    async def __aenter__(self) -> "Drone":
        return self

    async def __aexit__(self, *exc) -> None:
        await self.disconnect()
