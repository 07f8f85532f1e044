"""A contact sheet of danger windows a depth model misses beside ones it finds, to look at.

Rows of frames from a test set, each with one window outlined and its true and read
distance: the top rows are windows truly inside d_L read 0.6 m or more (misses), the bottom
rows windows at 0.5–0.7 m read correctly past d_L, so the two can be compared by eye
(docs/results-depth.md, round 16). A developer's aid, not part of the application.

    python docs/experiments/miss_sheet.py MODEL DATA --out sheet.jpg [--n 12] [--seed 0]
"""
import argparse

import cv2
import numpy as np

from groundstation.perception import checkpoint
from groundstation.perception.nsidora import FrameDistances
from groundstation.perception.windows import COLUMNS, WINDOWS
from groundstation.training.depth_data import DepthFrames
from groundstation.training.eval_depth import predict


def tile(img: np.ndarray, window: int, true_m: float, read_m: float) -> np.ndarray:
    img = img.copy()
    w = img.shape[1] / COLUMNS
    c0, c1 = WINDOWS[window]
    cv2.rectangle(img, (int(c0 * w), 1), (int(c1 * w) - 2, img.shape[0] - 2), (0, 255, 255), 1)
    cv2.putText(img, f"true {true_m:.2f} read {read_m:.2f}", (4, 14), cv2.FONT_HERSHEY_SIMPLEX,
                0.42, (0, 255, 255), 1, cv2.LINE_AA)
    return img


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("model")
    p.add_argument("data")
    p.add_argument("--out", required=True)
    p.add_argument("--n", type=int, default=12, help="frames of each kind (rows of 4)")
    p.add_argument("--seed", type=int, default=0)
    a = p.parse_args()
    model, ck = checkpoint.load(a.model, expect="nsidora")
    frames = DepthFrames(a.data)
    read = predict(FrameDistances(model.eval(), ck["config"]), frames)
    true = frames.labels
    rng = np.random.default_rng(a.seed)
    kinds = [(true < 0.45) & (read >= 0.6), (true >= 0.5) & (true < 0.7) & (read >= 0.5)]
    rows = []
    for mask in kinds:
        picks = np.argwhere(mask)
        picks = picks[rng.permutation(len(picks))[:a.n]]
        tiles = [tile(frames.image(i), w, true[i, w], read[i, w]) for i, w in picks]
        tiles += [np.zeros_like(frames.image(0))] * (-len(tiles) % 4)
        rows += [np.hstack(tiles[k:k + 4]) for k in range(0, len(tiles), 4)]
        print(f"{int(mask.sum())} windows of this kind, {len(picks)} shown")
    cv2.imwrite(a.out, np.vstack(rows), [cv2.IMWRITE_JPEG_QUALITY, 85])
    print(a.out)


if __name__ == "__main__":
    main()
