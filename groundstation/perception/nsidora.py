"""NSIDOR-Net (the NSIDORA paper, section 3.2) and the two-stream regression baseline.

NSIDOR-Net: a ResNet-8 (as DroNet) turns a 3×160×256 frame into a 128×5×8 feature map, which
is cut along its width into three overlapping 128×5×4 windows (columns 0–3, 2–5, 4–7: left,
centre, right); each window has its own ordinal block — K−1 binary classifiers, sigmoid —
giving P(y ≥ D_k). ``head="coral"`` is our variant: one weight vector per window with K−1
ordered biases (CORAL), so the probabilities fall with k and predictions are consistent.
``columns=True`` adds, for training only, our auxiliary column head: one ordinal block shared
by the 8 feature-map columns (128×5×1 each), taught each column's own distance. Three scalars
a frame say little about where in a window the near thing is; eight say more. Measured, it
leaves the windows' accuracy where it was (docs/results-depth.md, round 11). The flight's
graph (``forward(x)``) is the paper's either way.

``fine=True`` is a third variant of ours: the last residual block keeps its input's
resolution (stride 1, its second convolution dilated by 2), so the feature map is 128×10×16
and each window's block reads 128×10×8. Half the danger windows hold their near thing in
one or two of the window's four columns, and those are found 29–58 % of the time against
92 % when it fills the window (round 12): the paper's 32-pixel feature columns may be too
coarse to place a near edge. It costs the last block 4× its work (about 1.5× the network's).
``width=W`` multiplies every layer's channels (a capacity study: does ResNet-8 fit its
own frames only to 0.79–0.84 danger F1, round 14, for want of channels?).

``motion=True`` is our second variant, not the paper's: the network also sees the previous
frame (1/15 s earlier) and the drone's own motion between the two and its height
(``MOTION``: what the flight's state estimate knows), stacked under the frame as 3 + 4 more
input channels. One frame cannot tell a wall filling the view at 0.3 m from one at 0.6 m
(the floor line is out of view, textures come in any size); the growth of that wall between
two frames, given how far the drone moved, can. The rest of the network is the paper's.

``correlate=True`` is the third such variant (it takes the same inputs as ``motion``): the
network is handed the correspondence between the two frames instead of two pictures to find
it in (measured, the stacked frames' network learnt the picture and hardly the motion, round
15). ResNet-8's stem and first block run on both frames with shared weights (20×32 cells of 8
pixels); the cosine similarity of each cell of the current frame with the previous frame's
cells up to ``REACH`` cells away in each direction (FlowNetC's correlation layer,
Dosovitskiy et al. 2015) is stacked beside the current frame's own features and the motion
planes, and the rest of ResNet-8 and the heads are the paper's. The growth of a face the
drone closes on, and the sideways shift of what is near in a slide, are then read off one
tensor. Measured (round 17): it uses the second frame while the drone moves and reads the
safe area better than one frame; its danger F1 is no higher. In flight the stem runs on the
previous frame again each time (caching it would halve the stem's cost; not worth it for a
variant off by default).

Two-stream (Kouris & Bouganis, IROS 2018, as we build it): an appearance stream (ResNet-8 on
the current frame) and a motion stream (ResNet-8 on the dense optical flow from the previous
frame to the current one, Farnebäck, as magnitude/angle/grey), their features concatenated
and regressed to the three distances (in log space). Its preprocessing — the optical flow —
is part of what it costs per frame.
"""
from __future__ import annotations

import collections
import math
from pathlib import Path

import cv2
import numpy as np
import torch
from torch import nn
from torch.nn import functional as F

from . import ObstacleModel
from .discretization import Discretization
from .windows import WINDOWS

