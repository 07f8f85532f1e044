"""``groundstation eval depth``: the paper's metrics for a checkpoint on a data set."""
from __future__ import annotations

import sys
import tempfile
from pathlib import Path

import numpy as np

from ..errors import UsageError
from ..perception import checkpoint
from ..perception.nsidora import FrameDistances, discretization_of
from .depth_data import DepthFrames, generate
from .depth_metrics import evaluate_predictions, plot_per_class


def run(args) -> dict:
    """Scores the network as it flies: batch-1 through the flight's runtime (``--backend``),
    each frame with its preprocessing (and, for the two-stream model, the previous frame)."""
    model, ck = checkpoint.load(args.model)
    config = ck["config"]
    kind = config.get("model", "nsidora")
    disc = discretization_of(config)
    data = args.data
    if data is None:
        tmp = Path(tempfile.mkdtemp(prefix="gs-eval-"))
        generate(tmp, [args.map], args.frames, args.seed)
        data = [tmp]
    frames = DepthFrames(data, "all")
    if not len(frames) or not np.isfinite(frames.labels).any():
        raise UsageError(f"{data}: no frame with a label to score")
    net = FrameDistances(model, config, getattr(args, "backend", "auto"), 1, args.decoder)
    decoder = net.decoder
    result = evaluate_predictions(predict(net, frames, kind), frames.labels, disc)
    result["fps"] = batch1_fps(net)
    result.update(model=str(args.model), arch=ck["arch"], backend=net.backend,
                  decoder=decoder if kind != "two-stream" else "regression",
                  discretization=disc.strategy, frames=len(frames))
    if args.plot:
        plot_per_class(result["per_class_rmse_m"], args.plot,
                       f"{Path(args.model).name}: per-class RMSE ({disc.strategy}, {decoder})")
    d, s = result["danger"], result["safe"]
    print(f"{args.model} on {len(frames)} frames ({result['windows']} windows with a label):", file=sys.stderr)
    print(f"  danger area: accuracy {d['accuracy']:.3f}  precision {d['precision']:.3f}  "
          f"recall {d['recall']:.3f}  F1 {d['f1']:.3f}  ({d['support']} windows)")
    print(f"  safe area:   accuracy {s['accuracy']:.3f}  precision {s['precision']:.3f}  "
          f"recall {s['recall']:.3f}  F1 {s['f1']:.3f}  ({s['support']} windows)")
    print(f"  decision-area RMSE {result['decision_rmse_m']:.4f} m; first 10 classes "
          f"{result['top10_rmse_m']:.4f} m")
    print("  per-class RMSE (m): " + " ".join(f"{v:.3f}" for v in result["per_class_rmse_m"]))
    print(f"  {result['fps']:.0f} frames/s batch-1 with preprocessing ({net.backend}, 1 thread)")
    return result


def predict(net: FrameDistances, frames: DepthFrames, kind: str = "nsidora") -> np.ndarray:
    """The three window distances of every frame, one at a time as in flight (N, 3)."""
    preds = np.empty((len(frames), 3), np.float32)
    for i in range(len(frames)):
        previous = frames.image(frames.previous(i)) \
            if kind == "two-stream" or net.motion else None
        preds[i] = net(frames.image(i), previous, frames.motion(i) if net.motion else None)
    return preds


def batch1_fps(net: FrameDistances, seconds: float = 2.0) -> float:
    """Frames per second, one frame at a time, preprocessing and decoding included (for the
    two-stream model the optical flow too)."""
    from ..bench import rate
    rng = np.random.default_rng(0)
    frames = [rng.integers(0, 255, (160, 256, 3), dtype=np.uint8) for _ in range(2)]
    return rate(lambda n: net(frames[n % 2], frames[(n + 1) % 2]), seconds, warmup=5)
