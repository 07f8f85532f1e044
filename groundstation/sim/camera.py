"""The simulated FPV camera: the drone's forward view rendered from the MuJoCo world at a
fixed frame rate, with the analog-video artefacts a 5.8 GHz link adds, and the exact window
distances attached (``Frame.truth``) for training labels and the oracle perception.

Rendering runs on a dedicated thread (an OpenGL context belongs to one thread); on the
lockstep clock that work holds simulated time, so a frame shows the world at its timestamp.
"""
from __future__ import annotations

import asyncio
import collections
import concurrent.futures
import contextlib
import math
import time
from dataclasses import dataclass

import cv2
import numpy as np

from ..camera import FrameSource
from ..types import Frame, WindowDistances
from .dynamics import G


@dataclass(frozen=True)
class Artefacts:
    """Analog FPV video artefacts. Zero turns each off; ``Artefacts.none()`` is a clean camera."""
    noise: float = 6.0  # std of per-pixel Gaussian noise, 0–255 levels
    blur: float = 0.6  # Gaussian blur sigma, pixels
    colour_shift: float = 6.0  # max per-channel offset, levels (drawn per frame)
    chroma_offset: int = 1  # pixels the colour planes slip horizontally (analog chroma delay)
    dropout: float = 0.01  # chance a frame is torn: a band of lines replaced by noise
    black: float = 0.0  # chance a frame is lost to black (signal gone)

    @classmethod
    def none(cls) -> "Artefacts":
        return cls(0.0, 0.0, 0.0, 0, 0.0, 0.0)

    def apply(self, image: np.ndarray, rng: np.random.Generator) -> np.ndarray:
        if self.black and rng.random() < self.black:
            return np.zeros_like(image)
        out = image
        if self.blur > 0:
            out = cv2.GaussianBlur(out, (0, 0), self.blur)
        if self.chroma_offset:
            out = out.copy()
            out[:, :, 0] = np.roll(out[:, :, 0], self.chroma_offset, axis=1)
            out[:, :, 2] = np.roll(out[:, :, 2], -self.chroma_offset, axis=1)
        if self.noise > 0 or self.colour_shift > 0:
            f = out.astype(np.float32)
            if self.colour_shift > 0:
                f += rng.uniform(-self.colour_shift, self.colour_shift, 3).astype(np.float32)
            if self.noise > 0:
                f += rng.normal(0.0, self.noise, f.shape).astype(np.float32)
            out = np.clip(f, 0, 255).astype(np.uint8)
        if self.dropout and rng.random() < self.dropout:
            h = out.shape[0]
            y0 = int(rng.integers(0, h))
            y1 = min(h, y0 + int(rng.integers(2, max(3, h // 6))))
            out = out.copy()
            out[y0:y1] = rng.integers(0, 256, out[y0:y1].shape, dtype=np.uint8)
        return out


class SimCamera(FrameSource):
    """Renders ``world`` from the true pose of ``sim`` every 1/``fps`` s of loop time.

    ``latency``: seconds from the picture to the ground station, as a 5.8 GHz receiver's
    digitiser and USB add them (50–150 ms); each frame is handed over that long after it was
    rendered. ``stamped``: the ground station knows that latency (``--camera-latency``) and
    stamps the frame with when it was taken; False stamps it when it arrives, as a capture
    that is not told does."""

    def __init__(self, world, sim, *, fps: float = 15.0, artefacts: Artefacts = Artefacts(),
                 seed: int = 0, people_truth: bool = False, latency: float = 0.0,
                 stamped: bool = True):
        self.name = "sim-fpv"
        super().__init__()
        self.world, self.sim, self.fps = world, sim, fps
        self.latency, self.stamped = latency, stamped
        self.artefacts = artefacts
        self.rng = np.random.default_rng([seed, 3])
        self._task: asyncio.Task | None = None
        self._pool = concurrent.futures.ThreadPoolExecutor(1, thread_name_prefix="render")
        self.render_s: list[float] = []  # wall time per frame (render + artefacts)
        # (capture time, when the picture was ready): a real receiver's frame arrives when
        # it is ready; the render stands in for the camera and the 5.8 GHz link
        self.arrivals: collections.deque[tuple[float, float]] = collections.deque(maxlen=100_000)
        self.fault: str | None = None  # injected: "freeze", "black" or "disconnect"
        self.people_truth = people_truth  # attach the exact person views (the oracle detector)
        self._people: tuple = ()

    async def start(self) -> None:
        self._task = asyncio.create_task(self._run(), name="sim-camera")

    def capture(self) -> tuple[np.ndarray, WindowDistances, float]:
        """One frame now: (BGR image, exact window distances, wall seconds it took)."""
        started = time.perf_counter()
        b, t = self.sim.body, self.sim.t
        # The camera is fixed to the frame: it pitches and rolls with the acceleration.
        yaw = math.radians(b.yaw)
        a_fwd = b.ax * math.cos(yaw) + b.ay * math.sin(yaw)
        a_left = -b.ax * math.sin(yaw) + b.ay * math.cos(yaw)
        pitch = -math.degrees(math.atan2(a_fwd, G)) if b.motors else 0.0
        roll = math.degrees(math.atan2(a_left, G)) if b.motors else 0.0
        rgb = self.world.render(b.x, b.y, b.z, b.yaw, pitch, roll)
        image = self.artefacts.apply(cv2.cvtColor(rgb, cv2.COLOR_RGB2BGR), self.rng)
        left, centre, right = self.world.window_distances(b.x, b.y, b.z, b.yaw)
        if self.people_truth:
            self._people = tuple(self.world.person_views(b.x, b.y, b.z, b.yaw, pitch, roll))
        return image, WindowDistances(t, left, centre, right, "simulator"), \
            time.perf_counter() - started

    async def _run(self) -> None:
        loop, period = asyncio.get_running_loop(), 1.0 / self.fps
        due = loop.time()
        last = None
        while True:
            t = loop.time()
            if self.fault == "disconnect":
                self.ended, self.error = True, "camera disconnected"
                return
            image, truth, took = await loop.run_in_executor(self._pool, self.capture)
            if self.fault == "freeze" and last is not None:
                image = last  # the receiver repeats its last picture
            elif self.fault == "black":
                image = np.zeros_like(image)
            last = image
            self.render_s.append(took)
            if self.latency > 0:
                loop.call_at(t + self.latency, self._hand_over, t, image, truth, self._people)
            else:
                self._hand_over(t, image, truth, self._people)
            due += period
            await asyncio.sleep(max(0.0, due - loop.time()))

    def _hand_over(self, t: float, image: np.ndarray, truth: WindowDistances,
                   people: tuple) -> None:
        if self._task is None or self._task.done():
            return  # closed while the frame was on its way
        arrived = asyncio.get_running_loop().time()
        self.arrivals.append((t, arrived))
        stamp = t if self.stamped else arrived
        self.count += 1
        self._note_picture(stamp, image)
        self.frames.publish(Frame(stamp, image, self.count, self.name,
                                  WindowDistances(stamp, *truth.as_tuple(), "simulator"), people))

    async def close(self) -> None:
        if self._task is not None:
            self._task.cancel()
            with contextlib.suppress(asyncio.CancelledError):
                await self._task
        await asyncio.get_running_loop().run_in_executor(self._pool, self.world.close)
        self._pool.shutdown(wait=True)
