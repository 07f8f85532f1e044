"""``groundstation bench pipeline``: frame → setpoint latency and setpoint gaps in a follow
dry run with both networks and the detector working (NSIDORA on every frame; HOG, tracker and
the heading network on every frame), in real time on the wall clock (on the lockstep clock
inference takes no time, so latencies would read zero), setpoints streamed at 50 Hz.

Latency: from a frame's arrival at the ground station (for the simulated camera: when its
render is ready — the render stands in for the camera and the video link) to the first
setpoint sent after the command its person track caused; also from the frame's capture (the
pose rendered), which adds the render. Gaps: between consecutive setpoint sends. The control
step runs on each new person track and the stream sends a changed setpoint at once.

Then the same flight again with the simulator (world, walker, Crazyflie, camera) in a process
of its own, reached as a real drone is: cflib over ``udp://`` (``sim.udp``) and the frames
through OpenCV's capture of an MJPEG stream (``sim.video``). There the ground station's
process holds only what a real flight runs; the two still share the 2 cores."""
from __future__ import annotations

import resource
from pathlib import Path

import numpy as np

SHIPPED = Path(__file__).resolve().parent.parent.parent / "models"
START_AFTER_S = 3.0  # s before the walker sets off: from the start (dry run), from take-off (apart)


def _pct(values, q):
    return float(np.percentile(values, q)) * 1000 if len(values) else None


def run(map_path: str = "maps/lab.yaml", seed: int = 0, detector: str = "people",
        walk_m: float = 10.0, apart: bool = True) -> dict:
    """The dry run in one process, then (``apart``, not with the oracle detector, whose
    boxes come with the simulator's frames) the simulator in its own (``run_apart``) under
    the key "apart"."""
    r = run_in_process(map_path, seed, detector, walk_m)
    r["apart"] = run_apart(map_path, seed, detector, walk_m) \
        if apart and detector != "oracle" else None
    return r


def run_in_process(map_path: str = "maps/lab.yaml", seed: int = 0, detector: str = "people",
                   walk_m: float = 10.0) -> dict:
    from ..maps import load_map
    from ..perception.nsidora import NSIDORA
    from ..sim.dryrun import dry_run_follow
    m = load_map(map_path)
    heading = SHIPPED / "heading.pt"
    nsidora = SHIPPED / "nsidora.pt"
    r = dry_run_follow(m, seed=seed, walk=_walk(walk_m), detector=detector,
                       heading_model=str(heading) if heading.exists() else None,
                       model=NSIDORA(nsidora) if nsidora.exists() else None,
                       progress=lambda line: None, realtime=True, mode="stream",
                       start_after=START_AFTER_S, extra_people=False)
    rep = r.report
    from_capture = rep.latencies_s() if rep else []
    return {"map": map_path, "detector": detector,
            **_figures(rep.latencies_s(r.arrivals) if rep else [], rep),
            "capture_latency_p50_ms": _pct(from_capture, 50),
            "capture_latency_p99_ms": _pct(from_capture, 99),
            "in_view": r.in_view, "flight_s": rep.flight_s if rep else None,
            "peak_rss_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024,
            "error": str(r.error) if r.error else None}


def _walk(walk_m: float):
    """The walk both flights follow: (path, drone start), straight along the lab's corridor
    from 2.2 m in front of the drone."""
    return [(2.2, 0.0), (2.2 + walk_m, 0.0)], (0.0, 0.0, 0.0)


def _figures(latencies: list[float], report) -> dict:
    """Latency percentiles and the setpoint stream's gaps (take-off and landing, handed to
    the high-level commander, are the gaps over 0.5 s: left out)."""
    sends = np.asarray(report.send_times if report else [])
    gaps = np.diff(sends)
    gaps = gaps[gaps < 0.5]
    return {"frames_used": len(latencies),
            "latency_p50_ms": _pct(latencies, 50), "latency_p95_ms": _pct(latencies, 95),
            "latency_p99_ms": _pct(latencies, 99), "latency_max_ms": _pct(latencies, 100),
            "setpoints": int(len(sends)), "gap_p50_ms": _pct(gaps, 50),
            "gap_p99_ms": _pct(gaps, 99), "gap_max_ms": _pct(gaps, 100)}


def _serve_walk(map_path: str, seed: int, walk, fps: float, start_after: float, conn) -> None:
    """The simulator's process for :func:`run_apart`: the world with the walker, the
    Crazyflie as a UDP peer, the FPV camera as an MJPEG stream; their addresses are sent on
    ``conn``, and it serves until told to stop (or the bench goes away)."""
    from ..maps import load_map
    from ..sim.camera import SimCamera
    from ..sim.crazyflie import SimCrazyflie
    from ..sim.udp import UdpServer
    from ..sim.video import VideoServer
    from ..sim.world import MapWorld
    try:
        m = load_map(map_path)
        path, start = walk
        world = MapWorld(m, seed, people=[(path, 1.0)])
        world.walkers[0].travelled = world.walkers[0].offset = 0.0
        world.drone_starts_at(start[0], start[1])
        world.hold_people(after_takeoff_s=start_after)
        sim = SimCrazyflie(seed, start=(start[0], start[1], 0.0, start[2]), world=world,
                           name="bench")
        udp = UdpServer([sim], port=0).start()
        video = VideoServer(SimCamera(world, sim, fps=fps, seed=seed)).start()
    except Exception as exc:  # noqa: BLE001 - reported to the bench, which says it
        conn.send({"error": f"{exc.__class__.__name__}: {exc}"})
        return
    conn.send({"uri": udp.uris[0], "video": video.url})
    try:
        conn.recv()  # until the bench says stop
        conn.send({"frames": video.frames, "render_ms_p50":
                   float(np.median(video.render_s)) * 1000 if video.render_s else None,
                   "crashed": bool(sim.crashed)})
    except (EOFError, OSError):
        pass
    finally:
        video.close()
        udp.close()