INPUT_HW = (160, 256)
# The motion-input variant's extra scalars, in this order, and how they are scaled into
# input planes of about unit size (value × scale + shift).
MOTION = ("forward_mps", "left_mps", "yaw_rate_rad_s", "height_m")
_MOTION_SCALE, _MOTION_SHIFT = (2.0, 2.0, 1.0, 2.0), (0.0, 0.0, 0.0, -2.0)
MOTION_GAP_S = 1.0 / 15.0  # the frames' spacing in the training sets (depth_data.FPS)


def camera_motion(before, after, dt: float) -> np.ndarray:
    """``MOTION`` from two poses (x, y, z in m, yaw in degrees counter-clockwise) ``dt``
    seconds apart: the speeds in the first pose's heading, the turn the short way round, the
    later height. Zero motion where ``dt`` is not positive."""
    x0, y0, _, yaw0 = before
    x1, y1, z1, yaw1 = after
    if dt <= 0:
        return np.array([0.0, 0.0, 0.0, z1], np.float32)
    dx, dy = x1 - x0, y1 - y0
    c, s = math.cos(math.radians(yaw0)), math.sin(math.radians(yaw0))
    turn = math.remainder(math.radians(yaw1 - yaw0), math.tau)
    return np.array([(dx * c + dy * s) / dt, (-dx * s + dy * c) / dt, turn / dt, z1],
                    np.float32)


class ResidualBlock(nn.Module):
    """BN-ReLU-conv3×3/2, BN-ReLU-conv3×3, with a 1×1/2 convolution on the shortcut.
    ``stride=1, dilation=2``: the same block keeping its input's resolution, its second
    convolution dilated so that it sees as far (``fine`` features)."""

    def __init__(self, cin: int, cout: int, stride: int = 2, dilation: int = 1):
        super().__init__()
        self.bn1 = nn.BatchNorm2d(cin)
        self.conv1 = nn.Conv2d(cin, cout, 3, stride=stride, padding=1, bias=False)
        self.bn2 = nn.BatchNorm2d(cout)
        self.conv2 = nn.Conv2d(cout, cout, 3, padding=dilation, dilation=dilation, bias=False)
        self.shortcut = nn.Conv2d(cin, cout, 1, stride=stride, bias=False)

    def forward(self, x):
        y = self.conv1(F.relu(self.bn1(x)))
        y = self.conv2(F.relu(self.bn2(y)))
        return y + self.shortcut(x)


class ResNet8(nn.Module):
    """DroNet's ResNet-8: 5×5/2 conv (32), 3×3/2 max-pool, residual blocks of 32, 64, 128
    (128×5×8 out of 160×256); ``fine``: the last block undivided and dilated (128×10×16);
    ``width``: every layer's channels times this."""

    def __init__(self, cin: int = 3, fine: bool = False, width: int = 1):
        super().__init__()
        c = 32 * width
        self.pre = nn.Sequential(nn.Conv2d(cin, c, 5, stride=2, padding=2, bias=False),
                                 nn.MaxPool2d(3, stride=2, padding=1))
        last = ResidualBlock(2 * c, 4 * c, 1, 2) if fine else ResidualBlock(2 * c, 4 * c)
        self.blocks = nn.Sequential(ResidualBlock(c, c), ResidualBlock(c, 2 * c), last)
        self.out_bn = nn.BatchNorm2d(4 * c)

    def forward(self, x):
        return F.relu(self.out_bn(self.blocks(self.pre(x))))


REACH = 3  # the correlation's reach in cells of 8 pixels: ±24 pixels


