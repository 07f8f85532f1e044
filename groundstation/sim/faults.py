"""Fault injection for dry runs and tests: ``--inject SPEC`` (repeatable).

Times are flight times: seconds after take-off.

    link-loss@Ts[+Ds]    the radio link drops at T (for D seconds; for good without +D)
    packet-loss=P%       every radio transmission attempt is lost with chance P (retries help)
    latency=Nms          N ms more one-way latency on the radio, both directions
    camera-freeze@Ts     the picture freezes (the same frame again and again)
    camera-black@Ts      the picture goes black (video signal lost)
    camera-disconnect@Ts no more frames (receiver unplugged)
    battery-sag@Ts[=V]   the battery sags by V volts at T (default: down to the firmware's
                         low-power level, 3.2 V, under the supervisor's critical 3.25 V)
    perception-nan@Ts    the obstacle model returns NaN from T on
    flow-drift=xK        the Flow deck's position drift grows K times faster
"""
from __future__ import annotations

import asyncio
import math
import re
from dataclasses import dataclass, replace

from ..errors import UsageError
from ..perception import ObstacleModel
from ..types import WindowDistances

VALID = ("link-loss@Ts[+Ds]", "packet-loss=P%", "latency=Nms", "camera-freeze@Ts",
         "camera-black@Ts", "camera-disconnect@Ts", "battery-sag@Ts[=V]", "perception-nan@Ts",
         "flow-drift=xK")
_NUM = r"(\d+(?:\.\d+)?)"
_PATTERNS = {
    "link-loss": re.compile(rf"link-loss@{_NUM}s(?:\+{_NUM}s)?", re.I),
    "packet-loss": re.compile(rf"packet-loss={_NUM}%", re.I),
    "latency": re.compile(rf"latency={_NUM}ms", re.I),
    "camera-freeze": re.compile(rf"camera-freeze@{_NUM}s", re.I),
    "camera-black": re.compile(rf"camera-black@{_NUM}s", re.I),
    "camera-disconnect": re.compile(rf"camera-disconnect@{_NUM}s", re.I),
    "battery-sag": re.compile(rf"battery-sag@{_NUM}s(?:={_NUM}V)?", re.I),
    "perception-nan": re.compile(rf"perception-nan@{_NUM}s", re.I),
    "flow-drift": re.compile(rf"flow-drift=x{_NUM}", re.I),
}


@dataclass(frozen=True)
class Fault:
    kind: str
    at: float = 0.0  # s after take-off (0 for the constant ones)
    value: float | None = None  # duration, percentage, milliseconds, volts or factor
    text: str = ""


def parse(spec: str) -> Fault:
    """One ``--inject`` value, or a UsageError listing the valid ones."""
    text = spec.strip().lower()
    for kind, pattern in _PATTERNS.items():
        match = pattern.fullmatch(text)
        if not match:
            continue
        a, b = (match.groups() + (None,))[:2]
        if kind in ("packet-loss", "latency", "flow-drift"):
            value = float(a)
            if kind == "packet-loss" and value > 100:
                break
            return Fault(kind, 0.0, value, spec)
        return Fault(kind, float(a), float(b) if b is not None else None, spec)
    raise UsageError(f"--inject {spec!r} is not a fault I know; valid: {', '.join(VALID)}")


class NanModel(ObstacleModel):
    """Wraps an obstacle model: NaN from ``broken`` on."""

    def __init__(self, model):
        self.model = model
        self.name = model.name
        self.threaded, self.exact = model.threaded, getattr(model, "exact", False)
        self.broken = False

    def __call__(self, frame) -> WindowDistances:
        d = self.model(frame)
        return replace(d, left=math.nan, centre=math.nan, right=math.nan) \
            if self.broken else d


class Injector:
    """Applies faults to a dry run's simulator, camera and model, on the flight's clock."""

    def __init__(self, faults: list[Fault], sim, camera, model: NanModel | None = None,
                 progress=None):
        self.faults = faults
        self.sim, self.camera, self.model = sim, camera, model
        self.progress = progress or (lambda _line: None)
        self._tasks: list[asyncio.Task] = []

    @staticmethod
    def wraps_model(faults: list[Fault]) -> bool:
        return any(f.kind == "perception-nan" for f in faults)

    def start(self) -> None:
        """Call at take-off: constant faults apply now, timed ones at their time."""
        for f in self.faults:
            if f.kind == "packet-loss":
                self.sim.radio.loss = f.value / 100.0
            elif f.kind == "latency":
                self.sim.radio.delay_s = f.value / 1000.0
            elif f.kind == "flow-drift":
                self.sim.estimate.drift_gain = f.value
            else:
                self._tasks.append(asyncio.get_running_loop().create_task(self._at(f)))

    async def _at(self, f: Fault) -> None:
        await asyncio.sleep(f.at)
        self.progress(f"[fault injected: {f.text}]")
        sim = self.sim
        if f.kind == "link-loss":
            sim.radio.set_down(True, sim.t)
            if f.value is not None:
                await asyncio.sleep(f.value)
                sim.radio.set_down(False, sim.t)
                self.progress(f"[fault ended: {f.text}]")
        elif f.kind in ("camera-freeze", "camera-black", "camera-disconnect"):
            self.camera.fault = f.kind.split("-", 1)[1]
        elif f.kind == "battery-sag":
            bat = sim.battery
            if f.value is not None:
                bat.sag += f.value
            else:  # down to the firmware's low-power level, below the supervisor's critical
                bat.sag += max(0.0, bat.voltage() - sim._param("pm.lowVoltage"))
        elif f.kind == "perception-nan" and self.model is not None:
            self.model.broken = True

    def stop(self) -> None:
        for task in self._tasks:
            task.cancel()
