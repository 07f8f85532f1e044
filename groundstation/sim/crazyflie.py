"""The simulated Crazyflie: the firmware's CRTP services over the flight model.

One ``SimCrazyflie`` is one drone. It knows nothing about transports: a link (the in-process
cflib driver in ``link.py`` or the UDP server in ``udp.py``) feeds it packets with
:meth:`SimCrazyflie.handle_packet` and receives its replies and log data through a sink.
Time is the simulator's own: :meth:`advance_to` steps the physics on a fixed grid of
``DT`` seconds, either from a real-time runner thread (:meth:`start_realtime`) or from the
lockstep event loop (``clock.py``) that runs flights faster than real time.

Firmware behaviour reproduced (crazyflie-firmware 2025.x, CRTP protocol 12):
- link control: echo, "Bitcraze Crazyflie" source, null packets; platform protocol version;
- log: TOC v2, blocks (create/append/start/stop/delete/reset) with 24-bit ms timestamps;
- param: TOC v2, read, write (read-only refused: no echo), default values;
- memory: no memories;
- generic commander: stop, hover, velocity world, z-distance, position; notify-setpoint-stop;
- legacy commander: roll/pitch/yawrate/thrust, zero thrust stops the motors;
- high-level commander: takeoff, land, go_to (smooth polynomials, or linear at constant
  speed), stop, group mask;
- supervisor: state bitfield, arming (auto-arm by default, as a brushed CF2.x), emergency stop,
  emergency-stop watchdog, crash recovery; the commander watchdog (level after 500 ms without
  low-level setpoints, lock after 2 s in flight until a reboot);
- Flow deck / Multi-ranger presence as deck.* params; pm.* battery; range.* distances.
Unknown or malformed packets are counted in :attr:`stats` and otherwise ignored.
"""
from __future__ import annotations

import collections
import heapq
import itertools
import math
import random
import struct
import threading
import time
from dataclasses import dataclass
from typing import Callable, Protocol

from .dynamics import CRASH_SPEED, G, TAU_XY, TAU_Z, Battery, Body, FlowEstimate, Target
from .radio import Radio
from .toc import LOG_TYPES, build_log_toc, build_param_toc, pack_value

DT = 0.005  # physics step, s (200 Hz)
PROTOCOL_VERSION = 12
FIRMWARE_VERSION = "2025.02-sim"
WDT_LEVEL_S = 0.5
WDT_LOCK_S = 2.0
ESTOP_WDT_S = 1.0
Z_GAIN = 4.0  # 1/s: altitude hold's response to a height setpoint (0.25 s time constant)
RANGE_NONE_MM = 8000  # what range.* reports with nothing in sight (beyond the sensor's reach)

# Ports (cflib.crtp.crtpstack.CRTPPort)
CONSOLE, PARAM, LEGACY, MEM, LOG, LOCALIZATION, GENERIC, HIGHLEVEL, SUPERVISOR, PLATFORM, LINK = \
    0, 2, 3, 4, 5, 6, 7, 8, 9, 13, 15

# supervisor.info bits (firmware supervisor.h)
CAN_BE_ARMED, IS_ARMED, AUTO_ARM, CAN_FLY, IS_FLYING, IS_TUMBLED, IS_LOCKED, IS_CRASHED, \
    HL_ACTIVE, HL_FINISHED, HL_DISABLED = (1 << i for i in range(11))

ERRNO = {"ENOENT": 2, "E2BIG": 7, "ENOMEM": 12, "EEXIST": 17, "EINVAL": 22}
MAX_LOG_BLOCKS = 16
MAX_LOG_PAYLOAD = 26


class World(Protocol):
    """What the simulated world tells the drone (``sim.world.MapWorld`` builds one from a map)."""

    def advance_to(self, t: float) -> None:
        """Move what moves in the world (people) on to simulated time ``t``."""

    def collision(self, x: float, y: float, z: float) -> str | None:
        """A description of what the drone at (x, y, z) touches, or None."""

    def ranges(self, x: float, y: float, z: float, yaw_deg: float) -> dict[str, float]:
        """Distances in metres to the nearest surface: front, back, left, right, up."""


class OpenSpace:
    """A floor and nothing else: the default world."""

    def advance_to(self, t):
        pass

    def collision(self, x, y, z):
        return None

    def ranges(self, x, y, z, yaw_deg):
        return {}


