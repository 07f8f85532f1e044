"""The values that flow through the ground station. Each carries ``t``: the event loop's clock
(seconds, ``loop.time()``) when it was produced or received, so ages and latencies can be
computed anywhere. On a lockstep loop that clock is simulated time."""
from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True, slots=True)
class Pose:
    t: float
    x: float  # m, estimate frame (the map frame once kalman.initial* are set)
    y: float
    z: float
    yaw: float  # degrees, counter-clockwise from +x
    vx: float  # m/s, estimate frame
    vy: float
    fw_ms: int  # the firmware's 24-bit millisecond timestamp of the log block


@dataclass(frozen=True, slots=True)
class Status:
    """Battery and supervisor state, logged together at a lower rate."""
    t: float
    vbat: float  # V
    pm_state: int  # 0 battery, 1 charging, 2 charged, 3 low power, 4 shutdown
    battery_level: int  # %
    supervisor: int  # supervisor.info bitfield
    zrange: float  # m, the Flow deck's downward range
    fw_ms: int

    @property
    def armed(self) -> bool:
        return bool(self.supervisor & (1 << 1))

    @property
    def flying(self) -> bool:
        return bool(self.supervisor & (1 << 4))

    @property
    def locked(self) -> bool:
        return bool(self.supervisor & (1 << 6))

    @property
    def crashed(self) -> bool:
        return bool(self.supervisor & (1 << 7))


@dataclass(frozen=True, slots=True)
class Ranges:
    """Multi-ranger distances in metres (None: nothing within the sensor's reach)."""
    t: float
    front: float | None
    back: float | None
    left: float | None
    right: float | None
    up: float | None
    fw_ms: int


@dataclass(frozen=True, slots=True)
class LinkQuality:
    t: float
    quality: float | None  # 0–100 %, from the radio's acks (None where the link has no such figure)
    latency_ms: float | None  # p95 round trip of cflib's pings
    connected: bool = True
    reason: str = ""


@dataclass(frozen=True, slots=True)
class HoverSetpoint:
    t: float
    vx: float = 0.0  # m/s, body frame, forward
    vy: float = 0.0  # m/s, body frame, left
    yaw_rate: float = 0.0  # deg/s, counter-clockwise positive
    z: float = 0.0  # m above the floor


@dataclass(frozen=True, slots=True, eq=False)
class Frame:
    """One camera image (H×W×3 uint8, BGR as OpenCV gives it)."""
    t: float  # when it was captured (for a capture device: when the read returned)
    image: "object"  # numpy.ndarray
    seq: int  # the source's frame counter (gaps are dropped frames)
    source: str
    truth: "WindowDistances | None" = None  # the simulator's exact labels; never on real frames
    people: tuple = ()  # the simulator's exact person views (sim.world.PersonView); never real


@dataclass(frozen=True, slots=True)
class WindowDistances:
    """Distances in metres to the nearest obstacle seen in the left, centre and right windows
    of a frame (NSIDORA's three outputs), with ``t`` the frame's capture time."""
    t: float
    left: float
    centre: float
    right: float
    source: str = ""  # what produced them: "oracle", "nsidora", ...
    # (left, centre, right): a person detector's box overlaps the window. What is read
    # there may walk away; see control/closing.py.
    people: tuple[bool, bool, bool] = (False, False, False)
    # Each person the detector found: (metres to them, bearing rad left of the camera's
    # axis). The controller remembers where they stand (control/person_memory.py).
    people_at: tuple[tuple[float, float], ...] = ()
    # 1/s: how fast the centre window grows in the picture (perception/looming.py); None
    # when not measured.
    expansion: float | None = None
    # rad/s: how fast the centre window's content moves right in the picture
    # (perception/parallax.py); None when not measured.
    sweep: float | None = None
    # (left, right): the same for the side windows (perception/parallax.py, SideSweeps).
    side_sweeps: tuple[float | None, float | None] | None = None

    def as_tuple(self) -> tuple[float, float, float]:
        return self.left, self.centre, self.right


@dataclass(frozen=True, slots=True)
class PersonTrack:
    """The followed person as the camera saw them in the frame captured at ``t``."""
    t: float
    id: int  # the tracker's identity
    box: tuple[float, float, float, float]  # x0, y0, x1, y1 pixels
    seen: bool  # detected in this frame (False: the tracker's prediction)
    range_m: float | None  # from the box height; None when the box is cut by the picture
    bearing: float  # rad, right of the camera's axis
    heading: float | None  # rad, walking direction relative to the camera (E 0, N pi/2)
    source: str = ""
    cut_below: bool = False  # the box reaches the bottom of the picture (feet not seen)
    feet_angle: float | None = None  # rad below the camera's axis of the box's bottom edge
    # From the box's width, when the picture cuts the box's top: a standing person's head
    # leaves the picture only within about 1.2 m of a camera at 1 m.
    width_range_m: float | None = None
