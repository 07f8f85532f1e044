"""Pictures served as Motion JPEG over HTTP (``multipart/x-mixed-replace``): what IP cameras
and FPV receivers behind a streaming box serve, and what a browser shows as live video.

    server = MjpegServer("/view.mjpg", port=8090).start()
    server.publish(jpeg_bytes)   # from any thread; each viewer gets the newest picture
    server.url                   # http://127.0.0.1:8090/view.mjpg

One HTTP thread per viewer; a slow viewer skips the pictures it had no time for, as a
receiver does. ``end(why)`` ends every viewer's stream (as when a receiver loses power).
"""
from __future__ import annotations

import http.server
import threading

BOUNDARY = b"fpvframe"


class MjpegServer:
    """Serve the newest published JPEG at ``http://HOST:PORT{path}``; port 0 picks a free one."""

    def __init__(self, path: str, host: str = "127.0.0.1", port: int = 0):
        self.path = path
        self._cond = threading.Condition()
        self._jpeg: bytes | None = None
        self._seq = 0
        self.ended = threading.Event()
        self.frames = 0
        self.error = ""  # why the stream ended early, if it did
        self._http = http.server.ThreadingHTTPServer((host, port), self._handler())
        self._http.daemon_threads = True
        self._thread: threading.Thread | None = None

    @property
    def url(self) -> str:
        host, port = self._http.server_address[:2]
        return f"http://{host}:{port}{self.path}"

    def start(self) -> "MjpegServer":
        self._thread = threading.Thread(target=self._http.serve_forever, name="mjpeg-http",
                                        daemon=True)
        self._thread.start()
        return self

    def publish(self, jpeg: bytes) -> None:
        with self._cond:
            self._jpeg, self._seq = jpeg, self._seq + 1
            self.frames += 1
            self._cond.notify_all()

    def end(self, why: str = "") -> None:
        """End every viewer's stream; ``why`` (if any) is kept in ``error``."""
        self.error = self.error or why
        self.ended.set()
        with self._cond:
            self._cond.notify_all()

    def _next(self, seen: int) -> tuple[bytes | None, int]:
        """The newest picture after ``seen`` and its number, waiting up to a second for it
        (None: none came, or the stream has ended)."""
        with self._cond:
            self._cond.wait_for(lambda: self._seq != seen or self.ended.is_set(), timeout=1.0)
            if self.ended.is_set() or self._seq == seen:
                return None, seen
            return self._jpeg, self._seq

    def _handler(self):
        server = self

        class Handler(http.server.BaseHTTPRequestHandler):
            def do_GET(self):
                if self.path.split("?")[0] != server.path:
                    self.send_error(404, f"the stream is at {server.path}")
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
                        if server.ended.is_set():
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
        self.end()
        self._http.shutdown()
        self._http.server_close()
        if self._thread is not None:
            self._thread.join(timeout=2)
