"""Where frames come from: one :class:`FrameSource` interface, two kinds of source.

- :class:`CaptureCamera`: OpenCV capture of a device index (the FPV receiver shows up as a
  USB video device, usually ``0``), a video file or a URL. A capture thread reads as fast as
  the source delivers and keeps only the latest frame, so a slow consumer skips frames instead
  of falling behind. Each frame is stamped when its read returned; dropped frames (gaps in
  the device's frame counter or in time), frozen frames (the same picture again and again)
  and black frames (what many analog receivers show when they lose the signal) are detected.
- ``groundstation.sim.camera.SimCamera``: the simulated FPV camera.

Consumers read ``source.frames`` (a :class:`~groundstation.channels.Latest` channel) and
``source.health()``.
"""
from __future__ import annotations

import abc
import asyncio
import contextlib
import os
import threading
import time
from dataclasses import dataclass

import cv2
import numpy as np

from .channels import Latest
from .errors import CameraError
from .types import Frame

# FFmpeg's own log lines ("Stream ends prematurely" when a stream's server goes) stay off the
# console: the camera's health says what happened, once, in words. OpenCV reads this when it
# first uses FFmpeg in the process, so here, before any capture or writer.
os.environ.setdefault("OPENCV_FFMPEG_LOGLEVEL", "-8")

FROZEN_MIN_REPEATS = 3  # identical frames in a row before a picture counts as frozen
DARK_LEVEL = 6.0  # mean grey level (0-255) below which a picture counts as black


@dataclass(frozen=True, slots=True)
class CameraHealth:
    t: float  # when this was read
    last_frame_t: float | None  # capture time of the newest frame
    frames: int  # delivered so far
    dropped: int  # frames the source skipped (counter or timing gaps)
    frozen_since: float | None  # time of the first of a run of identical frames, if frozen
    ended: bool  # a file reached its end, or a device stopped
    error: str = ""
    dark_since: float | None = None  # time since the picture has been black (signal lost)

    def age(self, now: float) -> float:
        return float("inf") if self.last_frame_t is None else now - self.last_frame_t


class FrameSource(abc.ABC):
    """A camera: ``await start()``, then read ``frames``; ``await close()`` at the end."""
    name = "camera"

    def __init__(self):
        self.frames: Latest[Frame] = Latest(f"frames:{self.name}")
        self.count = 0
        self.dropped = 0
        self.ended = False
        self.error = ""
        self._digest: bytes | None = None
        self._repeats = 0
        self._frozen_since: float | None = None
        self._first_repeat_t: float | None = None
        self._dark_since: float | None = None

    @abc.abstractmethod
    async def start(self) -> None:
        """Open the source and begin publishing frames."""

    @abc.abstractmethod
    async def close(self) -> None:
        """Stop publishing and release the source."""

    def health(self, now: float) -> CameraHealth:
        last = self.frames.value
        return CameraHealth(now, last.t if last else None, self.count, self.dropped,
                            self._frozen_since, self.ended, self.error, self._dark_since)

    def _note_picture(self, t: float, image: np.ndarray) -> None:
        """Frozen-picture detection on a cheap digest (a 16×10 thumbnail)."""
        thumb = cv2.resize(image, (16, 10), interpolation=cv2.INTER_AREA)
        if thumb.mean() < DARK_LEVEL:
            self._dark_since = self._dark_since if self._dark_since is not None else t
        else:
            self._dark_since = None
        digest = thumb.tobytes()
        if digest == self._digest:
            self._repeats += 1
            if self._repeats >= FROZEN_MIN_REPEATS - 1 and self._frozen_since is None:
                self._frozen_since = self._first_repeat_t
        else:
            self._digest, self._repeats = digest, 0
            self._first_repeat_t, self._frozen_since = t, None


def _open_capture(source: str | int) -> cv2.VideoCapture:
    # OpenCV's own warnings on a failed open go to stderr; the error below says it in a line.
    with contextlib.suppress(AttributeError):
        cv2.utils.logging.setLogLevel(cv2.utils.logging.LOG_LEVEL_ERROR)
    cap = cv2.VideoCapture(source)
    if not cap.isOpened():
        cap.release()
        what = f"video device {source}" if isinstance(source, int) else repr(source)
        hint = ("is the FPV receiver plugged in? (`v4l2-ctl --list-devices` lists video "
                "devices)" if isinstance(source, int) else "check the path or URL")
        raise CameraError(f"cannot open camera {what}: {hint}")
    return cap


def parse_source(text: str) -> str | int:
    """``--camera`` value: a device index (``0``), a file path or a URL."""
    text = text.strip()
    return int(text) if text.isdigit() else text


class CaptureCamera(FrameSource):
    """OpenCV capture in a thread, latest frame only. ``paced``: for files, deliver at the
    file's frame rate (as a live camera would) instead of as fast as they decode.
    ``latency``: seconds from the picture to its read returning (the receiver's digitiser,
    USB and decoding; ``groundstation camera latency`` measures it): frames are stamped that
    much before the read returned, when the picture was taken."""

    def __init__(self, source: str | int, *, paced: bool | None = None, fps_hint: float = 30.0,
                 latency: float = 0.0):
        self.source = source
        self.latency = latency
        self.name = f"capture:{source}"
        super().__init__()
        self.paced = paced if paced is not None else not isinstance(source, int) and \
            "://" not in str(source)
        self.fps = fps_hint
        self._cap: cv2.VideoCapture | None = None
        self._thread: threading.Thread | None = None
        self._stop = threading.Event()
        self._loop: asyncio.AbstractEventLoop | None = None

    async def start(self) -> None:
        self._loop = asyncio.get_running_loop()
        # Opening a device or URL can take a second or more: not on the event loop.
        self._cap = await self._loop.run_in_executor(None, _open_capture, self.source)
        fps = self._cap.get(cv2.CAP_PROP_FPS)
        if fps and 1.0 <= fps <= 240.0:
            self.fps = fps
        self._thread = threading.Thread(target=self._run, name="camera-capture", daemon=True)
        self._thread.start()

    def _run(self) -> None:
        cap, loop, period = self._cap, self._loop, 1.0 / self.fps
        last_pos, last_t, next_due = None, None, time.monotonic()
        while not self._stop.is_set():
            ok, image = cap.read()
            if not ok or image is None:
                self.ended = True
                kind = "the camera" if isinstance(self.source, int) else \
                    "the stream" if "://" in str(self.source) else None
                self.error = f"{kind} stopped delivering frames" if kind else "end of the video"
                return
            t = loop.time() - self.latency
            pos = cap.get(cv2.CAP_PROP_POS_FRAMES)
            if pos and last_pos is not None and pos - last_pos > 1:
                self.dropped += int(pos - last_pos - 1)
            elif last_t is not None and t - last_t > 2.5 * period:
                self.dropped += int(round((t - last_t) / period)) - 1
            last_pos, last_t = pos, t
            self._note_picture(t, image)
            self.count += 1
            self.frames.publish_threadsafe(loop, Frame(t, image, self.count, self.name))
            if self.paced:
                next_due += period
                self._stop.wait(max(0.0, next_due - time.monotonic()))

    async def close(self) -> None:
        self._stop.set()
        if self._thread is not None:
            await asyncio.get_running_loop().run_in_executor(None, self._thread.join, 2.0)
        if self._cap is not None:
            with contextlib.suppress(Exception):
                self._cap.release()
