"""NSIDOR-Net (the NSIDORA paper, section 3.2) and the two-stream regression baseline.

NSIDOR-Net: a ResNet-8 (as DroNet) turns a 3×160×256 frame into a 128×5×8 feature map, which
is cut along its width into three overlapping 128×5×4 windows (columns 0–3, 2–5, 4–7: left,
centre, right); each window has its own ordinal block — K−1 binary classifiers, sigmoid —
giving P(y ≥ D_k). ``head="coral"`` is our variant: one weight vector per window with K−1
ordered biases (CORAL), so the probabilities fall with k and predictions are consistent.

Two-stream (Kouris & Bouganis, IROS 2018, as we build it): an appearance stream (ResNet-8 on
the current frame) and a motion stream (ResNet-8 on the dense optical flow from the previous
frame to the current one, Farnebäck, as magnitude/angle/grey), their features concatenated
and regressed to the three distances (in log space). Its preprocessing — the optical flow —
is part of what it costs per frame.
"""
from __future__ import annotations

import math
from pathlib import Path

import cv2
import numpy as np
import torch
from torch import nn
from torch.nn import functional as F

from . import ObstacleModel
from .discretization import Discretization

INPUT_HW = (160, 256)
WINDOWS = ((0, 4), (2, 6), (4, 8))  # feature-map columns of the left, centre, right windows


class ResidualBlock(nn.Module):
    """BN-ReLU-conv3×3/2, BN-ReLU-conv3×3, with a 1×1/2 convolution on the shortcut."""

    def __init__(self, cin: int, cout: int):
        super().__init__()
        self.bn1 = nn.BatchNorm2d(cin)
        self.conv1 = nn.Conv2d(cin, cout, 3, stride=2, padding=1, bias=False)
        self.bn2 = nn.BatchNorm2d(cout)
        self.conv2 = nn.Conv2d(cout, cout, 3, padding=1, bias=False)
        self.shortcut = nn.Conv2d(cin, cout, 1, stride=2, bias=False)

    def forward(self, x):
        y = self.conv1(F.relu(self.bn1(x)))
        y = self.conv2(F.relu(self.bn2(y)))
        return y + self.shortcut(x)


class ResNet8(nn.Module):
    """DroNet's ResNet-8: 5×5/2 conv (32), 3×3/2 max-pool, residual blocks of 32, 64, 128."""

    def __init__(self, cin: int = 3):
        super().__init__()
        self.pre = nn.Sequential(nn.Conv2d(cin, 32, 5, stride=2, padding=2, bias=False),
                                 nn.MaxPool2d(3, stride=2, padding=1))
        self.blocks = nn.Sequential(ResidualBlock(32, 32), ResidualBlock(32, 64),
                                    ResidualBlock(64, 128))
        self.out_bn = nn.BatchNorm2d(128)

    def forward(self, x):
        return F.relu(self.out_bn(self.blocks(self.pre(x))))


class OrdinalBlock(nn.Module):
    """One window's K−1 independent binary classifiers (the paper's ordinal block)."""

    def __init__(self, features: int, thresholds: int):
        super().__init__()
        self.fc = nn.Linear(features, thresholds)

    def forward(self, m):
        return self.fc(m)


class CoralBlock(nn.Module):
    """One window's rank-consistent head: a shared weight vector and ordered biases
    b_1 ≥ b_2 ≥ … (b_1 free, then minus softplus steps)."""

    def __init__(self, features: int, thresholds: int):
        super().__init__()
        self.fc = nn.Linear(features, 1, bias=False)
        self.first = nn.Parameter(torch.tensor(2.0))
        self.steps = nn.Parameter(torch.zeros(thresholds - 1))

    def forward(self, m):
        biases = torch.cat([self.first.view(1),
                            self.first - torch.cumsum(F.softplus(self.steps), 0)])
        return self.fc(m) + biases


class NSIDORNet(nn.Module):
    def __init__(self, K: int = 15, head: str = "ordinal"):
        super().__init__()
        if head not in ("ordinal", "coral"):
            raise ValueError("head must be ordinal or coral")
        self.K, self.head = K, head
        self.features = ResNet8(3)
        block = OrdinalBlock if head == "ordinal" else CoralBlock
        self.heads = nn.ModuleList(block(128 * 5 * 4, K - 1) for _ in WINDOWS)

    def forward(self, x):
        """x: B×3×160×256 in [0, 1] → logits B×3×(K−1) (windows left, centre, right)."""
        a = self.features(x)
        return torch.stack([h(a[:, :, :, c0:c1].flatten(1))
                            for h, (c0, c1) in zip(self.heads, WINDOWS)], dim=1)


def ordinal_loss(logits: torch.Tensor, targets: torch.Tensor) -> torch.Tensor:
    """Eq. 11–12: binary cross-entropy summed over the thresholds, averaged over the three
    windows (and the batch)."""
    bce = F.binary_cross_entropy_with_logits(logits, targets, reduction="none")
    return bce.sum(-1).mean()


