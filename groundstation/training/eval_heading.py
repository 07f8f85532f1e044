"""``groundstation eval heading``: the thesis's metrics (MSE, AngleDiff, Acc) for a checkpoint,
scored as the follower uses it: each crop batch-1 through the flight's runtime, the box's
bearing taken off, compared with the heading relative to the camera's axis."""
from __future__ import annotations

import math
import sys
import tempfile
from pathlib import Path

import numpy as np

from ..errors import UsageError
from ..perception.heading import ACC_RAD, HeadingEstimator, angle_diff, metrics
from .heading_data import HeadingCrops, generate
from .train_heading import exact_crop

COMPASS = ("E", "NE", "N", "NW", "W", "SW", "S", "SE")
DEFAULT_MAPS = ("maps/ring.yaml",)  # no shipped training command uses the ring


def run(args) -> dict:
    est = HeadingEstimator(args.model, getattr(args, "backend", "auto"))
    data = args.data
    if data is None:
        tmp = Path(tempfile.mkdtemp(prefix="gs-eval-heading-"))
        generate(tmp, list(args.maps or DEFAULT_MAPS), args.frames, args.seed)
        data = [tmp]
    crops = HeadingCrops(data)
    labeled = np.flatnonzero(np.isfinite(crops.heading))
    if len(labeled) == 0:
        raise UsageError(f"{data[0]}: no labeled crops to score (heading_rad is empty)")
    if len(labeled) < len(crops):
        from .train_heading import _subset
        crops = _subset(crops, labeled)
    xy = np.array([est.shown(exact_crop(im, est.size)) for im in crops.images])
    shown = np.arctan2(xy[:, 1], xy[:, 0])
    pred = np.angle(np.exp(1j * (shown - crops.bearing)))  # in the camera's frame
    result = metrics(np.stack([np.cos(pred) * np.hypot(*xy.T), np.sin(pred) * np.hypot(*xy.T)], 1),
                     crops.heading)
    diff = angle_diff(pred, crops.heading)
    sector = np.round(crops.heading / (math.pi / 4)).astype(int) % 8
    result["per_direction"] = {
        COMPASS[k]: {"n": int((sector == k).sum()),
                     "angle_diff_rad": float(diff[sector == k].mean()) if (sector == k).any() else None,
                     "acc": float((diff[sector == k] <= ACC_RAD).mean()) if (sector == k).any() else None}
        for k in range(8)}
    from ..bench import rate
    sample = crops.images[0]
    result["fps"] = rate(lambda n: est.shown(exact_crop(sample, est.size)), 1.5)
    result.update(model=str(args.model), backend=est.backend, crops=len(crops),
                  extractor=est.config.get("extractor"), estimator=est.config.get("estimator"),
                  size=est.size)
    print(f"{args.model} ({result['extractor']} extractor, {result['estimator']} estimator, "
          f"{est.size}×{est.size}) on {len(crops)} crops:", file=sys.stderr)
    print(f"  MSE {result['mse']:.4f}  AngleDiff {result['angle_diff_rad']:.3f} rad "
          f"({math.degrees(result['angle_diff_rad']):.1f}°)  Acc {100 * result['acc']:.1f} % "
          f"(AngleDiff ≤ π/8)")
    print("  by direction: " + "  ".join(
        f"{k} {100 * v['acc']:.0f} % ({v['n']})" for k, v in result["per_direction"].items()
        if v["n"]))
    print(f"  {result['fps']:.0f} crops/s batch-1 with preprocessing ({est.backend}, 1 thread)")
    return result
