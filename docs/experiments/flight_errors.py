"""The depth errors a flight would feel, per model and test set, through the flight's runtime
(batch-1, `auto`): danger windows (true < d_L) read 0.7 m or more and 1 m or more; near
windows (true < 0.8 m) read 1.2 m or more; phantoms (true ≥ 1.2 m read < d_L); the signed
error's median and 90th percentile under 0.8 m; and, by true distance band under d_L, the
share read at or past d_L. A developer's aid, not part of the application
(docs/results-depth.md, round 13).

    python docs/experiments/flight_errors.py MODEL[,MODEL …] DATA [DATA ...]
"""
import argparse

import numpy as np

from groundstation.perception import checkpoint
from groundstation.perception.nsidora import FrameDistances, discretization_of
from groundstation.training.depth_data import DepthFrames
from groundstation.training.eval_depth import predict

BANDS = (0.0, 0.15, 0.25, 0.35, 0.5)


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("models", help="checkpoints, comma-separated")
    p.add_argument("data", nargs="+")
    a = p.parse_args()
    for path in a.models.split(","):
        model, ck = checkpoint.load(path, expect="nsidora")
        d_low = discretization_of(ck["config"]).d_low
        net = FrameDistances(model, ck["config"], "auto", 1, "penalty")
        for d in a.data:
            frames = DepthFrames([d], "all")
            pred = predict(net, frames)
            true = frames.labels
            known = np.isfinite(true)
            pred, true = pred[known], true[known]
            danger, near, clear = true < d_low, true < 0.8, true >= 1.2
            err = (pred - true)[near]
            print(f"{path} on {d} ({net.backend}): {danger.sum()} danger windows, read ≥ 0.7 m "
                  f"{(pred[danger] >= 0.7).mean():.3f}, ≥ 1 m {(pred[danger] >= 1.0).mean():.3f}; "
                  f"near read ≥ 1.2 m: {(pred[near] >= 1.2).sum()}; phantoms "
                  f"{(pred[clear] < d_low).sum()} of {clear.sum()}; error under 0.8 m median "
                  f"{np.median(err):+.3f}, p90 {np.quantile(err, 0.9):+.3f}")
            for lo, hi in zip(BANDS, BANDS[1:]):
                band = (true >= lo) & (true < hi)
                print(f"    true {lo:.2f}–{hi:.2f} m: {band.sum():4d} windows, read ≥ d_L "
                      f"{(pred[band] >= d_low).mean():.2f}, ≥ 0.7 m {(pred[band] >= 0.7).mean():.2f}")


if __name__ == "__main__":
    main()
