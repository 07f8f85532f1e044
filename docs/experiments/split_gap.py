"""How a depth model scores on the frames it was trained on, on held-out flights in the same
buildings, and on test sets, through the flight's runtime (batch-1, `auto`). The paper's test
set is a random 5 % of the frames of its 288 flights, whose neighbours were trained on; our
bar is a building and seed never trained on. This measures the distance between the two
(docs/results-depth.md, round 14). A developer's aid, not part of the application.

    python docs/experiments/split_gap.py MODEL --train DATA [DATA ...] [--test DATA ...] [--n 3000]
"""
import argparse
import json

import numpy as np

from groundstation.perception import checkpoint
from groundstation.perception.nsidora import FrameDistances, discretization_of
from groundstation.training.depth_data import DepthFrames
from groundstation.training.depth_metrics import evaluate_predictions
from groundstation.training.eval_depth import predict


class Subset:
    """Every k-th frame of a DepthFrames (what ``predict`` reads of it)."""

    def __init__(self, frames: DepthFrames, n: int):
        self.frames = frames
        self.pick = [int(i) for i in np.arange(0, len(frames), max(1, len(frames) // n))[:n]]
        self.n, self.labels = len(self.pick), frames.labels[self.pick]

    def __len__(self) -> int:
        return self.n

    def image(self, i: int) -> np.ndarray:
        return self.frames.image(self.pick[i])

    def previous(self, i: int) -> int:
        """The previous frame, picked too (past the subset's own indices)."""
        self.pick.append(self.frames.previous(self.pick[i]))
        return len(self.pick) - 1

    def motion(self, i: int) -> np.ndarray:
        return self.frames.motion(self.pick[i])


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("model")
    p.add_argument("--train", nargs="+", required=True, help="the sets the model was trained on")
    p.add_argument("--test", nargs="*", default=[])
    p.add_argument("--n", type=int, default=3000, help="frames scored of each split")
    a = p.parse_args()
    model, ck = checkpoint.load(a.model, expect="nsidora")
    disc = discretization_of(ck["config"])
    net = FrameDistances(model, ck["config"], "auto", 1, "penalty")
    parts = [("trained-on frames", DepthFrames(a.train, "train")),
             ("held-out flights, same buildings", DepthFrames(a.train, "val"))]
    parts += [(t, DepthFrames([t], "all")) for t in a.test]
    for name, frames in parts:
        sub = Subset(frames, a.n)
        m = evaluate_predictions(predict(net, sub), sub.labels, disc)
        print(json.dumps({"model": a.model, "split": name, "frames": len(sub),
                          "danger_f1": round(m["danger"]["f1"], 3),
                          "danger_recall": round(m["danger"]["recall"], 3),
                          "safe_f1": round(m["safe"]["f1"], 3),
                          "decision_rmse_m": round(m["decision_rmse_m"], 3)}))


if __name__ == "__main__":
    main()
