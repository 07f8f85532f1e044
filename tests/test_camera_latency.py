"""The camera's latency: the simulated receiver that hands frames over late, stamping, and
`groundstation camera latency` measuring it from the drone's turns."""
import asyncio
import json
import math

import cv2
import numpy as np
import pytest

from groundstation import cli
from groundstation.camera_latency import (best_lag, estimate, gyro_turn_rates,
                                          picture_turn_rates, wiggle)
from groundstation.errors import CameraError
from groundstation.maps import load_map
from groundstation.sim import SimCrazyflie, clock
from groundstation.sim.camera import Artefacts, SimCamera
from groundstation.sim.world import MapWorld
from groundstation.types import Pose

from conftest import DRY_RUN_COMMANDS, served_lab


def _texture(w=256, h=160, seed=0):
    rng = np.random.default_rng(seed)
    base = cv2.resize(rng.integers(0, 255, (h // 3, w, 3), dtype=np.uint8),
                      (3 * w, h), interpolation=cv2.INTER_LINEAR)
    return cv2.GaussianBlur(base, (0, 0), 1.0)


def _turning(latency: float, seconds: float = 10.0, fps: float = 30.0, hfov: float = 90.0):
    """Poses of a drone yawing to the wiggle (50 Hz, firmware ms, arriving 4 ms later) and
    frames of a panorama panned by its yaw ``latency`` s before each frame's stamp."""
    f = 128 / math.tan(math.radians(hfov) / 2)
    t = np.arange(0.0, seconds, 0.001)
    yaw = np.cumsum([math.radians(wiggle(x)) * 0.001 for x in t])
    poses = [Pose(float(x) + 0.004, 0, 0, 1, math.degrees(float(y)), 0, 0, int(round(x * 1000)))
             for x, y in zip(t[::20], yaw[::20])]
    pano = _texture()
    frames = []
    for stamp in np.arange(0.5, seconds, 1 / fps):
        a = float(np.interp(stamp - latency, t, yaw))
        shift = f * math.tan(a)  # turning left moves the scene right
        move = np.float32([[1, 0, shift - 256], [0, 1, 0]])
        frames.append((float(stamp), cv2.warpAffine(pano, move, (256, 160),
                                                    flags=cv2.INTER_LINEAR)))
    return poses, frames


@pytest.mark.parametrize("latency", [0.0, 0.07, 0.18])
def test_a_known_delay_between_the_turns_and_the_picture_is_found(latency):
    poses, frames = _turning(latency)
    r = estimate(poses, frames, 90.0)
    assert r.latency_s == pytest.approx(latency, abs=0.006)
    assert r.correlation > 0.95 and r.kept > 0.6
    assert all(abs(s - latency) < 0.025 for s in r.segments_s)  # thirds: a spread, rougher
    assert "camera latency" in r.summary()


def test_the_picture_turns_with_the_drone_in_the_drone_s_sense():
    pano = _texture()
    frames = [(k / 30, pano[:, 256 - 3 * k:512 - 3 * k]) for k in range(5)]  # scene moves right
    t, rate = picture_turn_rates(frames, 90.0)
    assert t == pytest.approx([(k + 0.5) / 30 for k in range(4)])
    assert rate == pytest.approx([math.atan2(3, 128) * 30] * 4, rel=0.05)  # left: positive


def test_gyro_rates_follow_the_firmware_clock_across_its_wrap():
    start = (1 << 24) - 50
    poses = [Pose(10.0 + 0.02 * k + (0.03 if k % 3 else 0.0), 0, 0, 1, 10.0 * k, 0, 0,
                  (start + 20 * k) % (1 << 24)) for k in range(10)]
    t, rate = gyro_turn_rates(poses)
    assert np.diff(t) == pytest.approx([0.02] * 8)  # the firmware's spacing, not the jitter
    assert rate == pytest.approx([math.radians(10.0) / 0.02] * 9)


def test_outliers_of_the_phase_correlation_are_left_out():
    poses, frames = _turning(0.1)
    gyro = gyro_turn_rates(poses)
    t, rate = picture_turn_rates(frames, 90.0)
    rate = rate.copy()
    rate[::15] = 7.0  # a torn frame, a plain wall: shifts that mean nothing
    lag, corr, kept = best_lag(gyro, (t, rate))
    assert lag == pytest.approx(0.1, abs=0.006) and kept < len(t) - len(t) // 15 + 2


def test_what_cannot_be_measured_says_what_to_do():
    poses, frames = _turning(0.1)
    with pytest.raises(CameraError, match="too short"):
        estimate(poses[:10], frames[:10])
    still = [Pose(p.t, 0, 0, 1, 0.0, 0, 0, p.fw_ms) for p in poses]
    with pytest.raises(CameraError, match="hardly turned.*turn it left and right"):
        estimate(still, frames)
    rng = np.random.default_rng(1)
    noise = [(t, rng.integers(0, 255, img.shape, dtype=np.uint8)) for t, img in frames]
    with pytest.raises(CameraError, match="did not follow the turns.*textured"):
        estimate(poses, noise)


def test_a_late_receiver_hands_frames_over_late_stamped_when_taken_or_when_they_arrive():
    m = load_map("maps/lab.yaml")

    def run(**kw):
        world = MapWorld(m, seed=1)
        sim = SimCrazyflie(1, start=(*m.start.xy, 0.0, 0.0), world=world)
        cam = SimCamera(world, sim, fps=20, artefacts=Artefacts.none(), **kw)

        async def main():
            await cam.start()
            got = []
            for _ in range(5):
                frame = await cam.frames.next()
                got.append((frame.t, frame.truth.t, asyncio.get_running_loop().time()))
            await cam.close()
            return got
        return clock.run(main, sims=[sim]), dict(cam.arrivals)

    for stamped in (True, False):
        got, arrivals = run(latency=0.12, stamped=stamped)
        for stamp, truth_t, seen in got:
            taken = min(arrivals, key=lambda t: abs(arrivals[t] - seen))
            assert arrivals[taken] - taken == pytest.approx(0.12, abs=1e-6)
            assert truth_t == stamp == pytest.approx(taken if stamped else arrivals[taken])
    got, arrivals = run()
    assert all(arrivals[t] == t for t in arrivals)  # no latency: at once


def test_capture_stamps_frames_the_latency_before_the_read(tmp_path):
    from test_world_camera import _write_video
    path = tmp_path / "v.avi"
    _write_video(path, [np.full((48, 64, 3), 10 * i, np.uint8) for i in range(10)], fps=30.0)

    async def stamps(latency):
        from groundstation.camera import CaptureCamera
        cam = CaptureCamera(str(path), latency=latency)
        await cam.start()
        frame = await cam.frames.next(timeout=2.0)
        now = asyncio.get_running_loop().time()
        await cam.close()
        return now - frame.t
    assert asyncio.run(stamps(0.25)) >= 0.25
    assert asyncio.run(stamps(0.0)) < 0.2


def test_camera_latency_dry_run_measures_the_simulated_receiver(capsys):
    rc = cli.main(["camera", "latency", "--dry-run", "--simulate", "120", "--seconds", "8",
                   "--json"])
    out = capsys.readouterr().out
    r = json.loads(out.strip().splitlines()[-1])
    assert rc == 0 and 110 <= r["latency_ms"] <= 130, out
    assert f"--camera-latency {r['latency_ms']}" in out
    assert r["correlation"] > 0.9 and r["frames"] > 200


def test_camera_latency_by_hand_with_nobody_turning_says_so(capsys):
    rc = cli.main(["camera", "latency", "--dry-run", "--by-hand", "--seconds", "5"])
    captured = capsys.readouterr()
    assert rc == 6 and "hardly turned" in captured.err
    assert "turn the drone left and right by hand" in captured.out


def test_camera_latency_of_a_served_drone_through_its_video_stream(capsys):
    # The real path: cflib over UDP, the picture as MJPEG over HTTP through OpenCV's
    # capture, which adds its own ~20-35 ms to the served 100.
    with served_lab("--camera-latency", "100", "--fps", "30") as (uri, url, _):
        rc = cli.main(["camera", "latency", "--uri", uri, "--camera", url, "--seconds", "6",
                       "--json"])
    out = capsys.readouterr().out
    r = json.loads(out.strip().splitlines()[-1])
    assert rc == 0 and 105 <= r["latency_ms"] <= 160, out


def test_fly_and_follow_take_the_latency_to_their_cameras(dry_run_keywords, capsys):
    for argv in DRY_RUN_COMMANDS:
        assert dry_run_keywords(argv + ["--camera-latency", "85"])["camera_latency"] == \
            pytest.approx(0.085)
    with pytest.raises(SystemExit) as refused:
        cli.main(["fly", "--to", "room235", "--dry-run", "--camera-latency", "400"])
    assert refused.value.code == 2 and "--camera-latency" in capsys.readouterr().err
