"""``sim://`` — a cflib link driver that connects cflib to an in-process simulated Crazyflie.

cflib looks drivers up in the module-level list ``cflib.crtp.CLASSES`` and skips those that
raise ``WrongUriType``; :func:`install` puts this driver first in that list, so nothing in
cflib is patched and every other URI scheme works as before.

URIs: ``sim://NAME`` reaches the simulator registered under NAME (:func:`register`);
an unregistered name creates a fresh real-time one, configured by the query string:
``sim://0?seed=3&flow=0&multiranger=1&soc=0.5``.
"""
from __future__ import annotations

import collections
import threading
from urllib.parse import parse_qs, urlparse

import cflib.crtp
from cflib.crtp.crtpdriver import CRTPDriver
from cflib.crtp.crtpstack import CRTPPacket
from cflib.crtp.exceptions import WrongUriType

from .crazyflie import SimCrazyflie

_registry: dict[str, SimCrazyflie] = {}
_registry_lock = threading.Lock()


def register(sim: SimCrazyflie, name: str | None = None) -> str:
    """Make ``sim`` reachable as ``sim://NAME``; returns the URI."""
    with _registry_lock:
        name = name or sim.name
        if name in _registry and _registry[name] is not sim:
            i = 1
            while f"{name}-{i}" in _registry:
                i += 1
            name = f"{name}-{i}"
        _registry[name] = sim
    return f"sim://{name}"


def unregister(uri_or_name: str) -> None:
    with _registry_lock:
        _registry.pop(uri_or_name.removeprefix("sim://"), None)


def lookup(uri: str) -> SimCrazyflie:
    """The simulator behind a ``sim://`` URI, created (real time) if it does not exist yet."""
    parsed = urlparse(uri)
    name = parsed.netloc or parsed.path.lstrip("/") or "0"
    with _registry_lock:
        sim = _registry.get(name)
        if sim is None:
            q = {k: v[-1] for k, v in parse_qs(parsed.query).items()}
            try:
                sim = SimCrazyflie(seed=int(q.get("seed", 0)), flow_deck=q.get("flow", "1") != "0",
                                   multiranger=q.get("multiranger", "0") == "1",
                                   battery_soc=float(q.get("soc", 1.0)), name=name)
            except ValueError as e:
                raise ValueError(f"bad sim:// URI {uri!r}: {e}") from None
            _registry[name] = sim
    return sim


def install() -> None:
    """Register cflib's own drivers (once) and put the ``sim://`` driver in front of them."""
    if not any(c.__name__ == "RadioDriver" or c.__name__ == "UdpDriver"
               for c in cflib.crtp.CLASSES):
        cflib.crtp.init_drivers()
    if SimLinkDriver not in cflib.crtp.CLASSES:
        cflib.crtp.CLASSES.insert(0, SimLinkDriver)


class SimLinkDriver(CRTPDriver):
    """The in-process link: packets go into the simulator through its radio model
    (``sim.radio``: reliable unless fault injection degrades it), replies into a queue that
    cflib's incoming-packet thread reads. Link quality and "Too many packets lost!" are
    reported as cflib's radio driver reports them."""

    QUALITY_EVERY = 25  # report link quality every N packets sent, as the radio roughly does

    def __init__(self):
        super().__init__()
        self.sim: SimCrazyflie | None = None
        self.uri = ""
        self._queue: collections.deque = collections.deque()
        self._cv = threading.Condition()
        self._waiting = False
        self._closed = False
        self._stats_cb = None
        self._error_cb = None
        self._sent = 0
        self._lost_reported = False

    # cflib driver interface ------------------------------------------------------
    def connect(self, uri, radio_link_statistics_callback, link_error_callback):
        if not isinstance(uri, str) or not uri.startswith("sim://"):
            raise WrongUriType("Not a sim:// URI")
        self.uri = uri
        self._stats_cb = radio_link_statistics_callback
        self._error_cb = link_error_callback
        self.sim = lookup(uri)
        clock = getattr(self.sim, "clock", None)
        if clock is None:
            self.sim.start_realtime()
        else:
            clock.add_link(self)
        self.sim.add_sink(self._deliver)

    def send_packet(self, pk):
        if self._closed or self.sim is None:
            return
        self.sim.handle_packet(pk.header, bytes(pk.data))
        self._sent += 1
        if self._stats_cb and self._sent % self.QUALITY_EVERY == 0:
            self._stats_cb({"link_quality": self.sim.radio.quality()})
        if self.sim.radio.link_lost(self.sim.t) and not self._lost_reported:
            # As cflib's radio driver after 100 packets without an ack.
            self._lost_reported = True
            threading.Thread(target=self.break_link, args=("Too many packets lost!",),
                             name="sim-link-error", daemon=True).start()

    def receive_packet(self, wait=0):
        with self._cv:
            if not self._queue and wait != 0 and not self._closed:
                self._waiting = True
                self._cv.notify_all()
                self._cv.wait(None if wait < 0 else wait)
                self._waiting = False
            if not self._queue:
                return None
            pk = self._queue.popleft()
        return pk

    def get_status(self):
        return "simulated Crazyflie (in process)"

    def get_name(self):
        return "sim"

    def scan_interface(self, address=None):
        with _registry_lock:
            return [[f"sim://{name}", "simulated Crazyflie"] for name in _registry]

    def close(self):
        with self._cv:
            self._closed = True
            self._cv.notify_all()
        if self.sim is not None:
            self.sim.remove_sink(self._deliver)
            clock = getattr(self.sim, "clock", None)
            if clock is not None:
                clock.remove_link(self)

    # simulator side --------------------------------------------------------------
    def _deliver(self, header: int, data: bytes) -> None:
        pk = CRTPPacket(header, data)
        with self._cv:
            if self._closed:
                return
            self._queue.append(pk)
            self._cv.notify_all()

    def wait_idle(self, timeout: float) -> bool:
        """True once every packet sent to cflib has been taken and cflib's incoming thread waits
        for the next: the replies a packet caused have all been handled."""
        with self._cv:
            return self._cv.wait_for(lambda: self._closed or (not self._queue and self._waiting),
                                     timeout)

    def break_link(self, message: str) -> None:
        """Report a link error to cflib, as the radio driver does after too many lost packets."""
        if self._error_cb:
            self._error_cb(message)
