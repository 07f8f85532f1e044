"""Person detectors scored on a people set (``groundstation eval people``): average precision
at IoU 0.5 (VOC's all-point interpolation), precision and recall at the detector's operating
threshold, recall by box height (far < 30 px ≤ mid < 80 px ≤ near), false alarms per frame,
and batch-1 frames/s with preprocessing; the same again (``merged``) on the boxes the
follower's tracker gets, with duplicates merged (``perception.people.merge_duplicates``).
"""
from __future__ import annotations

import time

import numpy as np

from ..perception.people import Detection, iou, merge_duplicates

LOW = 0.05  # score floor for the precision-recall curve of the learned detector
SIZES = (("far", 0, 30), ("mid", 30, 80), ("near", 80, 1e9))


def match(found: list, truth: np.ndarray, min_iou: float = 0.5) -> tuple[list[bool], np.ndarray]:
    """Greedy matching, best score first: (for each detection whether it is a true positive,
    for each true box whether it was found)."""
    hit = np.zeros(len(truth), bool)
    tp = []
    for box, _ in sorted(found, key=lambda d: -d[1]):
        ious = [iou(box, t) if not hit[k] else 0.0 for k, t in enumerate(truth)]
        k = int(np.argmax(ious)) if ious else -1
        if k >= 0 and ious[k] >= min_iou:
            hit[k] = True
            tp.append(True)
        else:
            tp.append(False)
    return tp, hit


def average_precision(scores: list[float], tp: list[bool], n_true: int) -> float:
    if n_true == 0 or not scores:
        return 0.0
    order = np.argsort(-np.asarray(scores))
    t = np.asarray(tp, float)[order]
    recall = np.cumsum(t) / n_true
    precision = np.cumsum(t) / np.arange(1, len(t) + 1)
    precision = np.maximum.accumulate(precision[::-1])[::-1]  # the envelope
    return float(np.sum(np.diff(np.concatenate([[0.0], recall])) * precision))


def summarize(per_frame: list[tuple[list, np.ndarray]], threshold: float) -> dict:
    """per_frame: (detections [(box, score)], true boxes K×4) → the metrics."""
    scores, tps, n_true = [], [], 0
    found_at, fa_at, n_at = 0, 0, 0
    by_size = {name: [0, 0] for name, _, _ in SIZES}
    for dets, truth in per_frame:
        tp, _ = match(dets, truth)
        scores += [s for _, s in sorted(dets, key=lambda d: -d[1])]
        tps += tp
        n_true += len(truth)
        kept = [d for d in dets if d[1] >= threshold]
        tp_k, hit = match(kept, truth)
        found_at += int(hit.sum())
        fa_at += len(tp_k) - sum(tp_k)
        n_at += len(kept)
        for (x0, y0, x1, y1), h in zip(truth, hit):
            for name, lo, hi in SIZES:
                if lo <= y1 - y0 < hi:
                    by_size[name][0] += int(h)
                    by_size[name][1] += 1
    return {"ap50": average_precision(scores, tps, n_true),
            "precision": found_at / n_at if n_at else 0.0,
            "recall": found_at / n_true if n_true else 0.0,
            "false_alarms_per_frame": fa_at / max(len(per_frame), 1), "people": n_true,
            "frames": len(per_frame),
            **{f"recall_{name}": (f / n if n else None) for name, (f, n) in by_size.items()}}


def score_model(model, frames, batch: int = 64, threshold: float = 0.35) -> dict:
    """A PeopleNet in torch (training's validation), batched."""
    import torch

    from ..perception.people_net import decode
    from ..training import to_batch
    per_frame = []
    with torch.inference_mode():
        for i in range(0, len(frames), batch):
            out = model(to_batch(list(frames.images[i:i + batch]))).numpy()
            per_frame += [(decode(o, LOW, top=20), frames.boxes[i + k]) for k, o in enumerate(out)]
    return summarize(per_frame, threshold)


def score_detector(detector, frames) -> dict:
    """Any PersonDetector, batch-1 as in flight, with its frames/s. A learned detector is
    scored over its whole curve (its threshold lowered for AP); HOG over what it returns."""
    from ..perception.people import LearnedDetector
    learned = isinstance(detector, LearnedDetector)
    threshold = getattr(detector, "threshold", 0.0)
    if learned:
        detector.threshold = LOW
    per_frame, t0 = [], time.perf_counter()
    try:
        for img, truth in zip(frames.images, frames.boxes):
            per_frame.append(([(d.box, d.score) for d in detector(img)], truth))
    finally:
        if learned:
            detector.threshold = threshold
    fps = len(per_frame) / max(time.perf_counter() - t0, 1e-9)
    merged = [([(d.box, d.score) for d in merge_duplicates([Detection(*f) for f in found])],
               truth) for found, truth in per_frame]
    threshold = threshold if learned else -np.inf
    return {**summarize(per_frame, threshold), "fps": fps,
            "merged": summarize(merged, threshold)}
