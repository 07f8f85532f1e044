"""`groundstation doctor`: what this machine has for flying, and what to fix.

Each check answers ok, a note (something only some flights need: the Crazyradio, the FPV
receiver) or a failure (something every flight needs: the shipped models, the runtimes,
OpenCV's video, the simulator), with the fix in the same line. The network timings are
short (a second each): ``groundstation bench perception`` measures properly.
"""
from __future__ import annotations

import glob
import importlib.metadata as metadata
import os
import sys
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

MODELS = Path(__file__).resolve().parent.parent / "models"
SHIPPED = (("nsidora.pt", "nsidora"), ("heading.pt", "heading"), ("people.pt", "people"))
CAMERA_FPS = 30.0  # a frame every 33 ms: a network slower than this falls behind the camera
PACKAGES = ("torch", "cflib", "opencv-python-headless", "mujoco", "onnxruntime", "openvino",
            "networkx")


@dataclass
class Finding:
    name: str
    level: str  # "ok", "note" (only some flights need it) or "fail"
    text: str


def _version(package: str) -> str | None:
    try:
        return metadata.version(package)
    except metadata.PackageNotFoundError:
        return None


def _rate(step, seconds: float = 1.0) -> float:
    from .bench import rate
    return rate(step, seconds, warmup=3)


def python() -> Finding:
    v = sys.version_info
    ok = v >= (3, 11)
    return Finding("python", "ok" if ok else "fail",
                   f"{v.major}.{v.minor}.{v.micro}" + ("" if ok else ": 3.11 or newer is needed"))


def packages() -> Finding:
    found = {p: _version(p) for p in PACKAGES}
    if found["opencv-python-headless"] is None:  # any OpenCV wheel will do
        import cv2
        found["opencv-python-headless"] = cv2.__version__
    missing = [p for p, v in found.items() if v is None and p != "openvino"]
    text = ", ".join(f"{p.split('-')[0]} {v}" for p, v in found.items() if v)
    if missing:
        return Finding("packages", "fail", f"{text}; missing {', '.join(missing)}: run "
                                           f"`python3 -m pip install -e .` in the checkout")
    return Finding("packages", "ok", text)


def models() -> Finding:
    from .perception import checkpoint
    parts = []
    for name, arch in SHIPPED:
        try:
            model, _ = checkpoint.load(MODELS / name, expect=arch)
        except Exception as exc:  # noqa: BLE001 - each broken file is reported, not raised
            return Finding("models", "fail", f"{exc}; restore models/ from the repository "
                                             f"(git checkout models/)")
        params = sum(p.numel() for p in model.parameters())
        parts.append(f"{name} ({params:,} parameters)")
    return Finding("models", "ok", ", ".join(parts))


def obstacle_network() -> Finding:
    from .perception.nsidora import INPUT_HW, NSIDORA
    from .types import Frame
    model = NSIDORA(MODELS / "nsidora.pt")
    image = np.random.default_rng(0).integers(0, 255, (*INPUT_HW, 3), dtype=np.uint8)
    fps = _rate(lambda n: model(Frame(float(n), image, n, "doctor")))
    level = "ok" if fps >= CAMERA_FPS else "fail"
    return Finding("obstacle network", level, f"NSIDORA {fps:.0f} frames/s batch-1 on "
                   f"{model.backend}" + ("" if level == "ok" else
                                         f": slower than a {CAMERA_FPS:.0f} fps camera; close "
                                         f"other programs or use a faster laptop"))


def person_detector() -> Finding:
    from .perception.nsidora import INPUT_HW
    from .perception.people import LearnedDetector
    det = LearnedDetector(MODELS / "people.pt")
    image = np.random.default_rng(1).integers(0, 255, (*INPUT_HW, 3), dtype=np.uint8)
    fps = _rate(lambda n: det(image))
    level = "ok" if fps >= CAMERA_FPS else "fail"
    return Finding("person detector", level, f"{fps:.0f} frames/s on {det.backend}"
                   + ("" if level == "ok" else ": slower than the camera; `follow --detector "
                                               "hog` is slower still, so use a faster laptop"))


