"""``groundstation bench link``: connect time, setpoint-stream regularity, telemetry latency.

Everything runs in real time (wall clock), through real cflib, against the simulated
Crazyflie in process (``sim://``) and over UDP (``udp://``, a server in this process).
"""
from __future__ import annotations

import asyncio
import statistics
import time

import numpy as np

from ..drone import Drone
from ..sim.crazyflie import SimCrazyflie
from ..sim.link import register, unregister
from ..sim.udp import UdpServer


def percentiles(values, ps=(50, 90, 99, 100)) -> dict[str, float]:
    if len(values) == 0:
        return {f"p{p}": float("nan") for p in ps}
    arr = np.asarray(values, dtype=float)
    return {f"p{p}": float(np.percentile(arr, p)) for p in ps}


async def _connect_times(uri_factory, n: int) -> list[float]:
    times = []
    for i in range(n):
        uri, cleanup = uri_factory(i)
        drone = Drone()
        try:
            await drone.connect(uri, timeout=5.0)
            times.append(drone.connect_time_s)
        finally:
            await drone.disconnect()
            cleanup()
    return times


async def _stream_and_latency(uri: str, sim: SimCrazyflie, seconds: float) -> dict:
    drone = Drone(rate_hz=50.0, telemetry_hz=100.0, mode="stream")
    await drone.connect(uri, timeout=5.0)
    try:
        await drone.preflight()
        await drone.takeoff(0.8)
        latencies: list[float] = []

        async def watch():
            async for pose in drone.telemetry.pose():
                emitted = sim.wall_at(sim.boot_time + pose.fw_ms / 1000.0)
                latencies.append((time.monotonic() - emitted) * 1000.0)

        watcher = asyncio.create_task(watch())
        drone.send_times.clear()
        t0 = time.monotonic()
        while time.monotonic() - t0 < seconds:
            drone.set_hover(vx=0.2 * np.sin(time.monotonic() - t0))
            await asyncio.sleep(0.1)
        sends = list(drone.send_times)
        watcher.cancel()
        ping = drone.cf.link_statistics.latency.latency if drone.cf else float("nan")
        await drone.land()
    finally:
        await drone.disconnect()
    gaps = np.diff(sends) * 1000.0
    span = sends[-1] - sends[0] if len(sends) > 1 else float("nan")
    return {"rate_hz": (len(sends) - 1) / span, "gap_ms": percentiles(gaps),
            "telemetry_latency_ms": percentiles(latencies[5:]), "ping_p95_ms": ping,
            "samples": len(sends)}


def run(seconds: float = 10.0, connects: int = 5) -> dict:
    """Measure; returns a dict of figures (printed by the CLI)."""
    results: dict = {}

    def sim_uri(i):
        sim = SimCrazyflie(seed=i, name=f"bench-{i}")
        uri = register(sim)
        return uri, lambda: (sim.stop_realtime(), unregister(uri))

    def udp_uri(i):
        server = UdpServer([SimCrazyflie(seed=i)], port=0).start()
        return server.uris[0], server.close

    for name, factory in (("sim", sim_uri), ("udp", udp_uri)):
        times = asyncio.run(_connect_times(factory, connects))
        results[f"{name}_connect_s"] = {"median": statistics.median(times), "max": max(times)}

    sim = SimCrazyflie(seed=7, name="bench-stream")
    uri = register(sim)
    try:
        results["sim_stream"] = asyncio.run(_stream_and_latency(uri, sim, seconds))
    finally:
        sim.stop_realtime()
        unregister(uri)
    usim = SimCrazyflie(seed=8)
    server = UdpServer([usim], port=0).start()
    try:
        results["udp_stream"] = asyncio.run(_stream_and_latency(server.uris[0], usim, seconds))
    finally:
        server.close()
    return results


def format_table(r: dict) -> str:
    lines = ["link benchmark (real time, real cflib, simulated Crazyflie)",
             f"{'':28}{'sim://':>14}{'udp://':>14}"]

    def row(label, a, b, fmt="{:.1f}"):
        lines.append(f"{label:28}{fmt.format(a):>14}{fmt.format(b):>14}")

    row("connect, median (s)", r["sim_connect_s"]["median"], r["udp_connect_s"]["median"], "{:.3f}")
    row("connect, max (s)", r["sim_connect_s"]["max"], r["udp_connect_s"]["max"], "{:.3f}")
    s, u = r["sim_stream"], r["udp_stream"]
    row("setpoint rate (Hz)", s["rate_hz"], u["rate_hz"], "{:.2f}")
    for p in ("p50", "p90", "p99", "p100"):
        row(f"setpoint gap {p} (ms)", s["gap_ms"][p], u["gap_ms"][p], "{:.2f}")
    for p in ("p50", "p90", "p99"):
        row(f"telemetry latency {p} (ms)", s["telemetry_latency_ms"][p],
            u["telemetry_latency_ms"][p], "{:.2f}")
    row("cflib ping p95 (ms)", s["ping_p95_ms"], u["ping_p95_ms"], "{:.2f}")
    lines.append("targets: connect <= 0.5 s; 50 Hz with setpoint gap p99 <= 25 ms")
    return "\n".join(lines)
