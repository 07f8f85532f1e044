"""Does a two-frame model (``train depth --motion`` or ``--correlate``) use the second frame?

Scores it on each set twice, batch-1 as it flies: as the set is, and with every frame given
as its own previous and the drone's motion zeroed (hovering; its height kept), split by the
drone's speed over the ground. A model that reads the motion loses where the drone moves.

    python3 docs/experiments/motion_use.py runs/r58/corr.pt data/t-ring-s99 data/t-unseen99-s
"""
from __future__ import annotations

import sys

import numpy as np

from groundstation.perception import checkpoint
from groundstation.perception.nsidora import FrameDistances, discretization_of
from groundstation.training.depth_data import DepthFrames
from groundstation.training.depth_metrics import evaluate_predictions

SPEEDS = ((0.0, 0.01), (0.01, 0.3), (0.3, 9.9))  # m/s over the ground


def main(model_path: str, sets: list[str]) -> None:
    model, ck = checkpoint.load(model_path, expect="nsidora")
    net = FrameDistances(model, ck["config"])
    if not net.motion:
        sys.exit(f"{model_path}: a single-frame model; nothing to take away")
    disc = discretization_of(ck["config"])
    for data in sets:
        frames = DepthFrames([data], "all")
        motion = np.stack([frames.motion(i) for i in range(len(frames))])
        hover = motion * np.array([0, 0, 0, 1], np.float32)
        seen = np.empty((len(frames), 3), np.float32)
        blind = np.empty_like(seen)
        last = (None, None)  # (index, image): a flight's frames are in order
        for i in range(len(frames)):
            image = frames.image(i)
            j = frames.previous(i)
            before = last[1] if last[0] == j else frames.image(j)
            seen[i] = net(image, before, motion[i])
            blind[i] = net(image, image, hover[i])
            last = (i, image)
        speed = np.hypot(motion[:, 0], motion[:, 1])
        print(f"{data} ({len(frames)} frames; danger F1, decision RMSE m; with / without "
              f"the second frame):")
        for lo, hi in SPEEDS:
            keep = (speed >= lo) & (speed < hi)
            if keep.sum() < 20:
                continue
            a = evaluate_predictions(seen[keep], frames.labels[keep], disc)
            b = evaluate_predictions(blind[keep], frames.labels[keep], disc)
            print(f"  {lo:.2f}–{hi:.2f} m/s ({keep.sum()} frames): "
                  f"{a['danger_f1']:.3f} / {b['danger_f1']:.3f}, "
                  f"{a['decision_rmse_m']:.3f} / {b['decision_rmse_m']:.3f}")


if __name__ == "__main__":
    if len(sys.argv) < 3:
        sys.exit(__doc__)
    main(sys.argv[1], sys.argv[2:])
