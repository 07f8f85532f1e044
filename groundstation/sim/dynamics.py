"""A Crazyflie-like flight model, a Flow-deck-like position estimate, and a LiPo battery.

Not a rotor-level simulation: the firmware's cascaded controllers are summarised by how a
Crazyflie 2.1 with a Flow deck *responds* to a setpoint, which is what a ground station sees.

Time constants and limits (documented defaults, tuned to match logged hover flights):
- horizontal velocity follows its target with a first-order lag, TAU_XY = 0.25 s, the
  acceleration capped at A_XY_MAX = 4.0 m/s² (a ~22° tilt, below the firmware's 20–25° rpLimit),
  speed capped at V_XY_MAX = 2.0 m/s;
- vertical velocity: TAU_Z = 0.15 s, A_Z_MAX = 3.0 m/s², V_Z_MAX = 1.0 m/s (zVelMax);
- yaw rate: TAU_YAW = 0.1 s, at most 400 °/s;
- motors off: free fall with light air drag (DRAG = 0.3 /s on horizontal speed);
- touching the floor faster than CRASH_SPEED = 2.0 m/s is a crash.
"""
from __future__ import annotations

import math
import random
from dataclasses import dataclass, field

G = 9.81
TAU_XY, A_XY_MAX, V_XY_MAX = 0.25, 4.0, 2.0
TAU_Z, A_Z_MAX, V_Z_MAX = 0.15, 3.0, 1.0
TAU_YAW, YAW_RATE_MAX = 0.1, 400.0
DRAG = 0.3
CRASH_SPEED = 2.0


@dataclass
class Target:
    """What the on-board controllers try to achieve during one step.

    ``xy`` and ``z`` are velocities (m/s) or accelerations (m/s²) as ``xy_is_acc`` and
    ``z_is_acc`` say; horizontal values are in the world frame. ``motors`` False stops them.
    """
    xy: tuple[float, float] = (0.0, 0.0)
    z: float = 0.0
    yaw_rate: float = 0.0  # deg/s
    xy_is_acc: bool = False
    z_is_acc: bool = False
    motors: bool = True


@dataclass
class Body:
    """The true state of the drone in the world (metres, m/s, degrees)."""
    x: float = 0.0
    y: float = 0.0
    z: float = 0.0
    vx: float = 0.0
    vy: float = 0.0
    vz: float = 0.0
    ax: float = 0.0
    ay: float = 0.0
    az: float = 0.0
    yaw: float = 0.0
    yaw_rate: float = 0.0
    motors: bool = False
    on_ground: bool = True
    thrust: float = 0.0  # fraction of hover thrust (1.0 = hovering)

    def step(self, dt: float, t: Target) -> float | None:
        """Advance by ``dt``. Returns the impact speed when the body hits the floor."""
        self.motors = t.motors
        if not t.motors:
            ax, ay, az = -DRAG * self.vx, -DRAG * self.vy, -G
            self.yaw_rate *= max(0.0, 1.0 - dt / TAU_YAW)
            self.thrust = 0.0
        else:
            if t.xy_is_acc:
                ax, ay = t.xy
            else:
                ax, ay = (t.xy[0] - self.vx) / TAU_XY, (t.xy[1] - self.vy) / TAU_XY
            norm = math.hypot(ax, ay)
            if norm > A_XY_MAX:
                ax, ay = ax * A_XY_MAX / norm, ay * A_XY_MAX / norm
            az = t.z if t.z_is_acc else (t.z - self.vz) / TAU_Z
            az = max(-A_Z_MAX, min(A_Z_MAX, az))
            rate = max(-YAW_RATE_MAX, min(YAW_RATE_MAX, t.yaw_rate))
            self.yaw_rate += (rate - self.yaw_rate) * min(1.0, dt / TAU_YAW)
            self.thrust = max(0.0, (G + az) / G) * math.sqrt(1 + (ax * ax + ay * ay) / (G * G))
        if self.on_ground and self.motors and az <= 0.0:
            ax = ay = az = 0.0  # resting on the floor, motors idling
        self.ax, self.ay, self.az = ax, ay, az
        self.vx += ax * dt
        self.vy += ay * dt
        self.vz += az * dt
        if self.motors:
            sp = math.hypot(self.vx, self.vy)
            if sp > V_XY_MAX:
                self.vx, self.vy = self.vx * V_XY_MAX / sp, self.vy * V_XY_MAX / sp
            self.vz = max(-V_Z_MAX, min(V_Z_MAX, self.vz))
        self.x += self.vx * dt
        self.y += self.vy * dt
        self.z += self.vz * dt
        self.yaw = (self.yaw + self.yaw_rate * dt + 180.0) % 360.0 - 180.0
        impact = None
        if self.z <= 0.0:
            if not self.on_ground:
                impact = -self.vz
            self.z = 0.0
            self.vx = self.vy = self.vz = 0.0
            self.yaw_rate = 0.0 if not self.motors else self.yaw_rate
            self.on_ground = True
        elif self.z > 0.01:
            self.on_ground = False
        return impact