def correlation(a: torch.Tensor, b: torch.Tensor, reach: int = REACH) -> torch.Tensor:
    """B×C×H×W features of two frames → B×(2·reach+1)²×H×W: for each cell of ``a``, the
    cosine similarity with ``b``'s cell displaced by (dy, dx), |dy|, |dx| ≤ reach, rows
    dy-major; zero where the displaced cell is outside the picture. Each row displacement is
    one batched matrix product of a's rows with b's, of which the band |dx| ≤ reach is kept
    (several times faster to train than a product per displacement)."""
    B, _, H, W = a.shape
    k, wide = 2 * reach + 1, W + 2 * reach
    a = F.normalize(a, dim=1).permute(0, 2, 3, 1)  # B×H×W×C
    b = F.pad(F.normalize(b, dim=1), (reach,) * 4).permute(0, 2, 1, 3)  # B×(H+2r)×C×(W+2r)
    bands = [(a @ b[:, dy:dy + H]).contiguous().as_strided((B, H, W, k),
                                                           (H * W * wide, W * wide, wide + 1, 1))
             for dy in range(k)]
    return torch.stack(bands, 3).flatten(3).permute(0, 3, 1, 2)


class PairResNet8(nn.Module):
    """The correlation variant's features: ResNet-8's stem and first residual block shared
    by the frame and the one before it (32×20×32 each); the current frame's, their
    correlation (``correlation``) and the motion planes go on through ResNet-8's other two
    blocks (128×5×8 out)."""

    def __init__(self, width: int = 1, reach: int = REACH):
        super().__init__()
        c = 32 * width
        self.reach = reach
        self.pre = nn.Sequential(nn.Conv2d(3, c, 5, stride=2, padding=2, bias=False),
                                 nn.MaxPool2d(3, stride=2, padding=1), ResidualBlock(c, c))
        fused = c + (2 * reach + 1) ** 2 + len(MOTION)
        self.blocks = nn.Sequential(ResidualBlock(fused, 2 * c), ResidualBlock(2 * c, 4 * c))
        self.out_bn = nn.BatchNorm2d(4 * c)

    def forward(self, x, previous, planes):
        """``planes``: B×4×1×1, the scaled motion."""
        now, before = self.pre(torch.cat([x, previous])).chunk(2)
        fused = torch.cat([now, correlation(now, before, self.reach),
                           planes.expand(-1, -1, *now.shape[2:]).to(now.dtype)], dim=1)
        return F.relu(self.out_bn(self.blocks(fused)))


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
    def __init__(self, K: int = 15, head: str = "ordinal", columns: bool = False,
                 motion: bool = False, fine: bool = False, width: int = 1,
                 correlate: bool = False):
        super().__init__()
        if head not in ("ordinal", "coral"):
            raise ValueError("head must be ordinal or coral")
        if fine and columns:
            raise ValueError("the column head reads the paper's 8 feature columns, not fine's 16")
        if width < 1:
            raise ValueError("width is a whole multiple of the paper's channels, 1 or more")
        if correlate and fine:
            raise ValueError("the correlation variant keeps the paper's 128×5×8 features, "
                             "not fine's")
        self.K, self.head, self.fine, self.correlate = K, head, fine, correlate
        self.motion = motion or correlate  # both take the previous frame and the motion
        if correlate:
            self.features = PairResNet8(width)
        else:
            self.features = ResNet8(3 + 3 + len(MOTION) if motion else 3, fine, width)
        block = OrdinalBlock if head == "ordinal" else CoralBlock
        cells = 128 * width * 5 * 4 * (4 if fine else 1)  # a window's share of the features
        self.heads = nn.ModuleList(block(cells, K - 1) for _ in WINDOWS)
        self.column_head = OrdinalBlock(128 * width * 5, K - 1) if columns else None

    def forward(self, x, previous=None, motion=None, columns: bool = False):
        """x: B×3×160×256 in [0, 1] → logits B×3×(K−1) (windows left, centre, right); with
        ``columns`` also the column head's, B×8×(K−1) (left to right). The motion variant
        also takes the previous frame (B×3×160×256) and ``motion`` (B×4, ``MOTION``)."""
        if self.motion:
            scale = motion.new_tensor(_MOTION_SCALE)
            shift = motion.new_tensor(_MOTION_SHIFT)
            planes = (motion * scale + shift)[:, :, None, None]
        if self.correlate:
            a = self.features(x, previous, planes)
        elif self.motion:
            planes = planes.expand(-1, -1, *x.shape[2:])
            a = self.features(torch.cat([x, previous, planes.to(x.dtype)], dim=1))
        else:
            a = self.features(x)
        k = 2 if self.fine else 1  # feature columns per picture column
        windows = torch.stack([h(a[:, :, :, k * c0:k * c1].flatten(1))
                               for h, (c0, c1) in zip(self.heads, WINDOWS)], dim=1)
        if not columns:
            return windows
        strips = a.permute(0, 3, 1, 2).flatten(2)  # B×8×(128·5)
        return windows, self.column_head(strips)


