"""``udp://`` — the simulated Crazyflie as a UDP peer, speaking CRTP the way CrazySim does.

One datagram is one CRTP packet: the header byte, then 0–30 payload bytes; no checksum, no
handshake (cflib's ``UdpDriver``). Drone *i* listens on ``port + i``. Replies and log data go
to whoever sent the latest datagram, so scripts can connect one after another, as people do
with a real drone. cfclient and any cflib program reach it with ``udp://HOST:PORT``.
"""
from __future__ import annotations

import socket
import threading

from .crazyflie import SimCrazyflie


class UdpServer:
    """Serve ``sims`` on consecutive UDP ports from ``port`` (0: pick free ports)."""

    def __init__(self, sims: list[SimCrazyflie], host: str = "127.0.0.1", port: int = 19850):
        self.sims = sims
        self.host = host
        self._socks: list[socket.socket] = []
        self._threads: list[threading.Thread] = []
        self._stop = threading.Event()
        self.ports: list[int] = []
        try:
            for i, _ in enumerate(sims):
                sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
                sock.bind((host, 0 if port == 0 else port + i))
                sock.settimeout(0.2)
                self._socks.append(sock)
                self.ports.append(sock.getsockname()[1])
        except OSError:
            self.close()
            raise

    @property
    def uris(self) -> list[str]:
        return [f"udp://{self.host}:{p}" for p in self.ports]

    def start(self) -> "UdpServer":
        for sim, sock in zip(self.sims, self._socks):
            sim.start_realtime()
            th = threading.Thread(target=self._serve, args=(sim, sock), daemon=True,
                                  name=f"udp-{sock.getsockname()[1]}")
            th.start()
            self._threads.append(th)
        return self

    def _serve(self, sim: SimCrazyflie, sock: socket.socket) -> None:
        peer: list = [None]

        def send(header: int, data: bytes) -> None:
            if peer[0] is not None:
                try:
                    sock.sendto(bytes([header]) + data, peer[0])
                except OSError:
                    pass  # the client went away; the next datagram names the new one

        sim.add_sink(send)
        try:
            while not self._stop.is_set():
                try:
                    datagram, addr = sock.recvfrom(64)
                except socket.timeout:
                    continue
                except OSError:
                    if self._stop.is_set():
                        break
                    continue
                peer[0] = addr
                if not datagram or len(datagram) > 31:
                    sim.stats["malformed"] += 1
                    continue
                sim.handle_packet(datagram[0], datagram[1:])
        finally:
            sim.remove_sink(send)

    def close(self) -> None:
        self._stop.set()
        for th in self._threads:
            th.join(timeout=1)
        for sock in self._socks:
            sock.close()
        for sim in self.sims:
            sim.stop_realtime()
