"""Heading-direction estimation (HDE) of a person from one crop, as the thesis builds it
(chapter 3): an *extractor* CNN to a 256-d feature, an *estimator* to [cos α, sin α], α from
atan2.

    net = HeadingNet("mobile", "vanilla", size=64)
    alpha = angles(net(crops))          # rad, E = 0, N = π/2 (Table 4.1)

The convention (Table 4.1): α is the person's walking direction seen from the camera,
projected on the ground — E (0) walking to the image's right, N (π/2) walking away from the
camera, W (π) to the left, S (−π/2) towards it. The thesis writes S as π/2, a typo.

Extractors follow Tables 3.1 and 3.2 layer by layer; the tables are for 192×192 input. At a
smaller input the same layers run and the last convolution's kernel is the size of the map
left (4 at 192 for the base, 3 for the mobile one), so the output is always 1×1×256.
Estimators (sections 3.4–3.6): vanilla (one hidden FC layer with ReLU), RNN (the feature cut
into four 64-d steps through a GRU cell of 256 units, FC to 2), SSL (the vanilla estimator,
trained with the temporal triplet loss of Eq. 3.9 on unlabeled sequences besides).
"""
from __future__ import annotations

import math

import cv2
import numpy as np
import torch
from torch import nn

FEATURE = 256
BN_EPS = 1e-3  # section 3.3.2
ACC_RAD = math.pi / 8  # Acc: AngleDiff ≤ π/8
EXTRACTORS = ("base", "mobile")
ESTIMATORS = ("vanilla", "rnn", "ssl")
CROP = 96  # px, the stored crops of a heading data set
MARGIN = 0.1  # of the box's size, added on each side of a stored crop


def _remaining(layers: nn.Sequential, size: int) -> int:
    with torch.no_grad():
        return int(layers(torch.zeros(2, 3, size, size)).shape[-1])


class BaseExtractor(nn.Module):
    """Table 3.1: five convolutions, each followed by ReLU (Choi et al.)."""

    def __init__(self, size: int = 192):
        super().__init__()
        self.body = nn.Sequential(
            nn.Conv2d(3, 32, 3, 2, 1), nn.ReLU(inplace=True),
            nn.Conv2d(32, 32, 5, 3, 1), nn.ReLU(inplace=True),
            nn.Conv2d(32, 64, 5, 3, 0), nn.ReLU(inplace=True),
            nn.Conv2d(64, 64, 3, 3, 1), nn.ReLU(inplace=True))
        k = _remaining(self.body, size)
        self.conv5 = nn.Conv2d(64, FEATURE, k, 1, 0)
        self.act = nn.ReLU(inplace=True)

    def forward(self, x):
        return self.act(self.conv5(self.body(x))).flatten(1)


def conv_bn(cin: int, cout: int, stride: int) -> nn.Sequential:
    return nn.Sequential(nn.Conv2d(cin, cout, 3, stride, 1, bias=False),
                         nn.BatchNorm2d(cout, eps=BN_EPS), nn.ReLU(inplace=True))


class DepthwiseSeparable(nn.Sequential):
    """A 3×3 depthwise convolution then a 1×1 pointwise one, each with BN and ReLU
    (MobileNet, Figure 3.5b)."""

    def __init__(self, cin: int, cout: int, stride: int):
        super().__init__(
            nn.Conv2d(cin, cin, 3, stride, 1, groups=cin, bias=False),
            nn.BatchNorm2d(cin, eps=BN_EPS), nn.ReLU(inplace=True),
            nn.Conv2d(cin, cout, 1, 1, 0, bias=False),
            nn.BatchNorm2d(cout, eps=BN_EPS), nn.ReLU(inplace=True))


# Table 3.2: (input channels, output channels, depthwise stride) of ConvDps1–11.
MOBILE_LAYERS = ((16, 32, 1), (32, 64, 2), (64, 64, 1), (64, 128, 2), (128, 128, 1),
                 (128, 256, 2), (256, 256, 1), (256, 256, 2), (256, 256, 1), (256, 256, 2),
                 (256, 256, 1))


class MobileExtractor(nn.Module):
    """Table 3.2: a standard convolution, eleven depthwise separable ones, and a last
    convolution to 1×1×256 without normalization or activation."""

    def __init__(self, size: int = 192):
        super().__init__()
        self.body = nn.Sequential(conv_bn(3, 16, 2),
                                  *(DepthwiseSeparable(i, o, s) for i, o, s in MOBILE_LAYERS))
        k = _remaining(self.body, size)
        self.conv2 = nn.Conv2d(256, FEATURE, k, 1, 0)

    def forward(self, x):
        return self.conv2(self.body(x)).flatten(1)


