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
skips the ones it was too slow for, as a receiver does.
"""
from __future__ import annotations

import http.server
import threading
import time

import cv2

BOUNDARY = b"fpvframe"
PATH = "/fpv.mjpg"


class VideoServer:
    """Serve ``camera`` (a ``SimCamera``: its ``capture()`` renders the view now) at
    ``http://HOST:PORT/fpv.mjpg``; port 0 picks a free one."""

    def __init__(self, camera, host: str = "127.0.0.1", port: int = 0, quality: int = 90):
        self.camera, self.quality = camera, quality
        self._cond = threading.Condition()
        self._jpeg: bytes | None = None
        self._seq = 0
        self._stop = threading.Event()
        self.frames = 0
        self.error = ""  # why the stream ended early, if it did
        self.render_s: list[float] = []  # wall time per frame: render, artefacts, encoding
        self._http = http.server.ThreadingHTTPServer((host, port), self._handler())
        self._http.daemon_threads = True
        self._threads: list[threading.Thread] = []

    @property
    def url(self) -> str:
        host, port = self._http.server_address[:2]
        return f"http://{host}:{port}{PATH}"

    def start(self) -> "VideoServer":
        for target, name in ((self._render, "video-render"), (self._http.serve_forever,
                                                              "video-http")):
            th = threading.Thread(target=target, name=name, daemon=True)
            th.start()
            self._threads.append(th)
        return self

    def _render(self) -> None:
        period, due = 1.0 / self.camera.fps, time.monotonic()
        try:
            while not self._stop.is_set():
                started = time.perf_counter()
                image, _, _ = self.camera.capture()
                ok, jpeg = cv2.imencode(".jpg", image, [cv2.IMWRITE_JPEG_QUALITY, self.quality])
                self.render_s.append(time.perf_counter() - started)
                if ok:
                    with self._cond:
                        self._jpeg, self._seq = jpeg.tobytes(), self._seq + 1
                        self.frames += 1
                        self._cond.notify_all()
                due += period
                self._stop.wait(max(0.0, due - time.monotonic()))
        except Exception as exc:  # noqa: BLE001 - a dead camera ends the stream, and says why
            self.error = f"the camera's render failed: {exc.__class__.__name__}: {exc}"
            self._stop.set()  # viewers see the stream end, as when a receiver loses power
            with self._cond:
                self._cond.notify_all()
        finally:
            self.camera.world.close()  # the renderer belongs to this thread

    def _next(self, seen: int) -> tuple[bytes | None, int]:
        """The newest picture after ``seen`` and its number, waiting up to a second for it
        (None: none came, or the server is stopping)."""
        with self._cond:
            self._cond.wait_for(lambda: self._seq != seen or self._stop.is_set(), timeout=1.0)
            if self._stop.is_set() or self._seq == seen:
                return None, seen
            return self._jpeg, self._seq

    def _handler(self):
        server = self

        class Handler(http.server.BaseHTTPRequestHandler):
            def do_GET(self):
                if self.path.split("?")[0] != PATH:
                    self.send_error(404, f"the stream is at {PATH}")
                    return
                self.send_response(200)
                self.send_header("Content-Type",
                                 f"multipart/x-mixed-replace; boundary={BOUNDARY.decode()}")
                self.send_header("Cache-Control", "no-cache")
                self.end_headers()
                seen = 0
                try:
                    while True:
                        jpeg, seen = server._next(seen)
                        if server._stop.is_set():
                            return
                        if jpeg is None:
                            continue
                        self.wfile.write(b"--" + BOUNDARY + b"\r\nContent-Type: image/jpeg\r\n"
                                         b"Content-Length: %d\r\n\r\n" % len(jpeg) + jpeg
                                         + b"\r\n")
                        self.wfile.flush()
                except (BrokenPipeError, ConnectionResetError):
                    return  # the viewer went away

            def log_message(self, *args):  # no line per request on the console
                pass

        return Handler

    def close(self) -> None:
        self._stop.set()
        with self._cond:
            self._cond.notify_all()
        self._http.shutdown()
        self._http.server_close()
        for th in self._threads:
            th.join(timeout=2)
