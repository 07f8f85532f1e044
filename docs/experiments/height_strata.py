"""How a depth model's errors vary with the drone's height: a model that never sees its
height and took the scale of a wall from the slope of its floor line would read too far
when flying low and too near when flying high. Per height band: the median and mean of
log(read / true) over decision-area windows, and the danger recall and precision
(docs/results-depth.md, round 16). A developer's aid, not part of the application.

    python docs/experiments/height_strata.py MODEL DATA [DATA ...]
"""
import sys

import numpy as np

from groundstation.perception import checkpoint
from groundstation.perception.nsidora import FrameDistances
from groundstation.training.depth_data import DepthFrames
from groundstation.training.eval_depth import predict

BANDS = ((0.5, 0.8), (0.8, 1.1), (1.1, 1.4), (1.4, 1.8))


def main() -> None:
    if len(sys.argv) < 3:
        sys.exit(__doc__.strip().splitlines()[-1].strip())
    model, ck = checkpoint.load(sys.argv[1], expect="nsidora")
    net = FrameDistances(model.eval(), ck["config"])
    for data in sys.argv[2:]:
        frames = DepthFrames(data)
        read, true = predict(net, frames), frames.labels
        z = np.array([r.z for r in frames.rows])
        print(f"{data}: {len(frames)} frames")
        for lo, hi in BANDS:
            t, r = true[(z >= lo) & (z < hi)], read[(z >= lo) & (z < hi)]
            known = np.isfinite(t)
            decision = known & (t >= 0.5) & (t < 2.0)
            err = np.log(r[decision] / t[decision])
            danger = known & (t < 0.5)
            print(f"  height {lo}-{hi} m: {len(t):5d} frames, log(read/true) median "
                  f"{np.median(err):+.3f} mean {err.mean():+.3f}; danger recall "
                  f"{(r[danger] < 0.5).mean():.2f}, precision "
                  f"{(t[known & (r < 0.5)] < 0.5).mean():.2f} ({danger.sum()} windows)")


if __name__ == "__main__":
    main()