def opencv() -> Finding:
    import cv2
    problems = []
    if not cv2.videoio_registry.hasBackend(cv2.CAP_FFMPEG):
        problems.append("no FFmpeg (camera streams and recordings need it): install "
                        "opencv-python-headless from PyPI")
    if not hasattr(cv2, "HOGDescriptor"):
        problems.append("no HOGDescriptor (`--detector hog`): OpenCV 4.x or the contrib build")
    with tempfile.TemporaryDirectory() as tmp:
        path = os.path.join(tmp, "check.avi")
        w = cv2.VideoWriter(path, cv2.VideoWriter_fourcc(*"MJPG"), 15, (256, 160))
        for _ in range(3):
            w.write(np.zeros((160, 256, 3), np.uint8))
        w.release()
        n, cap = 0, cv2.VideoCapture(path)
        while cap.read()[0]:
            n += 1
        if n != 3:
            problems.append("cannot write and read back an MJPG video (`--record`)")
    text = f"{cv2.__version__}: " + ("; ".join(problems) if problems else
                                            "FFmpeg for streams and recordings, MJPG, HOG")
    return Finding("opencv", "fail" if problems else "ok", text)


def simulator() -> Finding:
    try:
        from .maps import load_map
        from .sim.world import MapWorld
        world = MapWorld(load_map("lab"), 0, people=[])
        try:
            world.render(0.0, 0.0, 1.0, 0.0)
            t0 = time.perf_counter()
            for _ in range(5):
                world.render(0.0, 0.0, 1.0, 0.0)
            ms = (time.perf_counter() - t0) / 5 * 1e3
        finally:
            world.close()
    except Exception as exc:  # noqa: BLE001 - any failure to render is the finding
        gl = os.environ.get("MUJOCO_GL", "")
        return Finding("simulator", "fail", f"MuJoCo cannot render offscreen (MUJOCO_GL={gl}: "
                       f"{exc.__class__.__name__}: {str(exc)[:80]}): install libegl1 "
                       f"(Debian), or set MUJOCO_GL=osmesa with libosmesa6")
    return Finding("simulator", "ok", f"MuJoCo {_version('mujoco')} renders 256x160 in "
                                      f"{ms:.0f} ms (MUJOCO_GL={os.environ.get('MUJOCO_GL')}): "
                                      f"dry runs work")


def crazyradio() -> Finding:
    from .drone import usb_backend, usb_problem
    if problem := usb_problem():
        return Finding("crazyradio", "note", f"{problem}, for the Crazyradio (dry runs do not "
                                             f"need it)")
    import usb.core
    if usb.core.find(idVendor=0x1915, idProduct=0x7777, backend=usb_backend()) is None:
        return Finding("crazyradio", "note", "none on USB (real flights need one; dry runs do "
                                             "not): plug it in, and on Linux add the udev rule "
                                             "(docs/real-drone.md)")
    return Finding("crazyradio", "ok", "a Crazyradio is plugged in: `groundstation scan` "
                                       "finds the drones it reaches")


def cameras() -> Finding:
    devices = sorted(glob.glob("/dev/video*"))
    if not devices:
        return Finding("cameras", "note", "no video device (/dev/video*): plug in the FPV "
                                          "receiver, then `groundstation camera check`")
    return Finding("cameras", "ok", f"{', '.join(devices)}: `groundstation camera check "
                                    f"--camera N` opens one")


CHECKS = (python, packages, models, obstacle_network, person_detector, opencv, simulator,
          crazyradio, cameras)


def run(checks=None, progress=None) -> list[Finding]:
    """Every check (default ``CHECKS``) in turn; a check that raises is a failure with its
    reason."""
    found = []
    for check in CHECKS if checks is None else checks:
        try:
            f = check()
        except Exception as exc:  # noqa: BLE001 - report it and go on to the next check
            f = Finding(check.__name__.replace("_", " "), "fail",
                        f"{exc.__class__.__name__}: {exc}")
        found.append(f)
        if progress:
            progress(f)
    return found
