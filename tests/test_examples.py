"""The scripts in examples/ run as their docstrings say, against the simulator served over
UDP (and its camera as an MJPEG stream), so they cannot rot."""
import re
import subprocess
import sys
from pathlib import Path

import cv2
import pytest

from conftest import served_lab

ROOT = Path(__file__).resolve().parent.parent
EXAMPLES = ROOT / "examples"


@pytest.fixture
def served():
    """`sim serve` of the lab with its camera: (uri, camera url)."""
    with served_lab("--fps", "15") as (uri, url, _):
        yield uri, url


def example(name, *args, cwd=ROOT):
    return subprocess.run([sys.executable, str(EXAMPLES / name), *args], capture_output=True,
                          text=True, timeout=120, cwd=cwd)


def test_hover_and_land_flies_the_served_drone_forward_and_lands(served):
    out = example("hover_and_land.py", served[0])
    assert out.returncode == 0, out.stderr
    lines = out.stdout.splitlines()
    assert lines[0].startswith("battery 4.") and lines[1].startswith("at x = 1.5")


def test_fly_a_route_lands_at_the_place(served, tmp_path):
    out = example("fly_a_route.py", *served, "room231", cwd=tmp_path)  # any folder will do
    assert out.returncode == 0, out.stderr
    lines = out.stdout.splitlines()
    assert lines[0] == "dock -> room231 (4.0 m)"
    miss = float(re.match(r"landed (\d\.\d\d) m from room231", lines[-1]).group(1))
    assert miss < 0.5


def test_obstacle_distances_reads_a_video_file_frame_by_frame(tmp_path):
    from groundstation.maps import load_map
    from groundstation.sim.world import MapWorld
    world = MapWorld(load_map("lab"), 0, people=[])
    video = tmp_path / "corridor.avi"
    writer = cv2.VideoWriter(str(video), cv2.VideoWriter_fourcc(*"MJPG"), 15, (256, 160))
    try:
        for x in (0.0, 1.0, 2.0, 3.0, 4.0):  # down the lab corridor toward its box
            writer.write(world.render(x, 0.0, 1.0, 0.0)[..., ::-1].copy())
    finally:
        writer.release()
        world.close()
    out = example("obstacle_distances.py", str(video), "9")  # more than the file has: it ends
    assert out.returncode == 0, out.stderr
    lines = out.stdout.splitlines()
    assert 3 <= len(lines) <= 5  # the newest frame only, if inference fell behind the file
    # Each line is NSIDORA's reading of that frame of the file, and its nearest window's zone.
    from groundstation.perception.nsidora import NSIDORA
    from groundstation.types import Frame
    model = NSIDORA(ROOT / "models" / "nsidora.pt")
    cap = cv2.VideoCapture(str(video))
    images = [cap.read()[1] for _ in range(5)]
    for line in lines:
        seq = int(re.match(r"frame +(\d+)", line).group(1))
        d = model(Frame(0.0, images[seq - 1], seq, "test"))
        nearest = min(d.left, d.centre, d.right)
        zone = "danger" if nearest < 0.5 else "safe" if nearest >= 2.0 else "decision"
        assert line.endswith(f"left {d.left:5.2f}  centre {d.centre:5.2f}  right "
                             f"{d.right:5.2f} m  ({zone})"), (line, d)
