"""Log and parameter tables of contents, with the firmware's names and types.

The simulated Crazyflie answers cflib's TOC requests from these tables. Names, groups and
types mirror the Crazyflie firmware (2024–2025 releases) for everything the simulator
models, so scripts written for the real drone find what they ask for. Values come from the
simulator through getters (log) or live in the parameter store (param).
"""
from __future__ import annotations

import struct
import zlib
from dataclasses import dataclass, field
from typing import Callable

# Log variable types (cflib LogTocElement.types): code -> struct format.
LOG_TYPES = {1: "<B", 2: "<H", 3: "<L", 4: "<b", 5: "<h", 6: "<i", 7: "<f", 8: "<e"}
U8, U16, U32, I8, I16, I32, FLOAT, FP16 = 1, 2, 3, 4, 5, 6, 7, 8

# Parameter types (cflib ParamTocElement.types): code -> struct format; 0x40 marks read-only.
PARAM_TYPES = {0x08: "<B", 0x09: "<H", 0x0A: "<L", 0x0B: "<Q", 0x00: "<b", 0x01: "<h",
               0x02: "<i", 0x03: "<q", 0x05: "<e", 0x06: "<f", 0x07: "<d"}
P_U8, P_U16, P_U32, P_I8, P_I16, P_I32, P_FLOAT = 0x08, 0x09, 0x0A, 0x00, 0x01, 0x02, 0x06
READ_ONLY = 0x40

_INT_RANGES = {"<B": (0, 0xFF), "<H": (0, 0xFFFF), "<L": (0, 0xFFFFFFFF),
               "<Q": (0, 2**64 - 1), "<b": (-128, 127), "<h": (-32768, 32767),
               "<i": (-2**31, 2**31 - 1), "<q": (-2**63, 2**63 - 1)}


def pack_value(fmt: str, value: float) -> bytes:
    """Pack a value the way the firmware stores it: ints saturate, floats pass."""
    if fmt in _INT_RANGES:
        lo, hi = _INT_RANGES[fmt]
        value = int(max(lo, min(hi, round(value))))
    else:
        value = float(value)
        if fmt == "<e":
            value = max(-65504.0, min(65504.0, value))
    return struct.pack(fmt, value)


@dataclass
class LogVariable:
    ident: int
    group: str
    name: str
    type: int
    getter: Callable[[], float]

    @property
    def size(self) -> int:
        return struct.calcsize(LOG_TYPES[self.type])


@dataclass
class Param:
    ident: int
    group: str
    name: str
    type: int  # low nibble type code
    read_only: bool
    value: float
    on_write: Callable[[float], None] | None = None

    @property
    def fmt(self) -> str:
        return PARAM_TYPES[self.type]

    def encode(self) -> bytes:
        return pack_value(self.fmt, self.value)


@dataclass
class Toc:
    """An ordered TOC with the CRC cflib uses as its cache key."""
    items: list = field(default_factory=list)

    def crc(self) -> int:
        text = ";".join(f"{i.group}.{i.name}:{i.type}:{int(getattr(i, 'read_only', 0))}"
                        for i in self.items)
        return zlib.crc32(text.encode())

    def item_reply(self, ident: int) -> bytes | None:
        """The v2 TOC item payload after the command byte: id, type, group\\0, name\\0."""
        if not 0 <= ident < len(self.items):
            return None
        it = self.items[ident]
        type_byte = it.type | (READ_ONLY if getattr(it, "read_only", False) else 0)
        return (struct.pack("<HB", ident, type_byte) + it.group.encode() + b"\0"
                + it.name.encode() + b"\0")

    def by_name(self, complete: str):
        for it in self.items:
            if f"{it.group}.{it.name}" == complete:
                return it
        return None


def build_log_toc(source) -> Toc:
    """Log TOC over a simulator ``source`` that provides ``log_value(group, name)``."""
    spec: list[tuple[str, list[tuple[str, int]]]] = [
        ("acc", [("x", FLOAT), ("y", FLOAT), ("z", FLOAT)]),
        ("gyro", [("x", FLOAT), ("y", FLOAT), ("z", FLOAT)]),
        ("baro", [("asl", FLOAT), ("temp", FLOAT), ("pressure", FLOAT)]),
        ("stabilizer", [("roll", FLOAT), ("pitch", FLOAT), ("yaw", FLOAT), ("thrust", FLOAT)]),
        ("stateEstimate", [(n, FLOAT) for n in
                           ("x", "y", "z", "vx", "vy", "vz", "ax", "ay", "az",
                            "roll", "pitch", "yaw", "qx", "qy", "qz", "qw")]),
        ("ctrltarget", [(n, FLOAT) for n in
                        ("x", "y", "z", "vx", "vy", "vz", "ax", "ay", "az", "roll", "pitch", "yaw")]),
        ("kalman", [(n, FLOAT) for n in
                    ("stateX", "stateY", "stateZ", "statePX", "statePY", "statePZ",
                     "varX", "varY", "varZ", "varPX", "varPY", "varPZ")]),
        ("motion", [("deltaX", I16), ("deltaY", I16), ("shutter", U16), ("maxRaw", U8),
                    ("minRaw", U8), ("Rawsum", U8), ("outlierCount", U8), ("squal", U8),
                    ("std", FLOAT)]),
        ("motor", [("m1", U32), ("m2", U32), ("m3", U32), ("m4", U32)]),
        ("pm", [("vbat", FLOAT), ("vbatMV", U16), ("extVbat", FLOAT), ("chargeCurrent", FLOAT),
                ("state", I8), ("batteryLevel", U8)]),
        ("range", [("front", U16), ("back", U16), ("up", U16), ("left", U16), ("right", U16),
                   ("zrange", U16)]),
        ("supervisor", [("info", U16)]),
        ("sys", [("canfly", U8), ("isFlying", U8), ("isTumbled", U8)]),
        ("radio", [("rssi", U8), ("isConnected", U8)]),
    ]
    toc = Toc()
    for group, names in spec:
        for name, typ in names:
            toc.items.append(LogVariable(len(toc.items), group, name, typ,
                                         (lambda g=group, n=name: source.log_value(g, n))))
    return toc


