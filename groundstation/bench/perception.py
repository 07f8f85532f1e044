"""``groundstation bench perception``: frames per second of the obstacle networks, batch-1,
preprocessing included (BGR frame → tensor; for the two-stream model also the optical flow),
with eager torch (channels-last) and onnxruntime, side by side in one run."""
from __future__ import annotations

import time
from pathlib import Path

import numpy as np
import torch

from ..perception.discretization import Discretization
from ..perception.nsidora import (INPUT_HW, NSIDORNet, TwoStreamNet, flow_input, onnx_session,
                                  to_tensor)

SHIPPED = Path(__file__).resolve().parent.parent.parent / "models" / "nsidora.pt"


def _fps(step, seconds: float) -> float:
    for _ in range(10):
        step(0)
    n, t0 = 0, time.perf_counter()
    while time.perf_counter() - t0 < seconds:
        step(n)
        n += 1
    return n / (time.perf_counter() - t0)


def run(seconds: float = 3.0, threads: int = 1) -> dict:
    torch.set_num_threads(threads)
    rng = np.random.default_rng(0)
    frames = [rng.integers(0, 255, (*INPUT_HW, 3), dtype=np.uint8) for _ in range(2)]
    disc = Discretization()
    if SHIPPED.exists():
        from ..perception import checkpoint
        net, _ = checkpoint.load(SHIPPED, expect="nsidora")
        which = str(SHIPPED.name)
    else:
        net, which = NSIDORNet().eval(), "untrained weights (speed only)"
    net = net.to(memory_format=torch.channels_last)
    two = TwoStreamNet().eval().to(memory_format=torch.channels_last)
    result = {"weights": which, "threads": threads}

    def nsidora_torch(n):
        with torch.inference_mode():
            p = torch.sigmoid(net(to_tensor(frames[n % 2]).contiguous(
                memory_format=torch.channels_last)))
        disc.decode_penalty(p[0] > 0.5)

    sess = onnx_session(net, (torch.zeros(1, 3, *INPUT_HW),), threads)

    def nsidora_onnx(n):
        p = torch.sigmoid(torch.from_numpy(sess.run(None, {"x0": to_tensor(frames[n % 2]).numpy()})[0]))
        disc.decode_penalty(p[0] > 0.5)

    def flow(n):
        return torch.from_numpy(flow_input(frames[(n + 1) % 2], frames[n % 2])).permute(
            2, 0, 1).unsqueeze(0)

    def two_torch(n):
        with torch.inference_mode():
            two(to_tensor(frames[n % 2]).contiguous(memory_format=torch.channels_last),
                flow(n).contiguous(memory_format=torch.channels_last))

    sess2 = onnx_session(two, (torch.zeros(1, 3, *INPUT_HW), torch.zeros(1, 3, *INPUT_HW)),
                         threads)

    def two_onnx(n):
        sess2.run(None, {"x0": to_tensor(frames[n % 2]).numpy(), "x1": flow(n).numpy()})

    def flow_only(n):
        flow(n)

    result["nsidora_torch_fps"] = _fps(nsidora_torch, seconds)
    if sess is not None:
        result["nsidora_onnx_fps"] = _fps(nsidora_onnx, seconds)
    result["two_stream_torch_fps"] = _fps(two_torch, seconds)
    if sess2 is not None:
        result["two_stream_onnx_fps"] = _fps(two_onnx, seconds)
    result["optical_flow_fps"] = _fps(flow_only, seconds)
    result["nsidora_fps"] = max(result.get("nsidora_onnx_fps", 0), result["nsidora_torch_fps"])
    result["two_stream_fps"] = max(result.get("two_stream_onnx_fps", 0),
                                   result["two_stream_torch_fps"])
    result["speedup"] = result["nsidora_fps"] / result["two_stream_fps"]
    return result


def format_table(r: dict) -> str:
    rows = [("NSIDORA, onnxruntime", r.get("nsidora_onnx_fps")),
            ("NSIDORA, torch channels-last", r["nsidora_torch_fps"]),
            ("two-stream, onnxruntime (flow included)", r.get("two_stream_onnx_fps")),
            ("two-stream, torch (flow included)", r["two_stream_torch_fps"]),
            ("optical flow alone (Farnebäck)", r["optical_flow_fps"])]
    lines = [f"perception, batch-1 with preprocessing, {r['threads']} thread(s), NSIDORA "
             f"weights: {r['weights']}", f"{'':44s} frames/s"]
    lines += [f"  {name:42s} {v:8.0f}" for name, v in rows if v is not None]
    lines.append(f"  NSIDORA / two-stream (best of each)         {r['speedup']:8.1f}×")
    return "\n".join(lines)
