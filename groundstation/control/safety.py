"""The safety supervisor: watches every stream the flight depends on and decides, each control
tick, whether the flight goes on, the drone holds still, lands, or is stopped.

All thresholds live in :class:`SafetyConfig` (``--safety FILE`` overrides them from YAML);
``docs/safety.md`` has the table of faults, responses and exit codes.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, fields
from pathlib import Path

import yaml

from ..errors import (BatteryError, CameraError, ConnectError, FlightError, GeofenceError,
                      GroundstationError, InterruptedFlight, MissionTimeoutError,
                      PerceptionError, UsageError)

# What the drone does about a trip.
CONTINUE, HOVER, LAND, DOWN, ESTOP, RECONNECT = (
    "continue", "hover", "land", "down", "estop", "reconnect")


@dataclass(frozen=True)
class SafetyConfig:
    """Thresholds of the safety supervisor (seconds, metres, volts, percent)."""
    link_quality_min: float = 50.0  # % first-try acks; below it for link_degraded_s: land
    link_degraded_s: float = 1.0
    telemetry_hold_s: float = 0.3  # pose older than this: hold still
    telemetry_lost_s: float = 1.5  # older than this while the link is up: land
    frame_max_age_s: float = 0.5  # no new frame for this long: vision lost, hold still
    frozen_s: float = 1.0  # the same picture for this long: vision lost
    perception_max_age_s: float = 0.5  # no fresh estimate (frames arriving): vision lost
    vision_grace_s: float = 2.0  # vision lost this long while holding still: land
    battery_low_v: float = 3.45  # V, mean over 1 s under load: low, finish or land soon
    battery_critical_v: float = 3.25  # V, every reading for 0.3 s: land now
    low_battery_finish_m: float = 3.0  # with a low battery, go on only if the goal is this near
    geofence_margin_m: float = 0.5  # estimate this far outside the free space: land
    # The walls' correction of the estimate spanning this much within estimate_jump_s: the
    # Flow deck's estimate is failing (a drift moves it slowly, and once after a corner; a
    # failing one throws it about, and the corrected pose stays inside the map): land.
    estimate_jump_m: float = 1.2
    estimate_jump_s: float = 5.0
    reconnect_s: float = 10.0  # after a dropped link, try to reconnect this long
    max_distance_m: float = 100.0  # an obstacle distance above this is not a measurement

    @classmethod
    def load(cls, path: str | Path) -> "SafetyConfig":
        """Read overrides from a YAML mapping of the field names above."""
        try:
            data = yaml.safe_load(Path(path).read_text(encoding="utf-8"))
        except FileNotFoundError:
            raise UsageError(f"{path}: no such safety config file") from None
        except (OSError, UnicodeDecodeError, yaml.YAMLError) as e:
            raise UsageError(f"{path}: cannot read the safety config "
                             f"({str(e).splitlines()[0]})") from None
        if data is None:
            return cls()
        if not isinstance(data, dict):
            raise UsageError(f"{path}: expected a mapping of threshold names to numbers")
        known = {f.name for f in fields(cls)}
        values = {}
        for key, value in data.items():
            if key not in known:
                raise UsageError(f"{path}: unknown threshold {key!r}; known: "
                                 f"{', '.join(sorted(known))}")
            if isinstance(value, bool) or not isinstance(value, (int, float)) or \
                    not math.isfinite(value) or value < 0:
                raise UsageError(f"{path}: {key} must be a number ≥ 0, got {value!r}")
            values[key] = float(value)
        cfg = cls(**values)
        if cfg.battery_critical_v >= cfg.battery_low_v:
            raise UsageError(f"{path}: battery_critical_v must be below battery_low_v")
        return cfg


@dataclass
class Trip(Exception):
    """A reason to end the flight: ``what`` happened; ``action`` says what the drone does."""
    error: type[GroundstationError]
    what: str
    action: str
    exit_code: int | None = None

    def __str__(self) -> str:
        return self.what


@dataclass
class Observed:
    """What the supervisor sees at one tick (all times on the loop's clock)."""
    now: float
    connected: bool
    lost_reason: str
    link_quality: float | None
    pose: object  # Pose | None
    status: object  # Status | None
    camera: object  # CameraHealth | None
    distances: object  # WindowDistances | None
    goal_m: float  # distance left to the goal
    limit_s: float
    flight_s: float
    correction_spread_m: float = 0.0  # Relocaliser.spread over estimate_jump_s


class Supervisor:
    def __init__(self, cfg: SafetyConfig, m):
        self.cfg = cfg
        self.map = m
        self.interrupts = 0
        self.terminated = False
        self._degraded_since: float | None = None
        self._vision_lost_since: float | None = None
        self._vbat: list[tuple[float, float]] = []
        self.low_battery = False
        self.holding = ""  # why the drone is holding still, if it is

    # signals -------------------------------------------------------------------------
    def interrupt(self) -> None:
        self.interrupts += 1

    def terminate(self) -> None:
        self.terminated = True

    # the check -------------------------------------------------------------------------
    def check(self, o: Observed) -> str:
        """CONTINUE or HOVER; raises :class:`Trip` for anything that ends the flight."""
        cfg = self.cfg
        if self.interrupts >= 2:
            raise Trip(InterruptedFlight, "interrupted twice", ESTOP, 131)
        if self.interrupts == 1:
            raise Trip(InterruptedFlight, "interrupted (Ctrl-C)", LAND, 130)
        if self.terminated:
            raise Trip(InterruptedFlight, "terminated (SIGTERM)", LAND, 143)
        if not o.connected:
            raise Trip(ConnectError, f"link lost ({o.lost_reason or 'the drone stopped answering'})",
                       RECONNECT)
        st = o.status
        if st is not None and (st.crashed or st.locked):
            raise Trip(FlightError, "the Crazyflie reports a crash" if st.crashed else
                       "the Crazyflie locked its motors", DOWN)
        if o.link_quality is not None and o.link_quality < cfg.link_quality_min:
            self._degraded_since = self._degraded_since if self._degraded_since is not None \
                else o.now
            if o.now - self._degraded_since >= cfg.link_degraded_s:
                raise Trip(ConnectError, f"link quality {o.link_quality:.0f} % for "
                           f"{cfg.link_degraded_s:g} s (below {cfg.link_quality_min:g} %)", LAND)
        else:
            self._degraded_since = None
        pose_age = math.inf if o.pose is None else o.now - o.pose.t
        if pose_age > cfg.telemetry_lost_s:
            raise Trip(ConnectError, f"no position telemetry for {pose_age:.1f} s", LAND)
        if st is not None:
            self._vbat = [(t, v) for t, v in self._vbat if o.now - t <= 1.0] + [(o.now, st.vbat)]
            vbat = sum(v for _, v in self._vbat) / len(self._vbat)
            # Critical: every reading of the last 0.3 s under the line (a load spike is one
            # reading); low: the 1 s mean under its line.
            recent = max(v for t, v in self._vbat if o.now - t <= 0.3)
            if recent < cfg.battery_critical_v or st.pm_state == 4:
                raise Trip(BatteryError, f"battery critical ({recent:.2f} V)", LAND)
            if (vbat < cfg.battery_low_v or st.pm_state == 3) and not self.low_battery:
                self.low_battery = True
                if o.goal_m > cfg.low_battery_finish_m:
                    raise Trip(BatteryError, f"battery low ({vbat:.2f} V)" + (
                        f", {o.goal_m:.1f} m from the goal" if math.isfinite(o.goal_m) else ""),
                        LAND)
        if o.pose is not None and not self.map.is_free(o.pose.x, o.pose.y,
                                                       margin=-cfg.geofence_margin_m):
            raise Trip(GeofenceError, f"position estimate ({o.pose.x:.2f}, {o.pose.y:.2f}) is "
                       f"outside the map by more than {cfg.geofence_margin_m:g} m", LAND)
        if o.correction_spread_m > cfg.estimate_jump_m:
            raise Trip(GeofenceError, f"position estimate failing: the walls moved it "
                       f"{o.correction_spread_m:.1f} m within {cfg.estimate_jump_s:g} s", LAND)
        if o.flight_s > o.limit_s:
            raise Trip(MissionTimeoutError, f"not at the goal after {o.limit_s:.0f} s "
                       f"({o.goal_m:.1f} m to go)", LAND)
        vision = self._vision_problem(o)
        if vision:
            self._vision_lost_since = self._vision_lost_since if self._vision_lost_since \
                is not None else o.now
            if o.now - self._vision_lost_since >= cfg.vision_grace_s:
                error = PerceptionError if vision.startswith("no obstacle") else CameraError
                raise Trip(error, vision, LAND)
            self.holding = vision
            return HOVER
        self._vision_lost_since = None
        if pose_age > cfg.telemetry_hold_s:
            self.holding = f"position telemetry {pose_age:.1f} s old"
            return HOVER
        self.holding = ""
        return CONTINUE

    def _vision_problem(self, o: Observed) -> str:
        cfg, cam = self.cfg, o.camera
        if cam is None:
            return ""
        if cam.ended:
            return f"camera stopped ({cam.error or 'no more frames'})"
        age = cam.age(o.now)
        if age > cfg.frame_max_age_s:
            return f"no camera frame for {age:.1f} s"
        if cam.dark_since is not None and o.now - cam.dark_since >= cfg.frozen_s:
            return f"camera picture black for {o.now - cam.dark_since:.1f} s (no video signal)"
        if cam.frozen_since is not None and o.now - cam.frozen_since >= cfg.frozen_s:
            return f"camera picture frozen for {o.now - cam.frozen_since:.1f} s"
        d = o.distances
        if d is None or o.now - d.t > cfg.perception_max_age_s:
            return "no obstacle estimate for {:.1f} s".format(
                math.inf if d is None else o.now - d.t)
        return ""

    def check_estimate(self, values: tuple[float, float, float], source: str) -> None:
        """Perception health: NaN, negative or absurd distances are a failure, not data."""
        for v in values:
            if math.isnan(v) or v < 0 or (math.isfinite(v) and v > self.cfg.max_distance_m):
                raise Trip(PerceptionError, f"{source} returned {values}: not a distance", LAND)
