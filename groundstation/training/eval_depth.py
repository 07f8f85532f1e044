"""``groundstation eval depth``: the paper's metrics for a checkpoint on a data set."""
from __future__ import annotations

import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import torch
from torch.utils.data import DataLoader

from ..perception import checkpoint
from ..perception.nsidora import discretization_of
from .depth_data import DepthFrames, generate
from .depth_metrics import evaluate_predictions, plot_per_class
from .train_depth import TorchFrames, predict


@torch.inference_mode()
def run(args) -> dict:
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
    decoder = args.decoder or ("coral" if config.get("head") == "coral" else "penalty")
    model = model.to(memory_format=torch.channels_last)
    preds, trues = [], []
    for batch in DataLoader(TorchFrames(frames, kind == "two-stream", False, 0), batch_size=64):
        inputs = [b.contiguous(memory_format=torch.channels_last) for b in batch[:-1]]
        d, _ = predict(model, inputs, disc, kind, decoder)
        preds.append(d.numpy())
        trues.append(batch[-1].numpy())
    result = evaluate_predictions(np.concatenate(preds), np.concatenate(trues), disc)
    result["fps"] = batch1_fps(model, kind)
    result.update(model=str(args.model), arch=ck["arch"], decoder=decoder if kind != "two-stream"
                  else "regression", discretization=disc.strategy, frames=len(frames))
    if args.plot:
        plot_per_class(result["per_class_rmse_m"], args.plot,
                       f"{Path(args.model).name}: per-class RMSE ({disc.strategy}, {decoder})")
    d, s = result["danger"], result["safe"]
    print(f"{args.model} on {len(frames)} frames ({len(frames) * 3} windows):", file=sys.stderr)
    print(f"  danger area: accuracy {d['accuracy']:.3f}  precision {d['precision']:.3f}  "
          f"recall {d['recall']:.3f}  F1 {d['f1']:.3f}  ({d['support']} windows)")
    print(f"  safe area:   accuracy {s['accuracy']:.3f}  precision {s['precision']:.3f}  "
          f"recall {s['recall']:.3f}  F1 {s['f1']:.3f}  ({s['support']} windows)")
    print(f"  decision-area RMSE {result['decision_rmse_m']:.4f} m; first 10 classes "
          f"{result['top10_rmse_m']:.4f} m")
    print("  per-class RMSE (m): " + " ".join(f"{v:.3f}" for v in result["per_class_rmse_m"]))
    print(f"  {result['fps']:.0f} frames/s batch-1 with preprocessing")
    return result


def batch1_fps(model, kind: str, seconds: float = 2.0) -> float:
    """Frames per second, one frame at a time, preprocessing included (for the two-stream:
    the optical flow too)."""
    from ..perception.nsidora import flow_input, to_tensor
    rng = np.random.default_rng(0)
    frames = [rng.integers(0, 255, (160, 256, 3), dtype=np.uint8) for _ in range(2)]
    n, t0 = 0, time.perf_counter()
    while time.perf_counter() - t0 < seconds or n < 10:
        x = to_tensor(frames[n % 2]).contiguous(memory_format=torch.channels_last)
        if kind == "two-stream":
            f = torch.from_numpy(flow_input(frames[(n + 1) % 2], frames[n % 2])).permute(2, 0, 1)
            model(x, f.unsqueeze(0).contiguous(memory_format=torch.channels_last))
        else:
            model(x)
        n += 1
    return n / (time.perf_counter() - t0)
