"""``groundstation bench perception``: frames per second of the obstacle networks, batch-1,
preprocessing and decoding included (BGR frame → distances; for the two-stream model also the
optical flow), on every installed runtime, side by side in one run."""
from __future__ import annotations

from pathlib import Path

import numpy as np
import torch

from . import rate
from ..perception.nsidora import INPUT_HW, FrameDistances, NSIDORNet, TwoStreamNet, flow_input

SHIPPED = Path(__file__).resolve().parent.parent.parent / "models" / "nsidora.pt"
SHIPPED_HEADING = SHIPPED.with_name("heading.pt")
BACKENDS = ("openvino", "onnx", "torch")


def run(seconds: float = 3.0, threads: int = 1) -> dict:
    torch.set_num_threads(threads)
    rng = np.random.default_rng(0)
    frames = [rng.integers(0, 255, (*INPUT_HW, 3), dtype=np.uint8) for _ in range(2)]
    if SHIPPED.exists():
        from ..perception import checkpoint
        net, ck = checkpoint.load(SHIPPED, expect="nsidora")
        config, which = ck["config"], str(SHIPPED.name)
    else:
        net, config, which = NSIDORNet().eval(), {}, "untrained weights (speed only)"
    two = TwoStreamNet().eval()
    result = {"weights": which, "threads": threads}
    for name, model, cfg in (("nsidora", net, config), ("two_stream", two, {"model": "two-stream"})):
        for backend in BACKENDS:
            try:
                fd = FrameDistances(model, cfg, backend, threads)
            except ImportError:
                continue
            result[f"{name}_{backend}_fps"] = rate(
                lambda n: fd(frames[n % 2], frames[(n + 1) % 2]), seconds)
            result[f"{name}_{backend}_runtime"] = fd.backend
    result["optical_flow_fps"] = rate(lambda n: flow_input(frames[(n + 1) % 2], frames[n % 2]),
                                      seconds)
    for name in ("nsidora", "two_stream"):
        best = max((b for b in BACKENDS if f"{name}_{b}_fps" in result),
                   key=lambda b: result[f"{name}_{b}_fps"])
        result[f"{name}_fps"] = result[f"{name}_{best}_fps"]
        result[f"{name}_runtime"] = result[f"{name}_{best}_runtime"]
    result["speedup"] = result["nsidora_fps"] / result["two_stream_fps"]
    _heading(result, seconds, threads, rng)
    return result


def _heading(result: dict, seconds: float, threads: int, rng) -> None:
    """The heading network on a person's box in a frame (crop, resize, network, bearing), and
    the person detectors (HOG, models/people.pt) on a frame, as the follow flight runs them."""
    from ..perception import checkpoint
    from ..perception.heading import HeadingEstimator, HeadingNet
    from ..perception.people import HogDetector, LearnedDetector
    path = SHIPPED_HEADING
    if not path.exists():  # speed only: an untrained network of the shipped shape
        import tempfile
        path = Path(tempfile.mkdtemp()) / "heading.pt"
        checkpoint.save(path, "heading", HeadingNet("mobile", "vanilla", 64),
                        {"extractor": "mobile", "estimator": "vanilla", "size": 64})
        result["heading_weights"] = "untrained weights (speed only)"
    else:
        result["heading_weights"] = path.name
    frame = rng.integers(0, 255, (*INPUT_HW, 3), dtype=np.uint8)
    box = (100.0, 30.0, 140.0, 140.0)
    for backend in BACKENDS:
        try:
            est = HeadingEstimator(path, backend, threads)
        except ImportError:
            continue
        result[f"heading_{backend}_fps"] = rate(lambda n: est(frame, box, 128.0), seconds)
        result[f"heading_{backend}_runtime"] = est.backend
    best = max((b for b in BACKENDS if f"heading_{b}_fps" in result),
               key=lambda b: result[f"heading_{b}_fps"])
    result["heading_fps"] = result[f"heading_{best}_fps"]
    result["heading_runtime"] = result[f"heading_{best}_runtime"]
    hog = HogDetector()
    result["hog_detector_fps"] = rate(lambda n: hog(frame), seconds, warmup=2)
    people = SHIPPED.with_name("people.pt")
    if people.exists():
        det = LearnedDetector(people, threads=threads)
        result["people_detector_fps"] = rate(lambda n: det(frame), seconds)
        result["people_detector_runtime"] = det.backend


def format_table(r: dict) -> str:
    lines = [f"perception, batch-1, preprocessing and decoding included, {r['threads']} "
             f"thread(s), NSIDORA weights: {r['weights']}", f"{'':46s} frames/s"]
    for name, label in (("nsidora", "NSIDORA"), ("two_stream", "two-stream (flow included)")):
        for b in BACKENDS:
            if f"{name}_{b}_fps" in r:
                lines.append(f"  {label + ', ' + r[f'{name}_{b}_runtime']:44s} "
                             f"{r[f'{name}_{b}_fps']:8.0f}")
    lines.append(f"  {'optical flow alone (Farnebäck)':44s} {r['optical_flow_fps']:8.0f}")
    lines.append(f"  {'NSIDORA / two-stream (best of each)':44s} {r['speedup']:8.1f}×")
    for b in BACKENDS:
        if f"heading_{b}_fps" in r:
            lines.append(f"  {'heading (' + r['heading_weights'] + '), ' + r[f'heading_{b}_runtime']:44s} "
                         f"{r[f'heading_{b}_fps']:8.0f}")
    lines.append(f"  {'HOG people detector (3 passes, 256×160)':44s} {r['hog_detector_fps']:8.0f}")
    if "people_detector_fps" in r:
        lines.append(f"  {'person detector (people.pt), ' + r['people_detector_runtime']:44s} "
                     f"{r['people_detector_fps']:8.0f}")
    return "\n".join(lines)