def build_param_toc(defaults: dict[str, float], hooks: dict[str, Callable[[float], None]]) -> Toc:
    """Parameter TOC with firmware defaults; ``defaults`` overrides values (deck flags...)."""
    rw, ro = False, True
    spec: list[tuple[str, str, int, bool, float]] = [
        ("stabilizer", "estimator", P_U8, rw, 2), ("stabilizer", "controller", P_U8, rw, 1),
        ("stabilizer", "stop", P_U8, rw, 0),
    ]
    pid_gains = {"pid_attitude": {"roll": (6, 3, 0), "pitch": (6, 3, 0), "yaw": (6, 1, 0.35)},
                 "pid_rate": {"roll": (250, 500, 2.5), "pitch": (250, 500, 2.5),
                              "yaw": (120, 16.7, 0)}}
    for group, axes in pid_gains.items():
        for axis, gains in axes.items():
            spec += [(group, f"{axis}_{k}", P_FLOAT, rw, v) for k, v in zip(("kp", "ki", "kd"), gains)]
    spec += [
        ("posCtlPid", "xKp", P_FLOAT, rw, 2.0), ("posCtlPid", "yKp", P_FLOAT, rw, 2.0),
        ("posCtlPid", "zKp", P_FLOAT, rw, 2.0), ("posCtlPid", "xyVelMax", P_FLOAT, rw, 1.0),
        ("posCtlPid", "zVelMax", P_FLOAT, rw, 1.0), ("posCtlPid", "thrustBase", P_U16, rw, 36000),
        ("velCtlPid", "vxKp", P_FLOAT, rw, 25.0), ("velCtlPid", "vyKp", P_FLOAT, rw, 25.0),
        ("velCtlPid", "vzKp", P_FLOAT, rw, 25.0), ("velCtlPid", "rpLimit", P_FLOAT, rw, 20.0),
        ("commander", "enHighLevel", P_U8, rw, 1),
        ("hlCommander", "vtoff", P_FLOAT, rw, 0.5), ("hlCommander", "vland", P_FLOAT, rw, 0.5),
        ("kalman", "resetEstimation", P_U8, rw, 0), ("kalman", "initialX", P_FLOAT, rw, 0.0),
        ("kalman", "initialY", P_FLOAT, rw, 0.0), ("kalman", "initialZ", P_FLOAT, rw, 0.0),
        ("kalman", "initialYaw", P_FLOAT, rw, 0.0), ("kalman", "robustTdoa", P_U8, rw, 0),
        ("kalman", "quadIsFlying", P_U8, ro, 0),
        ("motion", "disable", P_U8, rw, 0), ("motion", "adaptive", P_U8, rw, 1),
        ("motion", "flowStdFixed", P_FLOAT, rw, 2.0),
        ("led", "bitmask", P_U8, rw, 0),
        ("ring", "effect", P_U8, rw, 6), ("ring", "neffect", P_U32, ro, 20),
        ("ring", "solidRed", P_U8, rw, 20), ("ring", "solidGreen", P_U8, rw, 20),
        ("ring", "solidBlue", P_U8, rw, 20), ("ring", "headlightEnable", P_U8, rw, 0),
        ("ring", "emptyCharge", P_FLOAT, rw, 3.1), ("ring", "fullCharge", P_FLOAT, rw, 4.2),
        ("deck", "bcFlow2", P_U8, ro, 1), ("deck", "bcMultiranger", P_U8, ro, 0),
        ("deck", "bcZRanger2", P_U8, ro, 0), ("deck", "bcLighthouse4", P_U8, ro, 0),
        ("deck", "bcAI", P_U8, ro, 0),
        ("supervisor", "tmblChckEn", P_U8, rw, 1),
        ("pm", "lowVoltage", P_FLOAT, rw, 3.2), ("pm", "criticalLowVoltage", P_FLOAT, rw, 3.0),
        ("system", "selftestPassed", P_U8, ro, 1), ("system", "forceArm", P_U8, rw, 0),
        ("imu_sensors", "BMP388", P_U8, ro, 1),
        ("firmware", "revision0", P_U32, ro, 0x5153494D), ("firmware", "revision1", P_U16, ro, 0),
        ("firmware", "modified", P_U8, ro, 0),
        ("cpu", "flash", P_U16, ro, 1024), ("cpu", "id0", P_U32, ro, 0x20474E44),
    ]
    toc = Toc()
    for group, name, typ, read_only, value in spec:
        full = f"{group}.{name}"
        toc.items.append(Param(len(toc.items), group, name, typ, read_only,
                               defaults.get(full, value), hooks.get(full)))
    return toc