def ordinal_loss(logits: torch.Tensor, targets: torch.Tensor,
                 known: torch.Tensor | None = None) -> torch.Tensor:
    """Eq. 11–12: binary cross-entropy summed over the thresholds, averaged over the three
    windows (and the batch); ``known`` (batch × 3, bool): only the windows with a label."""
    per_window = F.binary_cross_entropy_with_logits(logits, targets, reduction="none").sum(-1)
    if known is None:
        return per_window.mean()
    return (per_window * known).sum() / known.sum().clamp(min=1)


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
    rgb = np.ascontiguousarray(_input_sized(bgr)[:, :, ::-1])
    return torch.from_numpy(rgb).permute(2, 0, 1).unsqueeze(0).float().div_(255.0)


def build(config: dict) -> nn.Module:
    """The checkpoint registry's builder for both architectures."""
    if config.get("model", "nsidora") == "two-stream":
        return TwoStreamNet()
    return NSIDORNet(int(config.get("K", 15)), config.get("head", "ordinal"),
                     bool(config.get("columns", False)), bool(config.get("motion", False)),
                     bool(config.get("fine", False)), int(config.get("width", 1)),
                     bool(config.get("correlate", False)))


def discretization_of(config: dict) -> Discretization:
    d = config.get("discretization", {})
    return Discretization(**d) if isinstance(d, dict) else Discretization()


def _register() -> None:
    from . import checkpoint
    checkpoint.register("nsidora", build)
    checkpoint.register("two-stream", build)


_register()


def _input_sized(bgr: np.ndarray) -> np.ndarray:
    """A frame at the network's input size, contiguous (any camera size is resized)."""
    if bgr.shape[:2] != INPUT_HW:
        bgr = cv2.resize(bgr, (INPUT_HW[1], INPUT_HW[0]), interpolation=cv2.INTER_AREA)
    return np.ascontiguousarray(bgr)


class FrameDistances:
    """A trained network compiled for batch-1 frames (``perception.runtime``): a BGR frame —
    and for the two-stream model the previous one — to the three distances (m). What the
    flight, ``eval depth`` and ``bench perception`` share, preprocessing included."""

    def __init__(self, model: nn.Module, config: dict, backend: str = "auto", threads: int = 1,
                 decoder: str | None = None):
        from . import runtime
        self.kind = config.get("model", "nsidora")
        # the network knows whether it takes two frames (TwoStreamNet's ``motion`` is its
        # motion stream, fed by the flow below)
        self.motion = self.kind != "two-stream" and model.motion
        self.disc = discretization_of(config)
        self.decoder = decoder or ("coral" if config.get("head") == "coral" else "penalty")
        examples = (torch.zeros(1, 3, *INPUT_HW),) * (2 if self.kind == "two-stream" else 1)
        if self.motion:
            examples += (torch.zeros(1, 3, *INPUT_HW), torch.zeros(1, len(MOTION)))
        self._run, self.backend = runtime.compile(model, examples, backend, threads)

    def raw(self, bgr: np.ndarray, previous: np.ndarray | None = None,
            motion=None) -> np.ndarray:
        """The network's output for one frame: 3 log-distances, or 3×(K−1) logits. The
        motion variant takes the previous frame and ``motion`` (``MOTION``) too; without them
        it sees the drone hovering at 1 m (the same frame twice, no motion)."""
        bgr = _input_sized(bgr)
        if self.kind != "two-stream" and not self.motion:
            return self._run(bgr)[0]
        prev = bgr if previous is None else _input_sized(previous)
        if self.motion:
            m = np.array([[0.0, 0.0, 0.0, 1.0]], np.float32)
            if motion is not None:
                m[0] = motion
            return self._run(bgr, cv2.dnn.blobFromImage(prev, 1 / 255.0, swapRB=True), m)[0]
        flow = np.ascontiguousarray(flow_input(prev, bgr).transpose(2, 0, 1)[None])
        return self._run(bgr, flow)[0]

    def __call__(self, bgr: np.ndarray, previous: np.ndarray | None = None,
                 motion=None) -> np.ndarray:
        out = self.raw(bgr, previous, motion)
        if self.kind == "two-stream":
            return np.exp(out) - self.disc.delta
        return self.disc.decode(1.0 / (1.0 + np.exp(-out)), self.decoder)


