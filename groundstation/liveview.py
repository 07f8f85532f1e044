"""The flight as it happens, in a browser: ``fly … --view 8090`` and ``follow … --view 8090``
serve the camera with what the ground station knows drawn on each frame (the obstacle
windows in their zone colours, the followed person's box and heading, the position estimate,
the setpoint in force, the latest message: ``overlay.draw_frame``, as `recording video` draws
a recorded flight) at ``http://127.0.0.1:8090/view.mjpg``.

Each frame is drawn with the readings known when it arrived (so one frame behind the
picture: the obstacle network reads a frame after it comes), at most ``VIEW_FPS`` a second.
Drawing and encoding run on a thread of their own that takes only the newest frame, so a slow
viewer or a busy machine drops pictures, never setpoints; the loop only hands over
references. Still, on 2 cores the view costs the flight ~0.4 ms of median frame → setpoint
latency and 2–3 ms of its p99 (docs/NOTES.md). It sets no timers: a dry run on the simulated
clock flies the same with and without it.
"""
from __future__ import annotations

import asyncio
import contextlib
import math
import queue
import threading
import time
from typing import Callable

import cv2

from .errors import UsageError
from .mjpeg import MjpegServer
from .overlay import draw_frame
from .recorder import FlightRecorder

PATH = "/view.mjpg"
SCALE = 2  # the camera's 256×160 shown at 512×320: legible, and cheap to encode
QUALITY = 80
VIEW_FPS = 8.0  # at most this many pictures a second: each costs the flight some CPU


class Snapshot:
    """One stream's newest value as ``overlay.draw_frame`` reads a recorded stream."""

    def __init__(self, row: dict | None):
        self.row = row

    def at(self, t: float, within: float = math.inf) -> dict | None:
        return self.row if self.row is not None and t - self.row["t"] <= within else None


def _rows(distances, track, pose, setpoint, event) -> dict[str, Snapshot]:
    rows = {
        "distances": distances and {"t": distances.t, "left": distances.left,
                                    "centre": distances.centre, "right": distances.right},
        "people": track and {"t": track.t, "id": track.id, "seen": "1" if track.seen else "0",
                             **dict(zip(("x0", "y0", "x1", "y1"), track.box)),
                             "range_m": track.range_m,
                             "heading_deg": None if track.heading is None
                             else math.degrees(track.heading)},
        "pose": pose and {"t": pose.t, "x": pose.x, "y": pose.y, "z": pose.z, "yaw": pose.yaw},
        "setpoints": setpoint and {"t": setpoint.t, "vx": setpoint.vx, "vy": setpoint.vy,
                                   "yaw_rate": setpoint.yaw_rate},
        "events": event and {"t": event[0], "line": event[1]},
    }
    return {k: Snapshot(v or None) for k, v in rows.items()}


class Both:
    """What watches one flight — a FlightRecorder, a LiveView, either or neither — as one
    (``start``/``stop`` as the flight calls them); falsy when there is none."""

    def __init__(self, *watchers):
        self.watchers = [w for w in watchers if w is not None]

    def __bool__(self) -> bool:
        return bool(self.watchers)

    def start(self, *args, **kwargs) -> None:
        for w in self.watchers:
            w.start(*args, **kwargs)

    async def stop(self) -> None:
        for w in self.watchers:
            await w.stop()


def parse_address(text: str) -> tuple[str, int]:
    """``--view`` as PORT or HOST:PORT (default host 127.0.0.1: this machine only)."""
    host, _, port = text.rpartition(":")
    try:
        p = int(port)
    except ValueError:
        p = -1
    if not 1 <= p <= 65535:
        raise UsageError(f"--view {text}: give a port (e.g. 8090) or HOST:PORT "
                         f"(0.0.0.0:8090 to watch from another machine)")
    return host or "127.0.0.1", p


class LiveView:
    """``open()`` binds the port (a one-line error when it is taken); the flight calls
    :meth:`start` with its streams and :meth:`stop` as it ends; :meth:`close` frees the port."""

    def __init__(self, host: str = "127.0.0.1", port: int = 0):
        self.host, self.port = host, port
        self.server: MjpegServer | None = None
        self.drawn = 0
        self._event: tuple[float, str] | None = None
        self._queue: queue.Queue = queue.Queue(maxsize=1)
        self._thread: threading.Thread | None = None
        self._task: asyncio.Task | None = None
        self._handed = -math.inf  # when the loop last handed the view a frame (wall clock)

    @property
    def url(self) -> str:
        return self.server.url if self.server else ""

    def open(self) -> "LiveView":
        try:
            self.server = MjpegServer(PATH, self.host, self.port).start()
        except OSError as e:
            raise UsageError(f"--view {self.host}:{self.port}: cannot serve there "
                             f"({e.strerror}); pick another port") from None
        self._thread = threading.Thread(target=self._draw, name="live-view", daemon=True)
        self._thread.start()
        return self

    def __enter__(self) -> "LiveView":
        return self.open()

    def __exit__(self, *exc) -> None:
        self.close()

    def event(self, line: str) -> None:
        try:
            now = asyncio.get_running_loop().time()  # the flight's clock, as frames have
        except RuntimeError:
            now = time.monotonic()  # no loop yet: a line before the flight
        self._event = (now, line)

    tee = FlightRecorder.tee  # ``progress`` that also shows each line (calls ``event``)

    def start(self, camera, telemetry, distances=None, setpoints=None, tracks=None, *,
              progress: Callable[[str], None] = print) -> None:
        """Show the flight's streams from now on (on the running loop)."""
        self._task = asyncio.create_task(
            self._watch(camera.frames, telemetry, distances, setpoints, tracks),
            name="live-view")

    async def _watch(self, frames, telemetry, distances, setpoints, tracks) -> None:
        # On the loop: only references, and only as often as the view draws (the wall
        # clock: a view is for eyes, whatever clock the flight has); the rows are made on
        # the view's thread.
        pose = telemetry.pose_channel
        async for frame in frames:
            now = time.monotonic()
            if frame is None or now - self._handed < 1.0 / VIEW_FPS:
                continue
            self._handed = now
            item = (frame, distances.value if distances else None,
                    tracks.value if tracks else None, pose.value,
                    setpoints.value if setpoints else None, self._event)
            with contextlib.suppress(queue.Empty):
                self._queue.get_nowait()  # the viewer is behind: only the newest counts
            with contextlib.suppress(queue.Full):
                self._queue.put_nowait(item)

    def _draw(self) -> None:
        t0 = None
        while True:
            item = self._queue.get()
            if item is None:
                return
            frame, *values = item
            t0 = frame.t if t0 is None else t0
            truth = frame.truth
            truth = (truth.left, truth.centre, truth.right) if truth else (None,) * 3
            try:
                picture = draw_frame(frame.image, frame.t, t0, _rows(*values), truth, SCALE)
                ok, jpeg = cv2.imencode(".jpg", picture, [cv2.IMWRITE_JPEG_QUALITY, QUALITY])
            except Exception as exc:  # noqa: BLE001 - the view is not flight-critical
                self.server.end(f"the live view stopped: {exc.__class__.__name__}: {exc}")
                return
            if ok:
                self.server.publish(jpeg.tobytes())
                self.drawn += 1

    async def stop(self) -> None:
        if self._task is not None:
            self._task.cancel()
            with contextlib.suppress(BaseException):
                await self._task
            self._task = None

    def close(self) -> None:
        if self._thread is not None:
            with contextlib.suppress(queue.Empty):
                self._queue.get_nowait()
            self._queue.put(None)
            self._thread.join(timeout=2)
            self._thread = None
        if self.server is not None:
            self.server.close()
