"""``groundstation bench pipeline``: frame → setpoint latency and setpoint gaps in a follow
dry run with both networks and the detector working (NSIDORA on every frame; HOG, tracker and
the heading network on every frame), in real time on the wall clock (on the lockstep clock
inference takes no time, so latencies would read zero), setpoints streamed at 50 Hz.

Latency: from a frame's arrival at the ground station (for the simulated camera: when its
render is ready — the render stands in for the camera and the video link) to the first
setpoint sent after the command its person track caused; also from the frame's capture (the
pose rendered), which adds the render. Gaps: between consecutive setpoint sends. The control
step runs on each new person track and the stream sends a changed setpoint at once."""
from __future__ import annotations

import resource
from pathlib import Path

import numpy as np

SHIPPED = Path(__file__).resolve().parent.parent.parent / "models"


def _pct(values, q):
    return float(np.percentile(values, q)) * 1000 if len(values) else None


def run(map_path: str = "maps/lab.yaml", seed: int = 0, detector: str = "people",
        walk_m: float = 10.0) -> dict:
    from ..maps import load_map
    from ..perception.nsidora import NSIDORA
    from ..sim.dryrun import dry_run_follow
    m = load_map(map_path)
    heading = SHIPPED / "heading.pt"
    nsidora = SHIPPED / "nsidora.pt"
    walk = ([(2.2, 0.0), (2.2 + walk_m, 0.0)], (0.0, 0.0, 0.0))  # along the lab's corridor
    r = dry_run_follow(m, seed=seed, walk=walk, detector=detector,
                       heading_model=str(heading) if heading.exists() else None,
                       model=NSIDORA(nsidora) if nsidora.exists() else None,
                       progress=lambda line: None, realtime=True, mode="stream",
                       start_after=3.0, extra_people=False)
    rep = r.report
    lat = rep.latencies_s(r.arrivals) if rep else []
    from_capture = rep.latencies_s() if rep else []
    sends = np.asarray(rep.send_times if rep else [])
    gaps = np.diff(sends)
    gaps = gaps[gaps < 0.5]  # take-off and landing hand over to the high-level commander
    return {"map": map_path, "detector": detector, "frames_used": len(lat),
            "latency_p50_ms": _pct(lat, 50), "latency_p95_ms": _pct(lat, 95),
            "latency_p99_ms": _pct(lat, 99), "latency_max_ms": _pct(lat, 100),
            "capture_latency_p50_ms": _pct(from_capture, 50),
            "capture_latency_p99_ms": _pct(from_capture, 99),
            "setpoints": int(len(sends)), "gap_p50_ms": _pct(gaps, 50),
            "gap_p99_ms": _pct(gaps, 99), "gap_max_ms": _pct(gaps, 100),
            "in_view": r.in_view, "flight_s": rep.flight_s if rep else None,
            "peak_rss_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024,
            "error": str(r.error) if r.error else None}


def format_table(r: dict) -> str:
    def f(v):
        return "n/a" if v is None else f"{v:7.1f}"
    return "\n".join([
        f"pipeline: follow dry run in real time on {r['map']}, detector {r['detector']}, "
        f"NSIDORA + heading, setpoints streamed at 50 Hz",
        f"  frame → setpoint latency p50 / p95 / p99 / max   {f(r['latency_p50_ms'])} "
        f"{f(r['latency_p95_ms'])} {f(r['latency_p99_ms'])} {f(r['latency_max_ms'])} ms "
        f"({r['frames_used']} frames)",
        f"  the same from capture (render included) p50 / p99 {f(r['capture_latency_p50_ms'])} "
        f"{f(r['capture_latency_p99_ms'])} ms",
        f"  setpoint gap p50 / p99 / max                     {f(r['gap_p50_ms'])} "
        f"{f(r['gap_p99_ms'])} {f(r['gap_max_ms'])} ms ({r['setpoints']} setpoints)",
        f"  peak memory (RSS)                                {r['peak_rss_mb']:7.0f} MB",
        f"  person in view {100 * r['in_view']:.0f} % of the walk"
        + (f"; flight ended: {r['error']}" if r["error"] else "")])
