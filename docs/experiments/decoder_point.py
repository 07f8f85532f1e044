"""Two test-time changes to the shipped NSIDORA, scored with the paper's metrics on depth
sets (`groundstation dataset depth`): moving the decoder's operating point (a bias on the
logits of the thresholds at d_L and d_H, where the danger and safe areas begin) and
averaging the logits of a frame and of its mirror image (left and right windows swapped
back). A developer's aid, not part of the application (docs/results-depth.md, round 10).

    python docs/experiments/decoder_point.py DATA [DATA ...] [--model models/nsidora.pt]
"""
import argparse

import numpy as np

from groundstation.perception import checkpoint
from groundstation.perception.nsidora import FrameDistances, discretization_of
from groundstation.training.depth_data import DepthFrames
from groundstation.training.depth_metrics import evaluate_predictions


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("data", nargs="+")
    p.add_argument("--model", default="models/nsidora.pt")
    a = p.parse_args()
    model, ck = checkpoint.load(a.model)
    disc = discretization_of(ck["config"])
    net = FrameDistances(model, ck["config"], "onnx", 1)
    edges = disc.edges_m[1:]  # logit k is P(y ≥ D_{k+1})
    low, high = (int(np.argmin(np.abs(edges - d))) for d in (disc.d_low, disc.d_high))

    def decode(z):
        return disc.decode(1.0 / (1.0 + np.exp(-z)), "penalty")

    variants = {"shipped": lambda z, f: z, "mirror averaged": lambda z, f: (z + f) / 2}
    for b in (-1.0, -0.5, 0.5):
        variants[f"danger bias {b:+.1f}"] = lambda z, f, b=b: z + np.eye(z.shape[1])[low] * b
        variants[f"safe bias {b:+.1f}"] = lambda z, f, b=b: z + np.eye(z.shape[1])[high] * b
    for d in a.data:
        frames = DepthFrames([d], "all")
        logits = np.stack([net.raw(frames.image(i)) for i in range(len(frames))])
        mirror = np.stack([net.raw(np.ascontiguousarray(frames.image(i)[:, ::-1]))[::-1]
                           for i in range(len(frames))])
        print(f"{d} ({len(frames)} frames): danger P / R / F1, safe F1, decision RMSE, first-10")
        for name, f in variants.items():
            pred = np.stack([decode(f(z, m)) for z, m in zip(logits, mirror)])
            r = evaluate_predictions(pred, frames.labels, disc)
            dg = r["danger"]
            print(f"  {name:18s} {dg['precision']:.3f} / {dg['recall']:.3f} / {dg['f1']:.3f}  "
                  f"{r['safe_f1']:.3f}  {r['decision_rmse_m']:.3f}  {r['top10_rmse_m']:.3f}",
                  flush=True)


if __name__ == "__main__":
    main()