def run_apart(map_path: str = "maps/lab.yaml", seed: int = 0, detector: str = "people",
              walk_m: float = 10.0, fps: float = 15.0) -> dict:
    """The same follow flight with the simulator in a process of its own, reached as a real
    drone is: cflib over ``udp://`` and the camera through OpenCV's capture of an MJPEG
    stream. The ground station's process then holds only the ground station, as in a real
    flight; latency counts from when a frame's read returned (its arrival)."""
    import asyncio
    import multiprocessing

    from ..camera import CaptureCamera
    from ..control.follow import FollowConfig
    from ..drone import Drone
    from ..following import follow_person
    from ..maps import load_map
    from ..perception.heading import HeadingEstimator
    from ..perception.nsidora import NSIDORA
    from ..perception.people import PersonPerception, make_detector
    from ..sim.world import CameraSpec
    m = load_map(map_path)
    walk, start_after = _walk(walk_m), START_AFTER_S
    ctx = multiprocessing.get_context("spawn")  # no MuJoCo or OpenGL state inherited
    here, there = ctx.Pipe()
    proc = ctx.Process(target=_serve_walk, args=(map_path, seed, walk, fps, start_after, there),
                       name="bench-simulator", daemon=True)
    proc.start()
    sim_stats: dict = {}
    try:
        if not here.poll(60):
            raise RuntimeError("the simulator's process did not start in 60 s")
        where = here.recv()
        if "error" in where:
            raise RuntimeError(f"the simulator's process failed: {where['error']}")
        heading = SHIPPED / "heading.pt"
        nsidora = SHIPPED / "nsidora.pt"
        people = PersonPerception(make_detector(detector),
                                  HeadingEstimator(heading) if heading.exists() else None,
                                  CameraSpec().focal_px)
        report = asyncio.run(follow_person(
            Drone(mode="stream"), where["uri"], CaptureCamera(where["video"], fps_hint=fps),
            NSIDORA(nsidora), people, m, walk[1], duration=start_after + walk_m + 4.0,
            config=FollowConfig(), progress=lambda line: None))
        error = None
    except Exception as exc:  # noqa: BLE001 - a bench reports what ended the flight
        report, error = None, exc
    finally:
        if proc.is_alive():
            here.send("stop")
            if here.poll(10):
                sim_stats = here.recv()
        proc.join(timeout=10)
        if proc.is_alive():
            proc.terminate()
    return {"map": map_path, "detector": detector,
            **_figures(report.latencies_s() if report else [], report),
            "in_view": report.in_view if report else 0.0,
            "frames_served": sim_stats.get("frames"),
            "render_ms_p50": sim_stats.get("render_ms_p50"),
            "collisions": int(sim_stats.get("crashed", False)),
            "error": str(error) if error else None}


def format_table(r: dict) -> str:
    def f(v):
        return "n/a" if v is None else f"{v:7.1f}"
    lines = [
        f"pipeline: follow dry run in real time on {r['map']}, detector {r['detector']}, "
        f"NSIDORA + heading, setpoints streamed at 50 Hz; the simulator in the ground "
        f"station's process",
        f"  frame → setpoint latency p50 / p95 / p99 / max   {f(r['latency_p50_ms'])} "
        f"{f(r['latency_p95_ms'])} {f(r['latency_p99_ms'])} {f(r['latency_max_ms'])} ms "
        f"({r['frames_used']} frames)",
        f"  the same from capture (render included) p50 / p99 {f(r['capture_latency_p50_ms'])} "
        f"{f(r['capture_latency_p99_ms'])} ms",
        f"  setpoint gap p50 / p99 / max                     {f(r['gap_p50_ms'])} "
        f"{f(r['gap_p99_ms'])} {f(r['gap_max_ms'])} ms ({r['setpoints']} setpoints)",
        f"  peak memory (RSS)                                {r['peak_rss_mb']:7.0f} MB",
        f"  person in view {100 * r['in_view']:.0f} % of the walk"
        + (f"; flight ended: {r['error']}" if r["error"] else "")]
    a = r.get("apart")
    if a:
        lines += [
            "the same flight with the simulator in its own process, reached as a drone is "
            "(cflib over udp://, the camera as an MJPEG stream through OpenCV's capture)",
            f"  frame → setpoint latency p50 / p95 / p99 / max   {f(a['latency_p50_ms'])} "
            f"{f(a['latency_p95_ms'])} {f(a['latency_p99_ms'])} {f(a['latency_max_ms'])} ms "
            f"({a['frames_used']} frames, from each frame's arrival)",
            f"  setpoint gap p50 / p99 / max                     {f(a['gap_p50_ms'])} "
            f"{f(a['gap_p99_ms'])} {f(a['gap_max_ms'])} ms ({a['setpoints']} setpoints)",
            f"  person detected in {100 * a['in_view']:.0f} % of the control ticks"
            + (f"; flight ended: {a['error']}" if a["error"] else "")]
    return "\n".join(lines)