class NSIDORA(ObstacleModel):
    """A trained NSIDOR-Net as the flight's obstacle model: frame → WindowDistances, batch-1,
    on the inference thread (``threaded``), penalty-decoded (rank-consistent heads count their
    probabilities). ``backend``: a runtime of ``perception.runtime`` ("auto" picks the
    fastest installed for this CPU: OpenVINO where it has native bf16, else onnxruntime)."""
    threaded = True

    def __init__(self, path, decoder: str | None = None, threads: int = 1,
                 backend: str = "auto"):
        from . import checkpoint
        model, ck = checkpoint.load(path, expect="nsidora")
        self.distances = FrameDistances(model, ck["config"], backend, threads, decoder)
        self.disc, self.decoder = self.distances.disc, self.distances.decoder
        self.backend = self.distances.backend
        self.name = f"nsidora:{Path(str(path)).name}"
        self.motion = self.distances.motion
        self._poses = None
        self._seen: collections.deque = collections.deque(maxlen=12)  # (t, image, pose)

    def watch_poses(self, poses) -> None:
        """The motion variant takes the drone's own motion from ``poses`` (the flight's
        state-estimate channel, read from the inference thread: one attribute read)."""
        self._poses = poses

    def _before(self, frame):
        """The motion variant's previous frame and motion: the frame seen nearest
        ``MOTION_GAP_S`` before this one (0.75–1.5 times that: the spacing it was trained
        on), and the state estimate's change between the two; with none, this frame twice and
        no motion, as a flight's first frame was in training."""
        if self._poses is None:
            from ..errors import PerceptionError
            raise PerceptionError(f"{self.name}: a motion-input model needs the drone's poses "
                                  f"(watch_poses); fly on a single-frame model")
        pose = self._poses.value
        if pose is None:
            return frame.image, None
        now = (pose.x, pose.y, pose.z, pose.yaw)
        earlier = [s for s in self._seen
                   if 0.75 * MOTION_GAP_S <= frame.t - s[0] <= 1.5 * MOTION_GAP_S]
        self._seen.append((frame.t, frame.image, now))
        if not earlier:
            return frame.image, camera_motion(now, now, 0.0)  # hovering, as far as it knows
        t0, image0, pose0 = min(earlier, key=lambda s: abs(frame.t - MOTION_GAP_S - s[0]))
        return image0, camera_motion(pose0, now, frame.t - t0)

    def probabilities(self, bgr: np.ndarray) -> np.ndarray:
        """3×(K−1) probabilities P(y ≥ D_k) of the left, centre and right windows."""
        return 1.0 / (1.0 + np.exp(-self.distances.raw(bgr)))

    def __call__(self, frame):
        from ..types import WindowDistances
        before = self._before(frame) if self.motion else ()
        left, centre, right = (float(v) for v in self.distances(frame.image, *before))
        return WindowDistances(frame.t, left, centre, right, "nsidora")
