"""The simulated FPV camera served as an MJPEG stream (``sim.video``), read back through the
ground station's own capture path, and the pipeline bench with the simulator apart."""
import asyncio
import json
import urllib.error
import urllib.request

import cv2
import numpy as np
import pytest

from groundstation import cli
from groundstation.camera import CaptureCamera
from groundstation.maps import load_map
from groundstation.sim import SimCrazyflie
from groundstation.sim.camera import Artefacts, SimCamera
from groundstation.sim.video import VideoServer
from groundstation.sim.world import MapWorld

from conftest import served_lab


@pytest.fixture
def served_view():
    m = load_map("maps/lab.yaml")
    world = MapWorld(m, seed=3)
    world.drone_starts_at(*m.start.xy)
    sim = SimCrazyflie(3, start=(*m.start.xy, 0.0, 0.0), world=world)
    sim.body.z = 1.0  # a still drone at cruise height: every frame shows the same view
    server = VideoServer(SimCamera(world, sim, fps=20, artefacts=Artefacts.none())).start()
    truth = cv2.cvtColor(MapWorld(m, seed=3).render(*m.start.xy, 1.0, 0.0), cv2.COLOR_RGB2BGR)
    yield server, truth
    server.close()


def test_the_stream_read_by_capture_camera_shows_the_rendered_view(served_view):
    server, truth = served_view

    async def read(n):
        cam = CaptureCamera(server.url)
        await cam.start()
        frames, seen = [], cam.frames.version
        try:
            while len(frames) < n:
                frames.append(await asyncio.wait_for(cam.frames.next(seen), 10))
                seen = cam.frames.version
        finally:
            await cam.close()
        return frames

    frames = asyncio.run(read(5))
    assert all(f.image.shape == truth.shape for f in frames)
    assert [f.seq for f in frames] == sorted({f.seq for f in frames})  # each picture once
    ts = [f.t for f in frames]
    assert all(b > a for a, b in zip(ts, ts[1:]))  # stamped on arrival, in order
    # JPEG at quality 90 of the same render: a few levels off at most, on average
    err = np.abs(frames[-1].image.astype(int) - truth.astype(int)).mean()
    assert err < 4.0
    # and not just any picture: another view of the lab is far off
    other = cv2.cvtColor(MapWorld(load_map("maps/lab.yaml"), seed=3).render(
        *load_map("maps/lab.yaml").start.xy, 1.0, 180.0), cv2.COLOR_RGB2BGR)
    assert np.abs(frames[-1].image.astype(int) - other.astype(int)).mean() > 4 * err


def test_the_stream_is_at_its_path_only(served_view):
    server, _ = served_view
    with pytest.raises(urllib.error.HTTPError) as e:
        urllib.request.urlopen(server.url.replace("fpv.mjpg", "index.html"), timeout=5)
    assert e.value.code == 404


def test_sim_serve_refuses_a_camera_without_a_map(capsys):
    assert cli.main(["sim", "serve", "--video-port", "0"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "--video-port needs --map" in err[0]


def test_pipeline_bench_flies_with_the_simulator_in_its_own_process():
    from groundstation.bench import pipeline
    r = pipeline.run_apart(walk_m=3.0)
    assert r["error"] is None
    assert r["frames_served"] > 50 and r["frames_used"] > 20  # frames crossed and drove it
    assert 0.0 < r["latency_p50_ms"] <= r["latency_p99_ms"] < 1000.0
    assert r["setpoints"] > 200 and r["gap_p50_ms"] == pytest.approx(20.0, abs=5.0)  # 50 Hz
    assert r["collisions"] == 0 and r["in_view"] > 0.5
    table = pipeline.format_table({**r, "capture_latency_p50_ms": None, "apart": r,
                                   "capture_latency_p99_ms": None, "peak_rss_mb": 0.0})
    assert "simulator in its own process" in table and "from each frame's arrival" in table


def test_a_stream_whose_server_goes_says_so_once(served_view, capfd):
    server, _ = served_view

    async def watch():
        cam = CaptureCamera(server.url)
        await cam.start()
        try:
            await asyncio.wait_for(cam.frames.next(0), 10)
            server.close()
            for _ in range(100):
                if cam.health(0.0).ended:
                    break
                await asyncio.sleep(0.1)
            return cam.health(0.0)
        finally:
            await cam.close()

    health = asyncio.run(watch())
    assert health.ended and health.error == "the stream stopped delivering frames"
    assert "Stream ends prematurely" not in capfd.readouterr().err  # no FFmpeg chatter


def test_sim_serve_prints_where_each_drone_s_camera_streams():
    with served_lab("--fps", "10", "--people-wait", "1") as (uri, url, line):
        assert "(10 fps)" in line
        cap = cv2.VideoCapture(url)
        frames = [cap.read() for _ in range(3)]
        cap.release()
        assert all(ok and image.shape == (160, 256, 3) for ok, image in frames)


def test_a_camera_that_fails_ends_its_stream_and_says_why():
    import threading

    class Breaking:
        fps, world = 20.0, type("W", (), {"close": lambda self: None})()
        fail = threading.Event()

        def capture(self):
            if self.fail.is_set():
                raise RuntimeError("no GL context")
            return np.zeros((16, 16, 3), np.uint8), None, 0.0

    camera = Breaking()
    server = VideoServer(camera).start()
    try:
        cap = cv2.VideoCapture(server.url)
        first = cap.read()[0]
        camera.fail.set()
        reads = [cap.read()[0] for _ in range(10)]
        cap.release()
        assert first and not reads[-1]  # pictures, then the end of the stream
        assert server.error == "the camera's render failed: RuntimeError: no GL context"
    finally:
        server.close()


def test_follow_flies_a_served_drone_from_the_place_named_by_from():
    # The real follow path end to end, as with a Crazyflie: cflib over udp://, the camera an
    # MJPEG stream through OpenCV's capture, the estimator reset at --from's place.
    import subprocess
    import sys

    with served_lab("--fps", "15") as (uri, url, _):
        out = subprocess.run([sys.executable, "-m", "groundstation", "follow", "--uri", uri,
                              "--camera", url, "--from", "room231", "--duration", "3",
                              "--heading", "none", "--json"],
                             capture_output=True, text=True, timeout=120)
    lines = out.stdout.splitlines()
    assert out.returncode in (0, 5), out.stderr  # 5: the person was lost (after landing)
    assert any("estimator reset at (4.0, 0.0)" in line for line in lines), lines  # room231
    assert any(line.startswith("landed after") for line in lines), lines
    assert set(json.loads(lines[-1])) >= {"in_view", "distance_error_m", "flight_s"}