@dataclass
class FlowEstimate:
    """A Flow-deck + Kalman-like position estimate: the truth plus a seeded, growing drift.

    Drift is a random walk whose step grows with distance flown (DRIFT_PER_SQRT_M metres per
    √metre) plus a per-flight scale error of the optical flow (SCALE_STD); yaw drifts slowly
    with a gyro bias. Without a working flow sensor the horizontal estimate runs away.
    """
    rng: random.Random
    DRIFT_PER_SQRT_M = 0.02
    SCALE_STD = 0.01
    YAW_BIAS_STD = 0.05  # deg/s
    drift_x: float = 0.0
    drift_y: float = 0.0
    yaw_offset: float = 0.0
    origin: tuple[float, float, float, float] = (0.0, 0.0, 0.0, 0.0)  # truth at reset
    initial: tuple[float, float, float, float] = (0.0, 0.0, 0.0, 0.0)  # kalman.initialX...
    variance: float = 1.0
    scale: float = 1.0
    yaw_bias: float = 0.0
    drift_gain: float = 1.0  # fault injection multiplies the drift
    flow_ok: bool = True
    runaway_vx: float = 0.0
    runaway_vy: float = 0.0

    def reset(self, body: Body) -> None:
        self.drift_x = self.drift_y = self.yaw_offset = 0.0
        self.origin = (body.x, body.y, body.z, body.yaw)
        self.variance = 1.0
        self.scale = 1.0 + self.rng.gauss(0.0, self.SCALE_STD)
        self.yaw_bias = self.rng.gauss(0.0, self.YAW_BIAS_STD)
        self.runaway_vx = self.runaway_vy = 0.0

    def step(self, dt: float, body: Body) -> None:
        if self.flow_ok:
            self.variance += (1e-4 - self.variance) * min(1.0, dt / 0.25)
            dist = math.hypot(body.vx, body.vy) * dt
            if dist > 0.0:
                s = self.DRIFT_PER_SQRT_M * math.sqrt(dist) * self.drift_gain
                self.drift_x += self.rng.gauss(0.0, s) + (self.scale - 1.0) * body.vx * dt
                self.drift_y += self.rng.gauss(0.0, s) + (self.scale - 1.0) * body.vy * dt
        else:  # dead reckoning on the accelerometer alone
            self.variance = min(100.0, self.variance + dt * 0.5)
            self.runaway_vx += self.rng.gauss(0.0, 0.05) * math.sqrt(dt)
            self.runaway_vy += self.rng.gauss(0.0, 0.05) * math.sqrt(dt)
            self.drift_x += self.runaway_vx * dt
            self.drift_y += self.runaway_vy * dt
        if not body.on_ground:
            self.yaw_offset += self.yaw_bias * dt

    def position(self, body: Body) -> tuple[float, float, float, float]:
        """Estimated (x, y, z, yaw) in the frame set by kalman.initial* at the last reset."""
        ox, oy, _, oyaw = self.origin
        ix, iy, _, iyaw = self.initial
        # Rotate the true displacement since reset into the estimate's frame.
        rot = math.radians(iyaw - oyaw)
        dx, dy = body.x - ox, body.y - oy
        ex = ix + dx * math.cos(rot) - dy * math.sin(rot) + self.drift_x
        ey = iy + dx * math.sin(rot) + dy * math.cos(rot) + self.drift_y
        eyaw = (body.yaw - oyaw + iyaw + self.yaw_offset + 180.0) % 360.0 - 180.0
        return ex, ey, body.z, eyaw

    def rotation_deg(self) -> float:
        return self.initial[3] - self.origin[3]


@dataclass
class Battery:
    """A 250 mAh 1S LiPo: open-circuit voltage over state of charge, minus an IR sag.

    Hover draws HOVER_CURRENT (giving a Crazyflie 2.1's ~7 min hover), idle IDLE_CURRENT.
    """
    CAPACITY_AH = 0.25
    HOVER_CURRENT = 2.0
    IDLE_CURRENT = 0.08
    RESISTANCE = 0.12
    soc: float = 1.0
    current: float = 0.0
    sag: float = 0.0  # extra volts lost (fault injection)
    _ocv_table: list = field(default_factory=lambda: [
        (0.0, 3.0), (0.05, 3.3), (0.1, 3.5), (0.3, 3.7), (0.5, 3.8), (0.8, 4.0), (1.0, 4.2)])

    def step(self, dt: float, body: Body) -> None:
        self.current = self.IDLE_CURRENT + (self.HOVER_CURRENT * body.thrust if body.motors else 0.0)
        self.soc = max(0.0, self.soc - self.current * dt / 3600.0 / self.CAPACITY_AH)

    def ocv(self) -> float:
        t = self._ocv_table
        for (s0, v0), (s1, v1) in zip(t, t[1:]):
            if self.soc <= s1:
                return v0 + (v1 - v0) * (self.soc - s0) / (s1 - s0)
        return t[-1][1]

    def voltage(self) -> float:
        return self.ocv() - self.current * self.RESISTANCE - self.sag

    def level(self) -> int:
        """pm.batteryLevel: percent, from the loaded voltage as the firmware does."""
        return int(max(0, min(100, round((self.voltage() - 3.0) / 1.2 * 100))))