class VanillaEstimator(nn.Module):
    """Section 3.4: one hidden fully connected layer with ReLU, then 2 outputs."""

    def __init__(self, hidden: int = 128):
        super().__init__()
        self.fc = nn.Sequential(nn.Linear(FEATURE, hidden), nn.ReLU(inplace=True),
                                nn.Linear(hidden, 2))

    def forward(self, f):
        return self.fc(f)


class RNNEstimator(nn.Module):
    """Section 3.5: the 256-d feature as four 64-d steps through one GRU cell (256 units,
    h₀ = 0); an FC layer maps h₄ to 2 outputs."""

    def __init__(self, steps: int = 4):
        super().__init__()
        self.steps = steps
        self.cell = nn.GRUCell(FEATURE // steps, FEATURE)
        self.fc = nn.Linear(FEATURE, 2)

    def forward(self, f):
        h = f.new_zeros(f.shape[0], FEATURE)
        for part in f.chunk(self.steps, dim=1):
            h = self.cell(part, h)
        return self.fc(h)


class HeadingNet(nn.Module):
    """Extractor + estimator: RGB crops (N×3×S×S in [0, 1]) → N×2 [cos α, sin α]."""

    def __init__(self, extractor: str = "mobile", estimator: str = "vanilla", size: int = 64):
        super().__init__()
        if extractor not in EXTRACTORS:
            raise ValueError(f"extractor must be one of {', '.join(EXTRACTORS)}")
        if estimator not in ESTIMATORS:
            raise ValueError(f"estimator must be one of {', '.join(ESTIMATORS)}")
        self.extractor = (BaseExtractor if extractor == "base" else MobileExtractor)(size)
        self.estimator = RNNEstimator() if estimator == "rnn" else VanillaEstimator()

    def forward(self, x):
        return self.estimator(self.extractor(x))


# ------------------------------------------------------------------ losses and metrics
def supervised_loss(pred: torch.Tensor, target: torch.Tensor) -> torch.Tensor:
    """Eq. 3.1: L = 1/(2m) Σ ‖f(x) − y‖²."""
    return 0.5 * ((pred - target) ** 2).sum(dim=1).mean()


def random_triplets(n: int, count: int, rng: np.random.Generator) -> np.ndarray:
    """``count`` index triplets i < j < k of a sequence of ``n`` frames (section 3.6.1)."""
    picks = np.sort(np.stack([rng.choice(n, 3, replace=False) for _ in range(count)]), axis=1)
    return picks


def temporal_triplet_loss(pred: torch.Tensor, triplets, eps: float = 0.005) -> torch.Tensor:
    """Eq. 3.9: mean over triplets (i < j < k of one actor's ordered frames) of
    max(0, Ω(x_i, x_j) − Ω(x_i, x_k) − ε), Ω = ½‖f(a) − f(b)‖² (Eq. 3.7): a nearer frame in
    time must not be further in prediction."""
    t = torch.as_tensor(np.asarray(triplets), dtype=torch.long)
    i, j, k = pred[t[:, 0]], pred[t[:, 1]], pred[t[:, 2]]
    near = 0.5 * ((i - j) ** 2).sum(dim=1)
    far = 0.5 * ((i - k) ** 2).sum(dim=1)
    return torch.clamp(near - far - eps, min=0.0).mean()


def angles(pred) -> np.ndarray:
    """α (rad, in (−π, π]) of [cos, sin] rows."""
    p = pred.detach().cpu().numpy() if isinstance(pred, torch.Tensor) else np.asarray(pred)
    return np.arctan2(p[..., 1], p[..., 0])


def unit(alpha) -> np.ndarray:
    """[cos α, sin α] rows: the regression target."""
    a = np.asarray(alpha, dtype=np.float64)
    return np.stack([np.cos(a), np.sin(a)], axis=-1)


def angle_diff(a, b) -> np.ndarray:
    """AngleDiff: |a − b| wrapped into [0, π]."""
    d = np.abs(np.asarray(a, dtype=np.float64) - np.asarray(b, dtype=np.float64)) % (2 * math.pi)
    return np.minimum(d, 2 * math.pi - d)


def mirror(alpha) -> np.ndarray:
    """The heading of the mirrored image: E ↔ W, N and S stay (α → π − α, wrapped)."""
    return np.angle(np.exp(1j * (math.pi - np.asarray(alpha, dtype=np.float64))))


def metrics(pred_xy: np.ndarray, alpha_true: np.ndarray) -> dict:
    """The thesis's three metrics (section 2.1.1): MSE of the 2-d output (the SE averaged),
    mean AngleDiff (rad) and Acc (share with AngleDiff ≤ π/8); and Acc on the side views
    (``side_acc``: E and W, within π/8) and on the front and back views (``axis_acc``: N and
    S). A run starts by telling front from back only — a box-shaped torso looks the same
    turned ±45° — and then scores well on the second and near zero on the first."""
    pred_xy = np.asarray(pred_xy, dtype=np.float64)
    alpha_true = np.asarray(alpha_true, dtype=np.float64)
    diff = angle_diff(np.arctan2(pred_xy[:, 1], pred_xy[:, 0]), alpha_true)
    se = ((pred_xy - unit(alpha_true)) ** 2).sum(axis=1)
    hit = diff <= ACC_RAD
    within = math.cos(ACC_RAD)  # of E or W (|cos α|), of N or S (|sin α|)
    side, axis = np.abs(np.cos(alpha_true)) >= within, np.abs(np.sin(alpha_true)) >= within
    return {"mse": float(se.mean() / 2), "angle_diff_rad": float(diff.mean()),
            "acc": float(hit.mean()), "n": int(len(diff)),
            "side_acc": float(hit[side].mean()) if side.any() else None,
            "axis_acc": float(hit[axis].mean()) if axis.any() else None}


def front_back_only(side_acc: float | None, axis_acc: float | None) -> bool:
    """Whether a model with these Acc (``metrics``' ``side_acc`` and ``axis_acc``) has learned
    front from back but not yet left from right: side views under 30 %, front and back over
    50 %. None (no such views scored) is never that state."""
    return side_acc is not None and axis_acc is not None and side_acc < 0.3 and axis_acc > 0.5


# ------------------------------------------------------------------ checkpoints
def build(config: dict) -> nn.Module:
    return HeadingNet(config.get("extractor", "mobile"), config.get("estimator", "vanilla"),
                      int(config.get("size", 64)))


def _register() -> None:
    from . import checkpoint
    checkpoint.register("heading", build)


_register()


# ------------------------------------------------------------------ crops
def box_bearing(box, width: int, focal_px: float) -> float:
    """Angle (rad) of a box's centre right of the optical axis."""
    u = (box[0] + box[2]) / 2
    return math.atan((u - width / 2) / focal_px)


def crop_box(image: np.ndarray, box, margin: float = MARGIN, size: int = CROP) -> np.ndarray:
    """The box grown by ``margin`` on each side, cut out (padded with edge pixels where it
    leaves the image) and resized to size×size."""
    x0, y0, x1, y1 = box
    w, h = x1 - x0, y1 - y0
    x0, x1 = x0 - margin * w, x1 + margin * w
    y0, y1 = y0 - margin * h, y1 + margin * h
    H, W = image.shape[:2]
    ix0, iy0 = int(math.floor(x0)), int(math.floor(y0))
    ix1, iy1 = max(ix0 + 1, int(math.ceil(x1))), max(iy0 + 1, int(math.ceil(y1)))
    pad = max(0, -ix0, -iy0, ix1 - W, iy1 - H)
    if pad:
        image = cv2.copyMakeBorder(image, pad, pad, pad, pad, cv2.BORDER_REPLICATE)
        ix0, iy0, ix1, iy1 = ix0 + pad, iy0 + pad, ix1 + pad, iy1 + pad
    return cv2.resize(image[iy0:iy1, ix0:ix1], (size, size), interpolation=cv2.INTER_AREA)



# ------------------------------------------------------------------ inference
class HeadingEstimator:
    """A trained heading network for the follower and ``eval heading``: a frame and a person's
    box → their heading relative to the camera's axis (rad, Table 4.1's convention), batch-1
    through the fastest runtime here (``perception.runtime``).

    The crop shows the person along the ray through the box's centre; the network answers in
    that ray's frame, and the box's bearing turns it into the camera's."""

    def __init__(self, path, backend: str = "auto", threads: int = 1):
        from pathlib import Path

        from . import checkpoint, runtime
        model, ck = checkpoint.load(path, expect="heading")
        self.config = ck["config"]
        self.size = int(self.config.get("size", 64))
        self._run, self.backend = runtime.compile(
            model, (torch.zeros(1, 3, self.size, self.size),), backend, threads)
        self.name = f"heading:{Path(str(path)).name}"

    def shown(self, crop_bgr: np.ndarray) -> np.ndarray:
        """[cos, sin] of the heading a crop shows (any size; resized to the network's)."""
        if crop_bgr.shape[:2] != (self.size, self.size):
            crop_bgr = cv2.resize(crop_bgr, (self.size, self.size), interpolation=cv2.INTER_AREA)
        return self._run(np.ascontiguousarray(crop_bgr))[0]

    def __call__(self, frame_bgr: np.ndarray, box, focal_px: float) -> float:
        xy = self.shown(crop_box(frame_bgr, box, margin=0.0, size=self.size))
        bearing = box_bearing(box, frame_bgr.shape[1], focal_px)
        return float(np.angle(np.exp(1j * (math.atan2(xy[1], xy[0]) - bearing))))