class TwoStreamNet(nn.Module):
    """Appearance (current frame) and motion (optical flow) streams → three distances."""

    def __init__(self):
        super().__init__()
        self.appearance = ResNet8(3)
        self.motion = ResNet8(3)
        self.regress = nn.Sequential(nn.Flatten(), nn.Linear(2 * 128 * 5 * 8, 256), nn.ReLU(),
                                     nn.Dropout(0.2), nn.Linear(256, 3))

    def forward(self, frame, flow):
        f = torch.cat([self.appearance(frame), self.motion(flow)], dim=1)
        return self.regress(f)  # log(d + Δ) per window


def flow_input(previous_bgr: np.ndarray, current_bgr: np.ndarray) -> np.ndarray:
    """The motion stream's input: Farnebäck dense flow as (magnitude, angle, grey), H×W×3
    float32 in about [0, 1]."""
    g0 = cv2.cvtColor(previous_bgr, cv2.COLOR_BGR2GRAY)
    g1 = cv2.cvtColor(current_bgr, cv2.COLOR_BGR2GRAY)
    flow = cv2.calcOpticalFlowFarneback(g0, g1, None, 0.5, 3, 15, 3, 5, 1.2, 0)
    mag, ang = cv2.cartToPolar(flow[..., 0], flow[..., 1])
    return np.dstack([np.clip(mag / 8.0, 0, 1), ang / (2 * math.pi), g1 / 255.0]).astype(np.float32)


def to_tensor(bgr: np.ndarray) -> torch.Tensor:
    """H×W×3 uint8 BGR → 1×3×160×256 float in [0, 1], RGB, resized if needed."""
    if bgr.shape[:2] != INPUT_HW:
        bgr = cv2.resize(bgr, (INPUT_HW[1], INPUT_HW[0]), interpolation=cv2.INTER_AREA)
    rgb = np.ascontiguousarray(bgr[:, :, ::-1])
    return torch.from_numpy(rgb).permute(2, 0, 1).unsqueeze(0).float().div_(255.0)


def build(config: dict) -> nn.Module:
    """The checkpoint registry's builder for both architectures."""
    if config.get("model", "nsidora") == "two-stream":
        return TwoStreamNet()
    return NSIDORNet(int(config.get("K", 15)), config.get("head", "ordinal"))


def discretization_of(config: dict) -> Discretization:
    d = config.get("discretization", {})
    return Discretization(**d) if isinstance(d, dict) else Discretization()


def _register() -> None:
    from . import checkpoint
    checkpoint.register("nsidora", build)
    checkpoint.register("two-stream", build)


_register()


def onnx_session(model: nn.Module, inputs: tuple, threads: int = 1):
    """An onnxruntime session of ``model`` (exported in memory), or None without onnxruntime."""
    try:
        import onnxruntime as ort
    except ImportError:
        return None
    import io
    import warnings
    buf = io.BytesIO()
    names = [f"x{i}" for i in range(len(inputs))]
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        torch.onnx.export(model, inputs, buf, dynamo=False, input_names=names,
                          output_names=["y"])
    opts = ort.SessionOptions()
    opts.intra_op_num_threads = threads
    opts.inter_op_num_threads = 1
    return ort.InferenceSession(buf.getvalue(), opts, providers=["CPUExecutionProvider"])


class NSIDORA(ObstacleModel):
    """A trained NSIDOR-Net as the flight's obstacle model: frame → WindowDistances, batch-1,
    on the inference thread (``threaded``), penalty-decoded (rank-consistent heads count their
    probabilities). ``backend``: "onnx" (onnxruntime, the fastest here) or "torch"
    (channels-last, inference mode)."""
    threaded = True

    def __init__(self, path, decoder: str | None = None, threads: int = 1,
                 backend: str = "onnx"):
        from . import checkpoint
        model, ck = checkpoint.load(path, expect="nsidora")
        self.model = model.to(memory_format=torch.channels_last)
        self.disc = discretization_of(ck["config"])
        self.decoder = decoder or ("coral" if ck["config"].get("head") == "coral" else "penalty")
        self.name = f"nsidora:{Path(str(path)).name}"
        self.threads = threads
        self.session = onnx_session(model, (torch.zeros(1, 3, *INPUT_HW),), threads) \
            if backend == "onnx" else None
        self.backend = "onnx" if self.session is not None else "torch"

    def probabilities(self, bgr: np.ndarray) -> torch.Tensor:
        x = to_tensor(bgr)
        if self.session is not None:
            logits = torch.from_numpy(self.session.run(None, {"x0": x.numpy()})[0])
        else:
            if torch.get_num_threads() != self.threads:
                torch.set_num_threads(self.threads)  # the render and capture threads need cores
            with torch.inference_mode():
                logits = self.model(x.contiguous(memory_format=torch.channels_last))
        return torch.sigmoid(logits)[0]

    def __call__(self, frame):
        from ..types import WindowDistances
        probs = self.probabilities(frame.image)
        if self.decoder == "coral":
            d = self.disc.decode_coral(probs)
        elif self.decoder == "dorn":
            d = self.disc.decode_dorn(probs > 0.5)
        else:
            d = self.disc.decode_penalty(probs > 0.5)
        left, centre, right = (float(v) for v in d)
        return WindowDistances(frame.t, left, centre, right, "nsidora")