@dataclass
class Trajectory:
    """A smooth point-to-point motion of the high-level commander (quintic per axis: zero
    velocity and acceleration at the goal), holding the goal afterwards."""
    t0: float
    duration: float
    coeffs: list  # per axis x, y, z: 6 coefficients
    yaw0: float
    yaw1: float
    kind: str  # takeoff | land | goto | linear

    @classmethod
    def plan(cls, t0, start, vel, acc, goal, yaw0, yaw1, duration, kind) -> "Trajectory":
        T = max(duration, 1e-3)
        if kind == "linear":  # go_to(linear=True): straight at constant speed, then hold
            coeffs = [[p0, (p1 - p0) / T, 0, 0, 0, 0] for p0, p1 in zip(start, goal)]
            return cls(t0, T, coeffs, yaw0, yaw1, kind)
        coeffs = []
        for p0, v0, a0, p1 in zip(start, vel, acc, goal):
            d = p1 - p0
            coeffs.append([p0, v0, a0 / 2,
                           (20 * d - 12 * v0 * T - 3 * a0 * T * T) / (2 * T ** 3),
                           (-30 * d + 16 * v0 * T + 3 * a0 * T * T) / (2 * T ** 4),
                           (12 * d - 6 * v0 * T - a0 * T * T) / (2 * T ** 5)])
        return cls(t0, T, coeffs, yaw0, yaw1, kind)

    def finished(self, t: float) -> bool:
        return t - self.t0 >= self.duration

    def sample(self, t: float) -> tuple[list[float], list[float], float]:
        tau = min(max(t - self.t0, 0.0), self.duration)
        pos, vel = [], []
        for c in self.coeffs:
            pos.append(sum(c[k] * tau ** k for k in range(6)))
            vel.append(sum(k * c[k] * tau ** (k - 1) for k in range(1, 6)) if tau < self.duration
                       else 0.0)
        s = tau / self.duration
        dyaw = (self.yaw1 - self.yaw0 + 180.0) % 360.0 - 180.0
        return pos, vel, self.yaw0 + dyaw * s


@dataclass
class LogBlock:
    ident: int
    items: list  # (variable, fetch type code)
    period: float = 0.0
    next_due: float = 0.0
    started: bool = False

    def payload_size(self) -> int:
        return sum(struct.calcsize(LOG_TYPES[f]) for _, f in self.items)


@dataclass
class LowLevelSetpoint:
    kind: str  # stop | hover | velocity | zdistance | position | attitude
    values: tuple
    received: float


