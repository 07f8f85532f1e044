"""The simulated FPV camera as a video stream, for a simulator in its own process.

    server = VideoServer(SimCamera(world, sim, fps=30)).start()
    server.url  # http://127.0.0.1:PORT/fpv.mjpg — `--camera` of `fly` and `follow`

Motion JPEG over HTTP (``multipart/x-mixed-replace``), what IP cameras and FPV receivers
behind a streaming box serve: OpenCV's capture reads it through FFmpeg, so the ground
station takes these frames by the same code (``camera.CaptureCamera``) as the receiver's.
With ``sim serve``'s UDP peer this is a simulator outside the ground station's process, as
CrazySim is: the ground station then runs alone, as in a real flight (``bench pipeline``).

One render thread draws the view every 1/fps s from the simulated drone's true pose (with
the camera's analog artefacts) and encodes it once; each client gets the newest picture and
skips the ones it was too slow for, as a receiver does. A camera with a ``latency`` has each
picture served that long after it was drawn.
"""
from __future__ import annotations

import collections
import threading
import time

import cv2

from ..mjpeg import MjpegServer

PATH = "/fpv.mjpg"


class VideoServer:
    """Serve ``camera`` (a ``SimCamera``: its ``capture()`` renders the view now) at
    ``http://HOST:PORT/fpv.mjpg``; port 0 picks a free one."""

    def __init__(self, camera, host: str = "127.0.0.1", port: int = 0, quality: int = 90):
        self.camera, self.quality = camera, quality
        self._mjpeg = MjpegServer(PATH, host, port)
        self._stop = self._mjpeg.ended
        self.render_s: list[float] = []  # wall time per frame: render, artefacts, encoding
        self._thread: threading.Thread | None = None

    @property
    def url(self) -> str:
        return self._mjpeg.url

    @property
    def frames(self) -> int:
        return self._mjpeg.frames

    @property
    def error(self) -> str:
        return self._mjpeg.error

    def start(self) -> "VideoServer":
        self._mjpeg.start()
        self._thread = threading.Thread(target=self._render, name="video-render", daemon=True)
        self._thread.start()
        return self

    def _render(self) -> None:
        period, due = 1.0 / self.camera.fps, time.monotonic()
        latency = getattr(self.camera, "latency", 0.0)
        waiting: collections.deque[tuple[float, bytes]] = collections.deque()  # (when, JPEG)
        try:
            while not self._stop.is_set():
                now = time.monotonic()
                if now >= due:
                    started = time.perf_counter()
                    image, _, _ = self.camera.capture()
                    ok, jpeg = cv2.imencode(".jpg", image,
                                            [cv2.IMWRITE_JPEG_QUALITY, self.quality])
                    self.render_s.append(time.perf_counter() - started)
                    if ok:
                        waiting.append((now + latency, jpeg.tobytes()))
                    due += period
                while waiting and waiting[0][0] <= time.monotonic():
                    self._mjpeg.publish(waiting.popleft()[1])
                wake = min(due, waiting[0][0]) if waiting else due
                self._stop.wait(max(0.0, wake - time.monotonic()))
        except Exception as exc:  # noqa: BLE001 - a dead camera ends the stream, and says why
            # viewers see the stream end, as when a receiver loses power
            self._mjpeg.end(f"the camera's render failed: {exc.__class__.__name__}: {exc}")
        finally:
            self.camera.world.close()  # the renderer belongs to this thread

    def close(self) -> None:
        self._mjpeg.close()
        if self._thread is not None:
            self._thread.join(timeout=2)
