"""Where NSIDORA's danger-area misses are, by how much texture the picture shows there: each
window of each frame is put in a stratum by the image's own detail inside the window's pixel
columns (the mean absolute Laplacian of the grey picture, σ = 1 px blur, over the mean
brightness: contrast that lighting does not scale), and, with per-column labels, by how many
of its four columns hold the near thing and which. Danger P / R / F1 per stratum. Torch, batch 64, f32.
A developer's aid, not part of the application (docs/results-depth.md, round 12).

    python docs/experiments/texture_strata.py MODEL DATA [DATA ...] [--bins 4]
"""
import argparse

import cv2
import numpy as np
import torch

from groundstation.perception import checkpoint
from groundstation.perception.nsidora import discretization_of
from groundstation.perception.windows import COLUMNS, WINDOWS
from groundstation.training import to_batch
from groundstation.training.depth_data import DepthFrames
from groundstation.training.depth_metrics import detection


def detail(image: np.ndarray) -> np.ndarray:
    """Per window (3,): mean |Laplacian| over mean brightness inside its pixel columns."""
    grey = cv2.GaussianBlur(cv2.cvtColor(image, cv2.COLOR_BGR2GRAY).astype(np.float32),
                            (0, 0), 1.0)
    lap = np.abs(cv2.Laplacian(grey, cv2.CV_32F))
    step = image.shape[1] // COLUMNS
    return np.array([lap[:, c0 * step:c1 * step].mean() / max(grey[:, c0 * step:c1 * step].mean(),
                                                               1.0)
                     for c0, c1 in WINDOWS])


def f1(pred: np.ndarray, true: np.ndarray) -> tuple[float, float, float, int]:
    d = detection(pred, true)
    return d["precision"], d["recall"], d["f1"], d["support"]


@torch.inference_mode()
def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("model")
    p.add_argument("data", nargs="+")
    p.add_argument("--bins", type=int, default=4)
    a = p.parse_args()
    model, ck = checkpoint.load(a.model, expect="nsidora")
    model.eval()
    disc = discretization_of(ck["config"])
    for d in a.data:
        frames = DepthFrames([d], "all")
        preds, texture = [], []
        for s in range(0, len(frames), 64):
            images = [frames.image(i) for i in range(s, min(s + 64, len(frames)))]
            preds.append(disc.decode(torch.sigmoid(model(to_batch(images))).numpy(), "penalty"))
            texture += [detail(im) for im in images]
        pred, true = np.concatenate(preds).ravel(), frames.labels.ravel()
        texture = np.array(texture).ravel()
        known = np.isfinite(true)
        pred, true, texture = pred[known], true[known], texture[known]
        near_p, near_t = pred < disc.d_low, true < disc.d_low
        print(f"{d}: {known.sum()} windows, {near_t.sum()} in the danger area; "
              f"all: P / R / F1 {'%.3f / %.3f / %.3f' % f1(near_p, near_t)[:3]}")
        # strata by detail, cut at the quantiles of the danger windows' detail
        cuts = np.quantile(texture[near_t], np.linspace(0, 1, a.bins + 1)[1:-1])
        stratum = np.searchsorted(cuts, texture)
        print("  detail stratum (quantiles of the danger windows)   detail    P      R      F1    "
              "danger windows   misses read ≥ 0.7 m")
        for b in range(a.bins):
            m = stratum == b
            lo = texture[m].min() if m.any() else float("nan")
            hi = texture[m].max() if m.any() else float("nan")
            pp, rr, ff, n = f1(near_p[m], near_t[m])
            far_miss = (near_t[m] & (pred[m] >= 0.7)).sum()
            print(f"    {b + 1} of {a.bins}                                  {lo:6.3f}–{hi:6.3f}  "
                  f"{pp:.3f}  {rr:.3f}  {ff:.3f}  {n:6d}          {far_miss}")
        cols = frames.columns
        if np.isfinite(cols).any():
            near_cols = np.stack([(cols[:, c0:c1] < disc.d_low).sum(1) for c0, c1 in WINDOWS],
                                 axis=1).ravel()[known]
            print("  columns of the window in the danger area        P      R      F1    "
                  "danger windows")
            for k in range(1, 5):
                m = (near_cols == k) | ~near_t  # windows with k near columns, and all clear ones
                pp, rr, ff, n = f1(near_p[m], near_t[m])
                print(f"    {k} of 4                                      {pp:.3f}  {rr:.3f}  "
                      f"{ff:.3f}  {n:6d}")
            _patterns(cols, frames.labels, np.concatenate(preds), disc.d_low)


def _patterns(cols: np.ndarray, labels: np.ndarray, pred: np.ndarray, d_low: float) -> None:
    """Recall of the partial danger windows by window and which of its columns are near
    (1 = near; patterns seen at least 15 times)."""
    print("  partial windows by column pattern     n    recall  true median  read median  read p90")
    for w, (c0, c1) in enumerate(WINDOWS):
        near = cols[:, c0:c1] < d_low
        k = near.sum(1)
        for pattern in sorted(set(map(tuple, near[(k > 0) & (k < c1 - c0)].astype(int)))):
            m = (near.astype(int) == np.array(pattern)).all(1)
            if m.sum() < 15:
                continue
            print(f"    {'LCR'[w]} columns {c0}-{c1 - 1} near {''.join(map(str, pattern))}  "
                  f"{m.sum():5d}   {(pred[m, w] < d_low).mean():.2f}      "
                  f"{np.median(labels[m, w]):.2f}        {np.median(pred[m, w]):.2f}      "
                  f"{np.quantile(pred[m, w], 0.9):.2f}")


if __name__ == "__main__":
    main()