class SimCrazyflie:
    """A simulated Crazyflie 2.x with a Flow deck.

    Parameters: ``seed`` makes drift and noise reproducible; ``start`` is the true
    (x, y, z, yaw°) at boot; ``flow_deck`` / ``multiranger`` set the deck.* params;
    ``world`` reports collisions and ranges; ``battery_soc`` is the charge at boot;
    ``auto_reboot`` power-cycles a locked or crashed drone on the floor when a new client
    connects after a pause (what a person does between scripts).
    """

    def __init__(self, seed: int = 0, *, start=(0.0, 0.0, 0.0, 0.0), flow_deck: bool = True,
                 multiranger: bool = False, world: World | None = None,
                 battery_soc: float = 1.0, auto_reboot: bool = False, name: str = "cf"):
        self.name = name
        self.seed = seed
        self.world = world or OpenSpace()
        self.flow_deck = flow_deck
        self.multiranger = multiranger
        self.auto_reboot = auto_reboot
        self._start = start
        self._battery_soc = battery_soc
        self._lock = threading.RLock()
        self._sinks: list[Callable[[int, bytes], None]] = []
        self._runner: threading.Thread | None = None
        self._runner_stop = threading.Event()
        self.stats: collections.Counter = collections.Counter()
        self.events: list[tuple[float, str]] = []  # (sim time, what happened): crashes, locks...
        self.t = 0.0
        self.radio = Radio(seed)
        self._in_flight: list = []  # delayed packets: (due, order, "up"|"down", header, data)
        self._order = itertools.count()
        self._boot()

    # ------------------------------------------------------------------ lifecycle
    def _boot(self) -> None:
        """Power on: everything but the battery charge and the world starts afresh."""
        self.rng = random.Random(self.seed)
        x, y, z, yaw = self._start
        self.body = Body(x=x, y=y, z=z, yaw=yaw, on_ground=z <= 0.01)
        self.estimate = FlowEstimate(self.rng)
        self.estimate.initial = (0.0, 0.0, 0.0, 0.0)
        self.estimate.reset(self.body)
        self.estimate.flow_ok = self.flow_deck
        self.battery = Battery(soc=self._battery_soc if not hasattr(self, "battery")
                               else self.battery.soc)
        self.boot_time = self.t
        self.log_toc = build_log_toc(self)
        self.param_toc = build_param_toc(
            {"deck.bcFlow2": int(self.flow_deck), "deck.bcMultiranger": int(self.multiranger)},
            {"stabilizer.stop": self._on_stabilizer_stop,
             "kalman.resetEstimation": self._on_reset_estimation,
             "motion.disable": self._on_motion_disable})
        self._params = {f"{p.group}.{p.name}": p for p in self.param_toc.items}
        self._param_defaults = [p.value for p in self.param_toc.items]
        self.blocks: dict[int, LogBlock] = {}
        self.ll: LowLevelSetpoint | None = None
        self.ll_active = False
        self.hl: Trajectory | None = None
        self.hl_group_mask = 0
        self.last_setpoint = -math.inf
        self.armed = False
        self.locked = False
        self.crashed = False
        self.crash_reason = ""
        self.estop_deadline = math.inf
        self.low_power_since: float | None = None
        self.last_packet_time = -math.inf
        self._level_reported = False
        self.target = Target(motors=False)

    def reboot(self) -> None:
        """Power-cycle: what a person does after a lock or a crash."""
        with self._lock:
            self._start = (self.body.x, self.body.y, 0.0, self.body.yaw)
            self._boot()
            self._event("rebooted")

    def add_sink(self, sink: Callable[[int, bytes], None]) -> None:
        with self._lock:
            self._sinks.append(sink)

    def remove_sink(self, sink) -> None:
        with self._lock:
            if sink in self._sinks:
                self._sinks.remove(sink)

    def _emit(self, header: int, data: bytes) -> None:
        """A packet to the ground, through the radio (which may lose or delay it)."""
        if self._through_radio("down", header, data):
            self._to_sinks(header, data)

    def _through_radio(self, way: str, header: int, data: bytes) -> bool:
        """True when the packet goes through now; lost ones are counted, delayed ones queued
        for ``_step`` to deliver in simulated time."""
        if not self.radio.transmit():
            self.stats[f"lost_{way}"] += 1
            return False
        if self.radio.delay_s > 0:
            heapq.heappush(self._in_flight, (self.t + self.radio.delay_s, next(self._order),
                                             way, header, bytes(data)))
            return False
        return True

    def _to_sinks(self, header: int, data: bytes) -> None:
        for sink in list(self._sinks):
            sink(header, bytes(data))

    def _event(self, what: str) -> None:
        self.events.append((round(self.t, 3), what))

    # ------------------------------------------------------------------ time
    def advance_to(self, t: float) -> None:
        """Step physics (and due log blocks) up to time ``t`` (s since power-on)."""
        with self._lock:
            while self.t + DT <= t + 1e-9:
                self._step()

    def next_event_time(self) -> float:
        """When the next packet will be sent on the simulator's own initiative."""
        with self._lock:
            dues = [b.next_due for b in self.blocks.values() if b.started]
            if self._in_flight:
                dues.append(self._in_flight[0][0])
            return min(dues) if dues else math.inf

    def start_realtime(self, speed: float = 1.0) -> "SimCrazyflie":
        """Run the physics in a background thread at ``speed`` × wall time."""
        if self._runner:
            return self
        self._runner_stop.clear()
        t_wall0, t_sim0 = time.monotonic(), self.t
        self._realtime_origin = (t_wall0, t_sim0, speed)

        def run():
            while not self._runner_stop.is_set():
                self.advance_to(t_sim0 + (time.monotonic() - t_wall0) * speed)
                self._runner_stop.wait(DT / 2)

        self._runner = threading.Thread(target=run, name=f"sim-{self.name}", daemon=True)
        self._runner.start()
        return self

    def wall_at(self, t_sim: float) -> float:
        """The ``time.monotonic()`` at which a real-time simulator reaches ``t_sim``."""
        t_wall0, t_sim0, speed = self._realtime_origin
        return t_wall0 + (t_sim - t_sim0) / speed

    def stop_realtime(self) -> None:
        if self._runner:
            self._runner_stop.set()
            self._runner.join(timeout=2)
            self._runner = None

    @property
    def timestamp_ms(self) -> int:
        return int((self.t - self.boot_time) * 1000) & 0xFFFFFF

    # ------------------------------------------------------------------ state
    @property
    def flying(self) -> bool:
        return self.body.motors and not self.body.on_ground

    def supervisor_info(self) -> int:
        auto_arm = True
        armed = self.armed or auto_arm
        bad = self.locked or self.crashed
        bits = (0 if bad else CAN_BE_ARMED) | (IS_ARMED if armed and not bad else 0)
        bits |= AUTO_ARM if auto_arm else 0
        bits |= CAN_FLY if armed and not bad else 0  # the firmware lets a drone without Flow deck fly
        bits |= IS_FLYING if self.flying else 0
        bits |= IS_LOCKED if self.locked else 0
        bits |= IS_CRASHED if self.crashed else 0
        if self._param("commander.enHighLevel") == 0:
            bits |= HL_DISABLED
        elif self.hl is not None and not self.ll_active:
            bits |= HL_FINISHED if self.hl.finished(self.t) else HL_ACTIVE
        return bits

    def _param(self, name: str) -> float:
        return self._params[name].value

    def log_value(self, group: str, name: str) -> float:
        b, est, bat = self.body, self.estimate, self.battery
        ex, ey, ez, eyaw = est.position(b)
        rot = math.radians(est.rotation_deg() + est.yaw_offset)
        evx = b.vx * math.cos(rot) - b.vy * math.sin(rot)
        evy = b.vx * math.sin(rot) + b.vy * math.cos(rot)
        cy, sy = math.cos(math.radians(b.yaw)), math.sin(math.radians(b.yaw))
        a_fwd, a_left = b.ax * cy + b.ay * sy, -b.ax * sy + b.ay * cy
        pitch = -math.degrees(math.atan2(a_fwd, G))  # the firmware's sign: nose down < 0
        roll = math.degrees(math.atan2(a_left, G))
        key = f"{group}.{name}"
        if group == "stateEstimate" or group == "ctrltarget":
            v = {"x": ex, "y": ey, "z": ez, "vx": evx, "vy": evy, "vz": b.vz, "ax": b.ax / G,
                 "ay": b.ay / G, "az": b.az / G, "roll": roll, "pitch": -pitch, "yaw": eyaw,
                 "qx": 0.0, "qy": 0.0, "qz": math.sin(math.radians(eyaw) / 2),
                 "qw": math.cos(math.radians(eyaw) / 2)}
            if group == "ctrltarget":
                return self._ctrl_target(name, v)
            return v[name]
        if group == "stabilizer":
            return {"roll": roll, "pitch": pitch, "yaw": eyaw,
                    "thrust": b.thrust * 36000.0}[name]
        if group == "kalman":
            bvx, bvy = b.vx * cy + b.vy * sy, -b.vx * sy + b.vy * cy
            return {"stateX": ex, "stateY": ey, "stateZ": ez, "statePX": bvx, "statePY": bvy,
                    "statePZ": b.vz}.get(name, est.variance)
        if group == "pm":
            v = bat.voltage()
            return {"vbat": v, "vbatMV": v * 1000, "extVbat": 0.0, "chargeCurrent": 0.0,
                    "state": self._pm_state(), "batteryLevel": bat.level()}[name]
        if group == "range":
            if name == "zrange":
                return min(b.z / max(math.cos(math.radians(roll)) * math.cos(math.radians(pitch)),
                                     0.5), 4.0) * 1000 if self.flow_deck else 0
            if not self.multiranger:
                return 0
            r = self.world.ranges(b.x, b.y, b.z, b.yaw).get(name)
            return RANGE_NONE_MM if r is None else min(r * 1000.0, RANGE_NONE_MM)
        if group == "supervisor":
            return self.supervisor_info()
        if group == "sys":
            return {"canfly": int(bool(self.supervisor_info() & CAN_FLY)),
                    "isFlying": int(self.flying), "isTumbled": 0}[name]
        if group == "acc":
            return {"x": a_fwd / G, "y": a_left / G, "z": 1.0 + (b.az / G if b.motors else 0)}[name]
        if group == "gyro":
            return {"x": 0.0, "y": 0.0, "z": b.yaw_rate}[name]
        if group == "baro":
            return {"asl": 50.0 + b.z, "temp": 22.0, "pressure": 1007.0 - b.z * 0.12}[name]
        if group == "motor":
            return b.thrust * 36000.0 if b.motors else 0.0
        if group == "motion":
            if not self.flow_deck:
                return 0
            return {"deltaX": b.vx * 10, "deltaY": b.vy * 10, "shutter": 1200, "maxRaw": 120,
                    "minRaw": 40, "Rawsum": 80, "outlierCount": 0, "squal": 80,
                    "std": 0.5}.get(name, 0)
        if group == "radio":
            return {"rssi": 40, "isConnected": 1}[name]
        raise KeyError(key)

    def _ctrl_target(self, name, state):
        sp = self.ll
        if sp and sp.kind == "position":
            x, y, z, yaw = sp.values
            return {"x": x, "y": y, "z": z, "yaw": yaw}.get(name, 0.0)
        if sp and sp.kind == "hover":
            vx, vy, _, z = sp.values
            return {"vx": vx, "vy": vy, "z": z}.get(name, 0.0)
        return state.get(name, 0.0) if name in ("x", "y", "z", "yaw") else 0.0

    def _pm_state(self) -> int:
        v = self.battery.voltage()
        if v < self._param("pm.criticalLowVoltage"):
            return 4  # shutdown
        if self.low_power_since is not None and self.t - self.low_power_since > 5.0:
            return 3  # low power
        return 0  # on battery

    # ------------------------------------------------------------------ param hooks
    def _on_stabilizer_stop(self, value: float) -> None:
        if value:
            self._event("stabilizer.stop: motors stopped")
            self.ll = LowLevelSetpoint("stop", (), self.t)
            self.ll_active = True

    def _on_reset_estimation(self, value: float) -> None:
        if value:
            p = self._params
            self.estimate.initial = (p["kalman.initialX"].value, p["kalman.initialY"].value,
                                     p["kalman.initialZ"].value,
                                     math.degrees(p["kalman.initialYaw"].value))  # param in rad
            self.estimate.reset(self.body)

    def _on_motion_disable(self, value: float) -> None:
        self.estimate.flow_ok = self.flow_deck and not value

    # ------------------------------------------------------------------ physics step
    def _step(self) -> None:
        t = self.t + DT
        self.t = t
        while self._in_flight and self._in_flight[0][0] <= t + 1e-9:  # delayed packets arrive
            _, _, way, header, data = heapq.heappop(self._in_flight)
            self._receive(header, data) if way == "up" else self._to_sinks(header, data)
        target = self._commander_target(t)
        self.target = target
        impact = self.body.step(DT, target)
        self.estimate.step(DT, self.body)
        self.battery.step(DT, self.body)
        self.world.advance_to(t)
        if impact is not None and impact > CRASH_SPEED and not self.crashed:
            self._crash(f"hit the floor at {impact:.1f} m/s")
        if not self.crashed and (self.body.motors or not self.body.on_ground):
            hit = self.world.collision(self.body.x, self.body.y, self.body.z)
            if hit:
                self.body.vx = self.body.vy = 0.0  # stopped by what it hit; now it falls
                self._crash(hit)
        v = self.battery.voltage()
        if v < self._param("pm.lowVoltage"):
            self.low_power_since = self.low_power_since if self.low_power_since is not None else t
        else:
            self.low_power_since = None
        if self.body.motors and v < self._param("pm.criticalLowVoltage") and not self.locked:
            self._lock_drone("battery empty: the firmware shut the motors down")
        for block in self.blocks.values():
            if block.started and block.next_due <= t + 1e-9:
                self._send_block(block)
                block.next_due += block.period
                if block.next_due <= t:  # never queue a backlog of log packets
                    block.next_due = t + block.period

    def _crash(self, reason: str) -> None:
        self.crashed = True
        self.crash_reason = reason
        self._end_flight(f"crash: {reason}")

    def _lock_drone(self, reason: str) -> None:
        self.locked = True
        self._end_flight(f"locked: {reason}")

    def _end_flight(self, event: str) -> None:
        """Crashed or locked: the commanders are reset and every setpoint ignored."""
        self.hl = None
        self.ll = None
        self.ll_active = False
        self._event(event)

    def _commander_target(self, t: float) -> Target:
        """The firmware's commander arbitration, watchdog and supervisor, as one Target."""
        off = Target(motors=False)
        if t > self.estop_deadline and not self.locked:
            self._lock_drone("emergency-stop watchdog expired")
        if self.locked or self.crashed:
            return off
        if self.ll_active and self.ll is not None:
            age = t - self.ll.received
            if age > WDT_LOCK_S and self.flying:
                self._lock_drone("commander watchdog: no setpoint for 2 s in flight")
                return off
            if age > WDT_LEVEL_S:
                if not self._level_reported and self.flying:
                    self._event("commander watchdog: levelled (no setpoint for 500 ms)")
                    self._level_reported = True
                return self._level_target()
            self._level_reported = False
            return self._low_level_target(self.ll)
        if self.hl is not None and self._param("commander.enHighLevel"):
            return self._hl_target(t)
        if self.flying:  # nobody commands an airborne drone: same watchdog from the last setpoint
            age = t - self.last_setpoint
            if age > WDT_LOCK_S:
                self._lock_drone("commander watchdog: no setpoint for 2 s in flight")
                return off
            return self._level_target()
        return off

    def _level_target(self) -> Target:
        b = self.body
        z_vel = 0.0
        if self.ll and self.ll.kind == "hover":
            z_vel = self._z_velocity(self.ll.values[3])
        elif self.ll and self.ll.kind == "position":
            z_vel = self._z_velocity(self.ll.values[2])
        return Target(xy=(-0.3 * b.vx, -0.3 * b.vy), xy_is_acc=True, z=z_vel)

    def _z_velocity(self, z_sp: float) -> float:
        return max(-1.0, min(1.0, (z_sp - self.body.z) * Z_GAIN))

    def _est_to_world(self, vx: float, vy: float) -> tuple[float, float]:
        rot = -math.radians(self.estimate.rotation_deg() + self.estimate.yaw_offset)
        return vx * math.cos(rot) - vy * math.sin(rot), vx * math.sin(rot) + vy * math.cos(rot)

    def _position_velocity(self, goal, feedforward=(0.0, 0.0, 0.0)) -> tuple[float, float, float]:
        ex, ey, ez, _ = self.estimate.position(self.body)
        kp = self._param("posCtlPid.xKp")
        vmax, zmax = self._param("posCtlPid.xyVelMax"), self._param("posCtlPid.zVelMax")
        vx = feedforward[0] + kp * (goal[0] - ex)
        vy = feedforward[1] + kp * (goal[1] - ey)
        sp = math.hypot(vx, vy)
        if sp > vmax and not any(feedforward):
            vx, vy = vx * vmax / sp, vy * vmax / sp
        vz = max(-zmax, min(zmax, feedforward[2] + self._param("posCtlPid.zKp") * (goal[2] - ez)))
        wx, wy = self._est_to_world(vx, vy)
        return wx, wy, vz

    def _yaw_rate_to(self, yaw_goal: float) -> float:
        _, _, _, eyaw = self.estimate.position(self.body)
        err = (yaw_goal - eyaw + 180.0) % 360.0 - 180.0
        return max(-200.0, min(200.0, 6.0 * err))

    def _low_level_target(self, sp: LowLevelSetpoint) -> Target:
        b = self.body
        if sp.kind == "stop":
            return Target(motors=False)
        if sp.kind == "hover":
            vx, vy, yaw_rate, z = sp.values
            c, s = math.cos(math.radians(b.yaw)), math.sin(math.radians(b.yaw))
            return Target(xy=(vx * c - vy * s, vx * s + vy * c), z=self._z_velocity(z),
                          yaw_rate=yaw_rate)
        if sp.kind == "velocity":
            vx, vy, vz, yaw_rate = sp.values
            return Target(xy=self._est_to_world(vx, vy), z=vz, yaw_rate=yaw_rate)
        if sp.kind == "position":
            x, y, z, yaw = sp.values
            wx, wy, vz = self._position_velocity((x, y, z))
            return Target(xy=(wx, wy), z=vz, yaw_rate=self._yaw_rate_to(yaw))
        if sp.kind in ("zdistance", "attitude"):
            roll, pitch, yaw_rate, zt = sp.values
            c, s = math.cos(math.radians(b.yaw)), math.sin(math.radians(b.yaw))
            a_fwd = G * math.tan(math.radians(max(-30.0, min(30.0, pitch))))
            a_left = -G * math.tan(math.radians(max(-30.0, min(30.0, roll))))
            axy = (a_fwd * c - a_left * s, a_fwd * s + a_left * c)
            if sp.kind == "zdistance":
                return Target(xy=axy, xy_is_acc=True, z=self._z_velocity(zt), yaw_rate=yaw_rate)
            thrust = zt  # legacy: 0..65535, ~36000 hovers
            return Target(xy=axy, xy_is_acc=True, z=G * (thrust / 36000.0 - 1.0), z_is_acc=True,
                          yaw_rate=yaw_rate)
        return Target(motors=False)

    def _hl_target(self, t: float) -> Target:
        traj = self.hl
        pos, vel, yaw = traj.sample(t)
        if traj.kind == "land" and traj.finished(t) and self.body.z < 0.05:
            self.hl = None  # landed: the firmware idles the motors and the user stops them
            return Target(motors=False)
        # Feed forward the trajectory's velocity, and its acceleration through the velocity
        # lag, as the firmware's controller feeds forward the planner's full state.
        _, vel_next, _ = traj.sample(t + DT)
        lag = (TAU_XY, TAU_XY, TAU_Z)
        ff = tuple(v + tau * (vn - v) / DT for v, vn, tau in zip(vel, vel_next, lag))
        wx, wy, vz = self._position_velocity(pos, ff)
        return Target(xy=(wx, wy), z=vz, yaw_rate=self._yaw_rate_to(yaw))

    # ------------------------------------------------------------------ packets in
    def handle_packet(self, header: int, data: bytes) -> None:
        """One CRTP packet from the ground (header byte, payload), through the radio."""
        with self._lock:
            if self._through_radio("up", header, data):
                self._receive(header, data)

    def _receive(self, header: int, data: bytes) -> None:
        port, channel = (header >> 4) & 0x0F, header & 0x03
        with self._lock:
            self.stats["packets"] += 1
            handler = self._handlers.get(port)
            try:
                if handler is None or not handler(self, channel, data):
                    self.stats["unknown"] += 1
            except (struct.error, IndexError, ValueError, KeyError, OverflowError,
                    UnicodeDecodeError):
                self.stats["malformed"] += 1
            if port != LINK or channel != 0:
                self.last_packet_time = self.t

    def _link(self, ch: int, d: bytes) -> bool:
        if ch == 0:  # echo
            self._emit(LINK << 4 | 0, d)
        elif ch == 1:  # source: the magic that cflib checks on connect
            if self.auto_reboot and (self.locked or self.crashed) and self.body.on_ground \
                    and self.t - self.last_packet_time > 1.0:
                self.reboot()
            self._emit(LINK << 4 | 1, b"Bitcraze Crazyflie")
            self._emit(CONSOLE << 4, b"SYS: Crazyflie 2.1 (groundstation sim)\n")
        elif ch == 3:  # null packet (the UDP driver's scan probe)
            self._emit(0xFF, b"")
        else:
            return ch == 2  # sink: swallowed
        return True

    def _platform(self, ch: int, d: bytes) -> bool:
        if ch == 1:
            if d[0] == 0:
                self._emit(PLATFORM << 4 | 1, bytes([0, PROTOCOL_VERSION]))
            elif d[0] == 1:
                self._emit(PLATFORM << 4 | 1, bytes([1]) + FIRMWARE_VERSION.encode())
            else:
                return False
            return True
        if ch == 0:
            if d[0] == 1:  # legacy arming request
                self._arm(bool(d[1]))
            elif d[0] == 2:
                self._recover()
            elif d[0] not in (0, 3):
                return False
            return True
        return ch == 2  # app channel: accepted, unused

    def _toc_request(self, port: int, toc, d: bytes) -> bool:
        if d[0] == 3:  # info v2
            self._emit(port << 4, struct.pack("<BHI", 3, len(toc.items), toc.crc()) + b"\x10\x10")
        elif d[0] == 2:  # item v2
            reply = toc.item_reply(struct.unpack("<H", d[1:3])[0])
            if reply is None:
                self.stats["malformed"] += 1
                return True
            self._emit(port << 4, bytes([2]) + reply)
        else:
            return False
        return True

    def _param_port(self, ch: int, d: bytes) -> bool:
        if ch == 0:
            return self._toc_request(PARAM, self.param_toc, d)
        if ch == 1:  # read
            ident = struct.unpack("<H", d[:2])[0]
            if ident >= len(self.param_toc.items):
                self._emit(PARAM << 4 | 1, d[:2] + bytes([ERRNO["ENOENT"]]))
                return True
            self._emit(PARAM << 4 | 1, d[:2] + b"\0" + self.param_toc.items[ident].encode())
            return True
        if ch == 2:  # write
            ident = struct.unpack("<H", d[:2])[0]
            if ident >= len(self.param_toc.items):
                self.stats["malformed"] += 1
                return True
            p = self.param_toc.items[ident]
            if p.read_only:
                self.stats["refused_read_only"] += 1
                return True
            (value,) = struct.unpack(p.fmt, d[2:2 + struct.calcsize(p.fmt)])
            p.value = value
            if p.on_write:
                p.on_write(value)
            self._emit(PARAM << 4 | 2, d[:2] + p.encode())
            return True
        if ch == 3 and d[0] == 6:  # default value
            ident = struct.unpack("<H", d[1:3])[0]
            p = self.param_toc.items[ident]
            self._emit(PARAM << 4 | 3, d[:3] + b"\0" + pack_value(p.fmt, self._param_defaults[ident]))
            return True
        return False

    def _mem(self, ch: int, d: bytes) -> bool:
        if ch == 0 and d[0] == 1:  # number of memories
            self._emit(MEM << 4, bytes([1, 0]))
            return True
        return False

    def _log_port(self, ch: int, d: bytes) -> bool:
        if ch == 0:
            return self._toc_request(LOG, self.log_toc, d)
        if ch != 1:
            return False
        cmd = d[0]

        def reply(ident, err=0):
            self._emit(LOG << 4 | 1, bytes([cmd, ident, err]))

        if cmd == 5:  # reset
            self.blocks.clear()
            self._emit(LOG << 4 | 1, bytes([cmd, 0, 0]))
        elif cmd in (6, 7):  # create / append (v2)
            ident = d[1]
            if cmd == 6 and ident in self.blocks:
                return reply(ident, ERRNO["EEXIST"]) or True
            if cmd == 7 and ident not in self.blocks:
                return reply(ident, ERRNO["ENOENT"]) or True
            if cmd == 6 and len(self.blocks) >= MAX_LOG_BLOCKS:
                return reply(ident, ERRNO["ENOMEM"]) or True
            items = []
            body = d[2:]
            if len(body) % 3:
                return reply(ident, ERRNO["EINVAL"]) or True
            for i in range(0, len(body), 3):
                fetch = body[i] & 0x0F
                var = struct.unpack("<H", body[i + 1:i + 3])[0]
                if var >= len(self.log_toc.items) or fetch not in LOG_TYPES:
                    return reply(ident, ERRNO["ENOENT"]) or True
                items.append((self.log_toc.items[var], fetch))
            block = self.blocks.get(ident) or LogBlock(ident, [])
            if block.payload_size() + sum(struct.calcsize(LOG_TYPES[f]) for _, f in items) \
                    > MAX_LOG_PAYLOAD:
                return reply(ident, ERRNO["E2BIG"]) or True
            block.items += items
            self.blocks[ident] = block
            reply(ident)
        elif cmd == 2:  # delete
            reply(d[1], 0 if self.blocks.pop(d[1], None) else ERRNO["ENOENT"])
        elif cmd == 3:  # start
            block = self.blocks.get(d[1])
            if block is None:
                return reply(d[1], ERRNO["ENOENT"]) or True
            if d[2] == 0:
                return reply(d[1], ERRNO["EINVAL"]) or True
            block.period = d[2] * 0.01
            block.next_due = self.t + block.period
            block.started = True
            reply(d[1])
        elif cmd == 4:  # stop
            block = self.blocks.get(d[1])
            if block is None:
                return reply(d[1], ERRNO["ENOENT"]) or True
            block.started = False
            reply(d[1])
        else:
            return False
        return True

    def _send_block(self, block: LogBlock) -> None:
        ts = self.timestamp_ms
        payload = bytes([block.ident]) + struct.pack("<I", ts)[:3]
        for var, fetch in block.items:
            payload += pack_value(LOG_TYPES[fetch], var.getter())
        self._emit(LOG << 4 | 2, payload)

    def _setpoint(self, kind: str, values: tuple) -> None:
        if self.locked or self.crashed:
            self.stats["ignored_setpoints"] += 1
            return
        if any(not math.isfinite(v) for v in values):
            self.stats["malformed"] += 1
            return
        self.ll = LowLevelSetpoint(kind, values, self.t)
        self.ll_active = True
        self.hl = None  # the planner drops its trajectory; after notify-stop it starts afresh
        self.last_setpoint = self.t

    def _generic(self, ch: int, d: bytes) -> bool:
        if ch == 1:
            if d[0] == 0:  # notify setpoint stop: hand priority back to the high-level commander
                self.ll_active = False
                self.last_setpoint = self.t + struct.unpack("<I", d[1:5])[0] / 1000.0
                return True
            return False
        kind = d[0]
        if kind == 0:
            self._setpoint("stop", ())
        elif kind in (10, 5):  # hover (5: legacy with negated yaw rate)
            vx, vy, yr, z = struct.unpack("<ffff", d[1:17])
            self._setpoint("hover", (vx, vy, yr if kind == 10 else -yr, z))
        elif kind in (8, 1):
            vx, vy, vz, yr = struct.unpack("<ffff", d[1:17])
            self._setpoint("velocity", (vx, vy, vz, yr if kind == 8 else -yr))
        elif kind in (9, 2):
            r, p, yr, z = struct.unpack("<ffff", d[1:17])
            self._setpoint("zdistance", (r, p, yr if kind == 9 else -yr, z))
        elif kind == 7:
            self._setpoint("position", struct.unpack("<ffff", d[1:17]))
        else:
            return False
        return True

    def _legacy(self, ch: int, d: bytes) -> bool:
        roll, pitch, yaw_rate, thrust = struct.unpack("<fffH", d[:14])
        if thrust == 0:
            self._setpoint("stop", ())
        else:
            self._setpoint("attitude", (roll, -pitch, yaw_rate, float(thrust)))
        return True

    def _highlevel(self, ch: int, d: bytes) -> bool:
        cmd = d[0]
        if not self._param("commander.enHighLevel"):
            self.stats["hl_disabled"] += 1
            return True
        if self.locked or self.crashed:
            self.stats["ignored_setpoints"] += 1
            return True
        if cmd == 0:
            self.hl_group_mask = d[1]
            return True
        if cmd == 3:  # stop: the planner goes idle; an airborne drone then falls
            self.hl = None
            if self.flying:
                self.last_setpoint = self.t - WDT_LOCK_S
            return True
        b = self.body
        ex, ey, ez, eyaw = self.estimate.position(b)
        start, vel = (ex, ey, ez), (0.0, 0.0, 0.0)
        if self.flying:  # the planner starts from the current state, velocity included
            vel = (self.log_value("stateEstimate", "vx"), self.log_value("stateEstimate", "vy"),
                   b.vz)
        if self.hl is not None:
            start, v, _ = self.hl.sample(self.t)
            vel = tuple(v)
        elif self.ll_active and self.flying:
            return True  # low-level setpoints have priority until notify-setpoint-stop
        if cmd in (7, 8, 1, 2):  # takeoff / land
            if cmd in (7, 8):
                _, height, yaw, use_current, duration = struct.unpack("<BffBf", d[1:15])
                yaw = eyaw if use_current else math.degrees(yaw)
            else:
                _, height, duration = struct.unpack("<Bff", d[1:10])
                yaw = eyaw
            kind = "takeoff" if cmd in (7, 1) else "land"
            if not (math.isfinite(height) and math.isfinite(duration)) or duration <= 0:
                self.stats["malformed"] += 1
                return True
            if kind == "takeoff" and self.flying and self.hl is not None:
                return True  # the firmware ignores a takeoff while flying
            self.hl = Trajectory.plan(self.t, start, vel, (0, 0, 0), (start[0], start[1], height),
                                      eyaw, yaw, duration, kind)
            self.ll_active = False
            return True
        if cmd in (4, 12):
            if cmd == 12:
                _, rel, _lin, x, y, z, yaw, duration = struct.unpack("<BBBfffff", d[1:24])
            else:
                _, rel, x, y, z, yaw, duration = struct.unpack("<BBfffff", d[1:23])
            if not all(math.isfinite(v) for v in (x, y, z, yaw, duration)) or duration <= 0:
                self.stats["malformed"] += 1
                return True
            if not self.flying:
                return True  # go_to on the floor: the firmware refuses
            goal = (start[0] + x, start[1] + y, start[2] + z) if rel else (x, y, z)
            yaw_goal = eyaw + math.degrees(yaw) if rel else math.degrees(yaw)
            self.hl = Trajectory.plan(self.t, start, vel, (0, 0, 0), goal, eyaw, yaw_goal,
                                      duration, "linear" if cmd == 12 and _lin else "goto")
            return True
        return False

    def _supervisor_port(self, ch: int, d: bytes) -> bool:
        if ch == 0 and d[0] == 0x0C:
            self._emit(SUPERVISOR << 4, bytes([0x8C]) + struct.pack("<H", self.supervisor_info()))
            return True
        if ch == 1:
            if d[0] == 1:
                ok = self._arm(bool(d[1]))
                self._emit(SUPERVISOR << 4 | 1, bytes([0x81, int(ok), int(self.armed)]))
            elif d[0] == 2:
                ok = self._recover()
                self._emit(SUPERVISOR << 4 | 1, bytes([0x82, int(ok), int(not self.crashed)]))
            elif d[0] == 3:
                self._emergency_stop()
            elif d[0] == 4:
                self.estop_deadline = self.t + ESTOP_WDT_S
            else:
                return False
            return True
        return False

    def _localization(self, ch: int, d: bytes) -> bool:
        if ch == 1 and d[0] == 3:
            self._emergency_stop()
        elif ch == 1 and d[0] == 4:
            self.estop_deadline = self.t + ESTOP_WDT_S
        return True  # external positions and other localization data: accepted, unused

    def _arm(self, arm: bool) -> bool:
        if self.locked or self.crashed:
            return False
        if not arm and self.flying:
            self._event("disarmed in flight: motors stopped")
            self.ll = LowLevelSetpoint("stop", (), self.t)
            self.ll_active = True
        self.armed = arm
        return True

    def _recover(self) -> bool:
        if self.crashed and not self.locked and self.body.on_ground:
            self.crashed = False
            self._event("recovered from crash")
            return True
        return False

    def _emergency_stop(self) -> None:
        if not self.locked:
            self._lock_drone("emergency stop")

    def _console(self, ch: int, d: bytes) -> bool:
        return True

    _handlers = {LINK: _link, PLATFORM: _platform, PARAM: _param_port, MEM: _mem, LOG: _log_port,
                 GENERIC: _generic, LEGACY: _legacy, HIGHLEVEL: _highlevel,
                 SUPERVISOR: _supervisor_port, LOCALIZATION: _localization, CONSOLE: _console}

    # ------------------------------------------------------------------ truth, for tests and tools
    def truth(self) -> dict:
        b = self.body
        with self._lock:
            return {"t": self.t, "x": b.x, "y": b.y, "z": b.z, "yaw": b.yaw, "vx": b.vx,
                    "vy": b.vy, "vz": b.vz, "motors": b.motors, "on_ground": b.on_ground,
                    "locked": self.locked, "crashed": self.crashed, "vbat": self.battery.voltage()}
