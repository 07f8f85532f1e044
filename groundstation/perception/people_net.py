"""A small learned person detector: CenterNet (Zhou et al., "Objects as Points", 2019) with one
class, on the 256×160 FPV frame, at stride 8.

Why our own: the follow pipeline's frame → setpoint budget is 10 ms, and OpenCV's HOG takes
~125 ms a frame here with the passes that find near and far people, misses people beyond ~4 m
and fires on door frames. This network runs in ~1–2 ms batch-1 (``bench perception``) and is
trained by ``groundstation train people`` on frames the simulator renders with exact boxes
(``groundstation dataset people``) — or on a user's own labelled frames in the same format.

    frame 3×160×256 ─ stem (s2) ─ block (s2) ─ block (s2) ─ block (s2) ─┐
                                               │ 64×20×32              │ 96×10×16, upsampled
                                               └──────── concat ───────┘
                                          head → 5×20×32: centre heat (logit), centre offset
                                                 (x, y, in cells), log box size (w, h, in cells)

Decoding: the heat's local maxima (3×3) above a threshold are people; each carries its offset
and size. No anchors and no NMS beyond the 3×3 peak.
"""
from __future__ import annotations

import math

import cv2
import numpy as np
import torch
from torch import nn

from . import checkpoint

STRIDE = 8
WIDTH, HEIGHT = 256, 160


def conv_bn(cin: int, cout: int, stride: int = 1, k: int = 3) -> nn.Sequential:
    return nn.Sequential(nn.Conv2d(cin, cout, k, stride, k // 2, bias=False),
                         nn.BatchNorm2d(cout), nn.ReLU(inplace=True))


class BasicBlock(nn.Module):
    """ResNet's basic block (two 3×3 convolutions and a shortcut), downsampling by ``stride``."""

    def __init__(self, cin: int, cout: int, stride: int):
        super().__init__()
        self.conv1 = conv_bn(cin, cout, stride)
        self.conv2 = nn.Sequential(nn.Conv2d(cout, cout, 3, 1, 1, bias=False), nn.BatchNorm2d(cout))
        self.short = nn.Sequential(nn.Conv2d(cin, cout, 1, stride, bias=False), nn.BatchNorm2d(cout))

    def forward(self, x):
        return torch.relu(self.conv2(self.conv1(x)) + self.short(x))


class PeopleNet(nn.Module):
    def __init__(self, width: int = 16):
        super().__init__()
        w = width
        self.stem = conv_bn(3, w, 2)                 # 80×128
        self.stage1 = BasicBlock(w, 2 * w, 2)        # 40×64
        self.stage2 = BasicBlock(2 * w, 4 * w, 2)    # 20×32: stride 8
        self.stage3 = BasicBlock(4 * w, 6 * w, 2)    # 10×16: context for near people
        self.fuse = conv_bn(10 * w, 4 * w, 1)
        self.head = nn.Sequential(conv_bn(4 * w, 4 * w), nn.Conv2d(4 * w, 5, 1))
        nn.init.constant_(self.head[-1].bias[0], -4.0)  # few cells hold a person (CenterNet)

    def forward(self, x):
        s2 = self.stage2(self.stage1(self.stem(x)))
        s3 = nn.functional.interpolate(self.stage3(s2), scale_factor=2.0, mode="nearest")
        return self.head(self.fuse(torch.cat([s2, s3], 1)))


checkpoint.register("people", lambda cfg: PeopleNet(int(cfg.get("width", 16))))


# ---------------------------------------------------------------------- targets, loss, decoding
def targets(boxes: np.ndarray, rows: int = HEIGHT // STRIDE, cols: int = WIDTH // STRIDE
            ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(heat 1×R×C with a Gaussian bump per person, regression 4×R×C (offset x, y; log w, h),
    mask R×C of the cells holding a centre) for one frame's K×4 boxes in pixels."""
    heat = np.zeros((1, rows, cols), np.float32)
    reg = np.zeros((4, rows, cols), np.float32)
    mask = np.zeros((rows, cols), np.float32)
    ys, xs = np.mgrid[0:rows, 0:cols]
    for x0, y0, x1, y1 in boxes:
        w, h = (x1 - x0) / STRIDE, (y1 - y0) / STRIDE
        if w <= 0 or h <= 0:
            continue
        cx, cy = (x0 + x1) / 2 / STRIDE, (y0 + y1) / 2 / STRIDE
        j, i = min(int(cx), cols - 1), min(int(cy), rows - 1)
        sx, sy = max(w / 6, 0.5), max(h / 6, 0.5)  # the bump scales with the box
        heat[0] = np.maximum(heat[0], np.exp(-((xs - j) ** 2 / (2 * sx ** 2)
                                                + (ys - i) ** 2 / (2 * sy ** 2))))
        reg[:, i, j] = (cx - j - 0.5, cy - i - 0.5, math.log(w), math.log(h))
        mask[i, j] = 1.0
    return heat, reg, mask


def loss(out: torch.Tensor, heat: torch.Tensor, reg: torch.Tensor, mask: torch.Tensor
         ) -> tuple[torch.Tensor, torch.Tensor]:
    """CenterNet's penalty-reduced focal loss on the heat (α 2, β 4) and L1 on the regression
    at the centres, each per person; returns (heat loss, regression loss)."""
    p = torch.sigmoid(out[:, :1]).clamp(1e-4, 1 - 1e-4)
    centre = heat.eq(1.0).float()
    pos = -(torch.log(p) * (1 - p) ** 2 * centre)
    neg = -(torch.log(1 - p) * p ** 2 * (1 - heat) ** 4 * (1 - centre))
    n = centre.sum().clamp(min=1.0)
    m = mask[:, None]
    l1 = (torch.abs(out[:, 1:] - reg) * m).sum() / (m.sum().clamp(min=1.0) * 4)
    return (pos.sum() + neg.sum()) / n, l1


def decode(out: np.ndarray, threshold: float = 0.35, top: int = 12,
           scale: tuple[float, float] = (1.0, 1.0)) -> list[tuple[tuple[float, ...], float]]:
    """The network's 5×R×C output → [((x0, y0, x1, y1) in pixels, score)], best first;
    ``scale``: (sx, sy) from the network's 256×160 to the frame's pixels."""
    heat = 1.0 / (1.0 + np.exp(-out[0]))
    peaks = (heat >= cv2.dilate(heat, np.ones((3, 3), np.uint8))) & (heat >= threshold)
    i, j = np.nonzero(peaks)
    order = np.argsort(-heat[i, j])[:top]
    found = []
    for a, b in zip(i[order], j[order]):
        cx = (b + 0.5 + out[1, a, b]) * STRIDE
        cy = (a + 0.5 + out[2, a, b]) * STRIDE
        w, h = math.exp(min(out[3, a, b], 4.0)) * STRIDE, math.exp(min(out[4, a, b], 4.0)) * STRIDE
        box = (max(0.0, cx - w / 2) * scale[0], max(0.0, cy - h / 2) * scale[1],
               min(WIDTH, cx + w / 2) * scale[0], min(HEIGHT, cy + h / 2) * scale[1])
        found.append((box, float(heat[a, b])))
    return found
