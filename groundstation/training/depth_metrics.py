"""The NSIDORA paper's metrics over window distances (predicted vs true, metres).

- danger area (true distance < d_L) and safe area (≥ d_H) as binary detection problems on the
  decoded distance: accuracy, precision, recall, F1;
- decision-area RMSE: frames whose true distance lies in [d_L, d_H);
- top-10 RMSE: over the first 10 decision classes (the nearest ones);
- per-class RMSE, one per class of the discretization.
"""
from __future__ import annotations

import numpy as np

from ..perception.discretization import Discretization


def detection(pred: np.ndarray, true: np.ndarray) -> dict:
    """Accuracy, precision, recall, F1 and support of boolean predictions against truth."""
    tp = float(np.sum(pred & true))
    fp = float(np.sum(pred & ~true))
    fn = float(np.sum(~pred & true))
    acc = float(np.mean(pred == true)) if pred.size else float("nan")
    precision = tp / (tp + fp) if tp + fp else 0.0
    recall = tp / (tp + fn) if tp + fn else 0.0
    f1 = 2 * precision * recall / (precision + recall) if precision + recall else 0.0
    return {"accuracy": acc, "precision": precision, "recall": recall, "f1": f1,
            "support": int(true.sum())}


def _rmse(a: np.ndarray, b: np.ndarray) -> float:
    return float(np.sqrt(np.mean((a - b) ** 2))) if a.size else float("nan")


def evaluate_predictions(pred: np.ndarray, true: np.ndarray, disc: Discretization) -> dict:
    """Windows whose true distance is unknown (NaN) are left out."""
    pred, true = np.asarray(pred, dtype=float).ravel(), np.asarray(true, dtype=float).ravel()
    known = np.isfinite(true)
    pred = np.clip(pred[known], disc.D0, disc.DK)
    true = np.clip(true[known], disc.D0, disc.DK)
    danger = detection(pred < disc.d_low, true < disc.d_low)
    safe = detection(pred >= disc.d_high, true >= disc.d_high)
    decision = (true >= disc.d_low) & (true < disc.d_high)
    cls = Discretization("nsid", disc.K, disc.d_low, disc.d_high, disc.D0, disc.DK).classify(true)
    top10 = decision & (cls <= 10)
    per_class = [_rmse(pred[cls == c], true[cls == c]) for c in range(disc.K)]
    return {"danger_f1": danger["f1"], "danger": danger, "safe_f1": safe["f1"], "safe": safe,
            "decision_rmse_m": _rmse(pred[decision], true[decision]),
            "top10_rmse_m": _rmse(pred[top10], true[top10]),
            "per_class_rmse_m": per_class, "windows": int(true.size)}


def plot_per_class(per_class: list[float], path: str, title: str) -> None:
    """A bar chart of per-class RMSE, like the paper's Figure 7 (drawn with OpenCV)."""
    import cv2

    w, h, pad = 720, 360, 50
    img = np.full((h, w, 3), 255, np.uint8)
    vals = [v if np.isfinite(v) else 0.0 for v in per_class]
    top = max(max(vals), 1e-6)
    bw = (w - 2 * pad) / len(vals)
    for i, v in enumerate(vals):
        x0 = int(pad + i * bw + 2)
        y0 = int(h - pad - (h - 2 * pad) * v / top)
        cv2.rectangle(img, (x0, y0), (int(x0 + bw - 4), h - pad), (180, 110, 40), -1)
        cv2.putText(img, str(i), (x0, h - pad + 15), cv2.FONT_HERSHEY_SIMPLEX, 0.4, (0, 0, 0), 1)
        cv2.putText(img, f"{v:.2f}", (x0, y0 - 4), cv2.FONT_HERSHEY_SIMPLEX, 0.33, (0, 0, 0), 1)
    cv2.line(img, (pad, h - pad), (w - pad, h - pad), (0, 0, 0), 1)
    cv2.putText(img, title, (pad, 25), cv2.FONT_HERSHEY_SIMPLEX, 0.5, (0, 0, 0), 1)
    cv2.putText(img, "class (NSID, 0 = danger ... 14 = safe)    RMSE, m", (pad, h - 12),
                cv2.FONT_HERSHEY_SIMPLEX, 0.4, (0, 0, 0), 1)
    cv2.imwrite(path, img)
