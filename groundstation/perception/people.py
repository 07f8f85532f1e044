"""People in the frame: a detector (OpenCV's HOG people detector by default, a user's ONNX
SSD or YOLO person detector, or the simulator's exact boxes for tests) and a tracker that
keeps one identity per person across frames.

    detector = HogDetector()
    tracker = PersonTracker()
    for frame in frames:
        tracks = tracker.update(frame.t, detector(frame.image), frame.image)

The tracker is SORT-like: each track a constant-velocity Kalman filter (``cv2.KalmanFilter``)
on the box centre and size, detections assigned to tracks by IoU with the Hungarian method
(``scipy.optimize.linear_sum_assignment``); a track is confirmed after ``confirm`` hits and
dropped after ``max_age_s`` without one. The same identities give each person's crop
sequence for the semi-supervised loss on real recordings.

Given the frames, it also keeps each person's colours (``appearance``: hue, saturation and
value histograms of the torso and of the legs), DeepSORT's idea without a learned
embedding: a passer-by who crosses in front of the followed person takes over a box, and
boxes alone then hand them the followed person's identity. The colours keep the two apart
in the assignment, notice when the followed track has become someone else, and pick the
followed person out again when they come back into view. Boxes that overlap show no
colours, so a track can be taken over unseen; then another track whose clear sightings
keep looking like the followed person is taken for them.
"""
from __future__ import annotations

import abc
import math
from dataclasses import dataclass, field
from pathlib import Path

import cv2
import numpy as np
from scipy.optimize import linear_sum_assignment

from ..errors import UsageError

PERSON_HEIGHT_M = 1.75  # what the range from a box's height assumes
PERSON_WIDTH_M = 0.5  # shoulders and arms: the range from a box whose head or feet are cut


@dataclass(frozen=True, slots=True)
class Detection:
    box: tuple[float, float, float, float]  # x0, y0, x1, y1 pixels
    score: float


class PersonDetector(abc.ABC):
    """Frame (BGR) → person detections. ``name`` is shown in progress lines. ``tight``: its
    boxes end at the head and the feet (a learned detector's, the oracle's), so a box's
    height gives the range; HOG's are its window's, cut to a person-sized part of it."""
    name = "detector"
    tight = True

    @abc.abstractmethod
    def __call__(self, image: np.ndarray) -> list[Detection]:
        """The people in ``image``, boxes in its pixels."""


def _nms(boxes: list, scores: list, threshold: float, overlap: float = 0.45) -> list[Detection]:
    if not boxes:
        return []
    xywh = [[b[0], b[1], b[2] - b[0], b[3] - b[1]] for b in boxes]
    keep = cv2.dnn.NMSBoxes(xywh, [float(s) for s in scores], threshold, overlap)
    return [Detection(tuple(float(v) for v in boxes[i]), float(scores[i]))
            for i in np.asarray(keep).ravel()]


def merge_duplicates(dets: list[Detection], overlap: float = 0.5) -> list[Detection]:
    """The best of boxes overlapping by IoU ≥ ``overlap``: what the people pipeline tracks.
    A person near enough to fill the frame raises several peaks of the learned detector's
    heat map, each with its box (CenterNet's "no NMS" holds for objects a few cells wide);
    of the shipped detector's false alarms on the people test set, 6 in 10 are such
    duplicates (`eval people`). The missions' obstacle fusion keeps them all: there the
    extra boxes widen the windows a near person (or a box read as one) covers, and with one
    box a person 100 missions fell from 95 to 89 (`docs/NOTES.md`)."""
    return _nms([d.box for d in dets], [d.score for d in dets], 0.0, overlap)


class HogDetector(PersonDetector):
    """OpenCV's HOG + linear SVM people detector (Dalal & Triggs; no weights to download).

    Its window is 64×128 with the person ~96 px tall and a margin round them, so one pass
    cannot see everyone in a small frame: people far away (2.5–4 m from the 256×160 FPV
    camera) are found in the frame enlarged 2× and 1.5×, people near (1.5–2.2 m, who fill the
    frame's height) in the frame with a 40 px border added, where the window's margin can
    reach outside the picture. Measured on rendered walkers (`docs/results-heading.md`): a
    person is found in 77 % of frames at about 2 m, 65 % at 3 m, 56 % at 4 m; the tracker
    carries a track over the frames it misses. The window's boxes are cut to the person inside them (the middle
    half of the width, 3/4 of the height), as the heading crops and the range expect."""
    name = "hog"
    tight = False
    # (enlargement, border px, least SVM score): the bordered pass sees near people and, in
    # corridors, tall false alarms (door frames, corridor ends), so it must be surer.
    PASSES = ((2.0, 0, 0.3), (1.5, 20, 0.3), (1.0, 40, 1.0))

    def __init__(self, threshold: float = 0.3, passes=PASSES):
        if not hasattr(cv2, "HOGDescriptor"):
            raise UsageError("this OpenCV build has no HOGDescriptor (OpenCV 5's headless "
                             "wheel); install opencv-python-headless<5, or pass --detector "
                             "FILE.onnx")
        self.hog = cv2.HOGDescriptor()
        self.hog.setSVMDetector(cv2.HOGDescriptor_getDefaultPeopleDetector())
        self.threshold, self.passes = threshold, passes

    def __call__(self, image: np.ndarray) -> list[Detection]:
        boxes, scores = [], []
        scale = max(1.0, 160.0 / image.shape[0])  # larger frames: as if 160 px tall
        for s, border, least in self.passes:
            img = cv2.copyMakeBorder(image, border, border, border, border,
                                     cv2.BORDER_REPLICATE) if border else image
            s = s / scale
            big = cv2.resize(img, None, fx=s, fy=s, interpolation=cv2.INTER_LINEAR) \
                if s != 1 else img
            rects, weights = self.hog.detectMultiScale(big, winStride=(8, 8), padding=(8, 8),
                                                       scale=1.05)
            for (x, y, w, h), wt in zip(np.asarray(rects).reshape(-1, 4), np.ravel(weights)):
                if wt < max(least, self.threshold):
                    continue
                x0, y0 = x / s - border + w / s / 4, y / s - border + h / s / 8
                boxes.append((x0, y0, x0 + w / s / 2, y0 + h / s * 0.75))
                scores.append(float(wt))
        return _nms(boxes, scores, self.threshold)


class LearnedDetector(PersonDetector):
    """Our own person detector (``perception.people_net``, a checkpoint made by ``groundstation
    train people``), batch-1 through the fastest runtime here; frames of another size are
    resized to its 256×160 and the boxes scaled back."""

    def __init__(self, path, threshold: float = 0.35, backend: str = "auto", threads: int = 1):
        import torch

        from . import checkpoint, runtime
        from .people_net import HEIGHT, WIDTH
        model, ck = checkpoint.load(path, expect="people")
        self.threshold = float(ck.get("meta", {}).get("threshold", threshold))
        self._run, self.backend = runtime.compile(model, (torch.zeros(1, 3, HEIGHT, WIDTH),),
                                                  backend, threads)
        self.name = f"people:{Path(str(path)).name}"

    def __call__(self, image: np.ndarray) -> list[Detection]:
        from .people_net import HEIGHT, WIDTH, decode
        h, w = image.shape[:2]
        if (w, h) != (WIDTH, HEIGHT):
            image = cv2.resize(image, (WIDTH, HEIGHT), interpolation=cv2.INTER_AREA)
        out = self._run(np.ascontiguousarray(image))[0]
        return [Detection(box, score) for box, score in
                decode(out, self.threshold, scale=(w / WIDTH, h / HEIGHT))]


def make_detector(name: str) -> PersonDetector:
    """What ``--detector`` names: "people" (the shipped learned detector), "hog", a
    checkpoint of ``train people`` (.pt) or an ONNX SSD/YOLO file (.onnx). The simulator's
    oracle is made by the dry run itself."""
    if name == "hog":
        return HogDetector()
    if name == "people":
        shipped = Path(__file__).resolve().parent.parent.parent / "models" / "people.pt"
        if not shipped.is_file():
            raise UsageError(f"{shipped}: the shipped person detector is missing; make it with "
                             f"`groundstation train people` or pass --detector hog")
        return LearnedDetector(shipped)
    if name.endswith(".pt"):
        return LearnedDetector(name)
    return OnnxDetector(name)


class OnnxDetector(PersonDetector):
    """A user's ONNX person detector through OpenCV's DNN module. Understood outputs:
    SSD-style rows ``[image, class, score, x0, y0, x1, y1]`` (normalized corners, as
    MobileNet-SSD exports give) and YOLO (v5: N×(5+C) with objectness; v8 and later:
    (4+C)×N), boxes in input pixels. ``person_class``: 0 for COCO-trained YOLO, 1 for
    COCO SSD, 15 for VOC MobileNet-SSD."""

    def __init__(self, path, input_size: int = 320, person_class: int | None = None,
                 threshold: float = 0.5):
        path = Path(path)
        if not path.is_file():
            raise UsageError(f"{path}: no such detector file; pass an ONNX person detector")
        try:
            self.net = cv2.dnn.readNetFromONNX(str(path))
        except cv2.error as e:
            raise UsageError(f"{path}: OpenCV cannot load this ONNX model "
                             f"({str(e).strip().splitlines()[-1]})") from None
        self.size, self.threshold = input_size, threshold
        self.person_class = person_class
        self.name = f"onnx:{path.name}"

    def __call__(self, image: np.ndarray) -> list[Detection]:
        blob = cv2.dnn.blobFromImage(image, 1 / 255.0, (self.size, self.size), swapRB=True)
        self.net.setInput(blob)
        return parse_detections(self.net.forward(), image.shape, self.size, self.person_class,
                                self.threshold)


def parse_detections(out: np.ndarray, shape, size: int, person_class: int | None,
                     threshold: float) -> list[Detection]:
    """Person boxes in image pixels from an SSD or YOLO output tensor (see OnnxDetector)."""
    H, W = shape[:2]
    out = np.asarray(out, dtype=np.float32)
    if out.ndim == 4 and out.shape[-1] == 7:  # SSD: 1×1×N×7
        rows = out.reshape(-1, 7)
        cls = 1 if person_class is None else person_class
        rows = rows[(rows[:, 1] == cls) & (rows[:, 2] >= threshold)]
        return _nms([(r[3] * W, r[4] * H, r[5] * W, r[6] * H) for r in rows],
                    list(rows[:, 2]), threshold)
    out = out.reshape(out.shape[-2:]) if out.ndim == 3 else out
    if out.ndim != 2:
        raise UsageError(f"detector output of shape {out.shape}: not SSD (N×7) or YOLO")
    cls = 0 if person_class is None else person_class
    v8 = out.shape[0] == 84 if 84 in out.shape or 85 in out.shape else out.shape[0] < out.shape[1]
    if v8:  # YOLOv8 and later: (4+C)×N (C = 80 for COCO)
        rows = out.T
        scores = rows[:, 4 + cls]
    else:  # YOLOv5: N×(5+C)
        rows = out
        scores = rows[:, 4] * rows[:, 5 + cls]
    keep = scores >= threshold
    rows, scores = rows[keep], scores[keep]
    sx, sy = W / size, H / size
    boxes = [((cx - w / 2) * sx, (cy - h / 2) * sy, (cx + w / 2) * sx, (cy + h / 2) * sy)
             for cx, cy, w, h in rows[:, :4]]
    return _nms(boxes, list(scores), threshold)


class OracleDetector(PersonDetector):
    """The simulator's exact boxes of the people in view (``Frame.people``): for tests only,
    never the default; a real camera's frames carry none."""
    name = "oracle"

    def __call__(self, image: np.ndarray, people=None) -> list[Detection]:
        if people is None:
            raise UsageError("the oracle detector needs the simulator's frames")
        return [Detection(tuple(p.box), 1.0) for p in people if p.visible]


# ------------------------------------------------------------------ tracking
LOOK_BINS = (8, 2, 2)  # hue, saturation, value: coarse, for boxes of a few hundred pixels


def appearance(image: np.ndarray, box) -> np.ndarray | None:
    """A person's colours: normalised hue × saturation × value histograms of the torso and
    of the legs, each over the middle half of the box's width (the body, not the corridor
    beside it). None for boxes too small to say, or cut by the picture's edge (where the
    torso and legs are in the box is then not known)."""
    H, W = image.shape[:2]
    x0, y0, x1, y1 = box
    w, h = x1 - x0, y1 - y0
    cx = (x0 + x1) / 2
    xa, xb = int(max(0, cx - w / 4)), int(min(W, cx + w / 4 + 1))
    if w < 6 or h < 16 or xb - xa < 2 or x0 <= 1 or y0 <= 1 or x1 >= W - 1 or y1 >= H - 1:
        return None
    parts = []
    for top, bottom in ((0.2, 0.5), (0.55, 0.85)):  # torso, legs (fractions of the height)
        ya, yb = int(max(0, y0 + top * h)), int(min(H, y0 + bottom * h + 1))
        if yb - ya < 2:
            return None
        hsv = cv2.cvtColor(np.ascontiguousarray(image[ya:yb, xa:xb]), cv2.COLOR_BGR2HSV)
        hist = cv2.calcHist([hsv], [0, 1, 2], None, list(LOOK_BINS), [0, 180, 0, 256, 0, 256])
        parts.append(cv2.normalize(hist, None, 1, 0, cv2.NORM_L1).ravel())
    return np.stack(parts).astype(np.float32)


def look_distance(a: np.ndarray, b: np.ndarray) -> float:
    """0 for the same colours, 1 for none in common (Bhattacharyya, torso and legs averaged).
    Measured on simulated walkers: the same person over 5 s 95 % ≤ 0.56, two people at the
    same moment 95 % ≥ 0.50 and typically 0.7–0.8."""
    return 0.5 * sum(cv2.compareHist(a[i], b[i], cv2.HISTCMP_BHATTACHARYYA) for i in (0, 1))


def iou(a, b) -> float:
    ix = max(0.0, min(a[2], b[2]) - max(a[0], b[0]))
    iy = max(0.0, min(a[3], b[3]) - max(a[1], b[1]))
    inter = ix * iy
    union = (a[2] - a[0]) * (a[3] - a[1]) + (b[2] - b[0]) * (b[3] - b[1]) - inter
    return inter / union if union > 0 else 0.0


@dataclass
class Track:
    id: int
    kf: cv2.KalmanFilter
    t_seen: float
    hits: int = 1
    box: tuple[float, float, float, float] = (0, 0, 0, 0)
    crops: list = field(default_factory=list)  # (t, crop) while ``keep_crops``
    look: np.ndarray | None = None  # colours, averaged over clear sightings
    seen_look: np.ndarray | None = None  # colours at the last clear sighting
    jump: float = 0.0  # how far those were from the average before it
    like_n: int = 0  # clear sightings in a row that looked like the followed person

    def predicted(self) -> tuple[float, float, float, float]:
        cx, cy, w, h = (float(v) for v in self.kf.statePost[:4, 0])
        return cx - w / 2, cy - h / 2, cx + w / 2, cy + h / 2


def _kalman(box, t: float) -> cv2.KalmanFilter:
    """State: centre x, y, width, height and their rates (px, px/s)."""
    kf = cv2.KalmanFilter(8, 4)
    kf.measurementMatrix = np.eye(4, 8, dtype=np.float32)
    kf.processNoiseCov = np.diag([4, 4, 4, 4, 400, 400, 100, 100]).astype(np.float32)
    kf.measurementNoiseCov = np.diag([9, 9, 16, 16]).astype(np.float32)
    kf.errorCovPost = np.diag([10, 10, 10, 10, 1e4, 1e4, 1e4, 1e4]).astype(np.float32)
    x0, y0, x1, y1 = box
    kf.statePost = np.array([[(x0 + x1) / 2], [(y0 + y1) / 2], [x1 - x0], [y1 - y0],
                             [0], [0], [0], [0]], np.float32)
    return kf


def _height(tr) -> float:
    """A track's box height in pixels (0 for none)."""
    return 0.0 if tr is None else tr.box[3] - tr.box[1]


class PersonTracker:
    """Keeps identities of the people in view; ``target`` is the one being followed: the
    nearest confirmed track once any has been seen ``acquire_hits`` times (for ``settle_s``
    after, one 1.5 times as tall replaces it: the person in front of the drone on the floor
    is seen late), kept while it lives and still looks like them; then the confirmed track
    that looks most like them (about as tall as they were last seen, for the first
    ``retarget_any_s``); after ``forget_look_s`` without them, the nearest.

    With the frames given to ``update`` the colours take part (module docstring): a
    detection goes to a track only if it looks like it (``look_gate``), and the target track
    is taken for someone else after ``switched_after`` clear sightings in a row whose colours
    changed at once and do not look like the followed person (a passer-by who took the box
    over).

    The thresholds are distances to the followed person's colours (``look_distance``,
    averaged over their clear sightings), from simulated walks: the same person 90 % ≤ 0.37
    and 99 % ≤ 0.62, someone else 95 % ≥ 0.45 (median 0.6)."""

    def __init__(self, confirm: int = 2, max_age_s: float = 1.0, min_iou: float = 0.2,
                 keep_crops: bool = False, look_gate: float = 0.7, learn_look: float = 0.35,
                 unlike_look: float = 0.45, same_look: float = 0.5, switched_after: int = 3):
        self.confirm, self.max_age_s, self.min_iou = confirm, max_age_s, min_iou
        self.keep_crops = keep_crops
        self.look_gate = look_gate  # a detection this unlike a track is not theirs
        self.learn_look = learn_look  # a sighting this near its track's average teaches the
        # followed person's colours (and this near them re-acquires them whatever the size)
        self.unlike_look = unlike_look  # this far from both counts towards a switch
        self.same_look, self.switched_after = same_look, switched_after
        self.tracks: list[Track] = []
        self._next = 1
        self._t: float | None = None
        self.target_id: int | None = None
        self.target_look: np.ndarray | None = None  # the followed person's colours
        self._target_last: tuple | None = None
        self._target_t = 0.0
        self._unlike = 0  # clear sightings in a row of the target track unlike the target
        self._not_target: dict[int, float] = {}  # tracks found to be someone else → when
        self.not_target_s = 1.5  # s before such a track may be taken for them again
        self.retarget_any_s = 3.0  # s after losing the target when anyone like them will do
        self.forget_look_s = 10.0  # s after losing the target when the nearest will do
        self.acquire_hits = 5  # sightings of the first target (a false alarm rarely lasts)
        self.settle_s = 3.0  # s after the first pick when a nearer person is taken instead
        self.verify_s = 0.5  # s the target track may go without a clear sighting like them
        # before another track that keeps looking like them is taken for them
        self._verified_t = 0.0  # when the target track was last seen clear and like them
        self._first_t: float | None = None

    def update(self, t: float, detections: list[Detection], image: np.ndarray | None = None
               ) -> list[Track]:
        dt = 0.0 if self._t is None else max(0.0, t - self._t)
        self._t = t
        for tr in self.tracks:
            tr.kf.transitionMatrix = np.eye(8, dtype=np.float32) + \
                np.eye(8, 8, 4, dtype=np.float32) * dt
            tr.kf.predict()
            tr.kf.statePost = tr.kf.statePre.copy()
            tr.kf.errorCovPost = tr.kf.errorCovPre.copy()
        # A box that overlaps another shows two people's colours: it is matched on boxes
        # alone and teaches no track its colours.
        clear = [all(iou(d.box, e.box) < 0.05 for e in detections if e is not d)
                 for d in detections]
        looks = [appearance(image, d.box) if image is not None and ok else None
                 for d, ok in zip(detections, clear)]
        pairs = []
        if self.tracks and detections:
            overlap = np.array([[iou(tr.predicted(), d.box) for d in detections]
                                for tr in self.tracks])
            unlike = np.array([[look_distance(tr.look, lk) if tr.look is not None and
                                lk is not None else np.nan for lk in looks]
                               for tr in self.tracks])
            allowed = (overlap >= self.min_iou) & ~(unlike > self.look_gate)
            cost = np.where(allowed, 1.0 - overlap + np.nan_to_num(unlike, nan=0.3), 1e3)
            rows, cols = linear_sum_assignment(cost)
            pairs = [(r, c) for r, c in zip(rows, cols) if allowed[r, c]]
        matched = {c for _, c in pairs}
        for r, c in pairs:
            tr, box = self.tracks[r], detections[c].box
            tr.kf.correct(np.array([[(box[0] + box[2]) / 2], [(box[1] + box[3]) / 2],
                                    [box[2] - box[0]], [box[3] - box[1]]], np.float32))
            tr.t_seen, tr.hits, tr.box = t, tr.hits + 1, box
            tr.seen_look = looks[c]
            if looks[c] is not None:
                tr.jump = 0.0 if tr.look is None else look_distance(tr.look, looks[c])
                if tr.look is None:
                    tr.look = looks[c]
                elif tr.jump <= self.unlike_look:  # a sudden change is not learnt at once
                    tr.look = 0.8 * tr.look + 0.2 * looks[c]
        for c, d in enumerate(detections):
            if c not in matched:
                self.tracks.append(Track(self._next, _kalman(d.box, t), t, 1, d.box,
                                         look=looks[c], seen_look=looks[c]))
                self._next += 1
        self.tracks = [tr for tr in self.tracks if t - tr.t_seen <= self.max_age_s]
        self._not_target = {i: when for i, when in self._not_target.items()
                            if t - when <= self.not_target_s}
        if self.keep_crops and image is not None:
            from .heading import crop_box
            for tr in self.tracks:
                if tr.t_seen == t:
                    tr.crops.append((t, crop_box(image, tr.box)))
        self._choose_target()
        return self.tracks

    def _choose_target(self) -> None:
        live = {tr.id: tr for tr in self.tracks if tr.hits >= self.confirm}
        if self.target_look is not None:
            for c in self.tracks:
                if c.t_seen == self._t and c.seen_look is not None:
                    like = look_distance(self.target_look, c.seen_look) <= self.learn_look
                    c.like_n = c.like_n + 1 if like else 0
        if self._first_t is not None and self._t - self._first_t < self.settle_s:
            # The first pick is provisional: on the floor at take-off the camera sees the
            # person in front of it cut at the top, or not at all, while a stranger further
            # off is whole (lab walk 102: the drone followed a stranger's colours for 14 s).
            near = max(live.values(), key=_height, default=None)
            if near is not None and near.id != self.target_id and \
                    _height(near) > 1.5 * _height(live.get(self.target_id)):
                self.target_id, self._unlike = near.id, 0
                self._forget_look()
        tr = live.get(self.target_id)
        if tr is not None and tr.t_seen == self._t and tr.seen_look is not None:
            if self.target_look is None:
                self.target_look = tr.seen_look
            else:
                # A passer-by taking the box over changes its colours at once, and away from
                # the followed person's; light and view change them slowly, and are learnt.
                d = look_distance(self.target_look, tr.seen_look)
                abrupt = tr.jump > self.unlike_look and d > self.unlike_look
                self._unlike = self._unlike + 1 if abrupt else 0
                if self._unlike >= self.switched_after:  # someone else has this box now
                    self._not_target[tr.id] = self._t
                    self.target_id, tr = None, None
                elif tr.jump <= self.learn_look:
                    self.target_look = 0.9 * self.target_look + 0.1 * tr.seen_look
                if tr is not None and d <= self.same_look:
                    self._verified_t = self._t
        if tr is not None and (self._unlike or self._t - self._verified_t > self.verify_s):
            # Their box may be someone else's now: a passer-by who crossed in front took
            # it over while the two boxes overlapped, which shows no colours (unseen7373
            # walk 1301: the drone turned after the passer-by while the person, seen clear
            # beside them, walked out of the picture). Whoever keeps looking like them is;
            # sooner when this box has begun to look unlike them (unseen9292 walk 1400).
            like = [c for i, c in live.items() if i != tr.id and i not in self._not_target
                    and c.like_n and c.like_n + self._unlike >= self.switched_after]
            if like:
                tr = max(like, key=lambda c: c.like_n)
                self.target_id, self._unlike, self._verified_t = tr.id, 0, self._t
        if tr is not None:
            self._target_last = tr.box
            self._target_t = self._t
            return
        live = {i: c for i, c in live.items() if i not in self._not_target}
        if not live:
            return
        last, lost = self._target_last, self._t - self._target_t
        if last is None:  # the first: the nearest, once someone has been seen a while
            if all(c.hits < self.acquire_hits for c in live.values()):
                return
        elif lost > self.forget_look_s:
            self._forget_look()  # whoever they were, they are gone
        if self.target_look is not None:
            # The followed person again: whoever looks most like them, if anyone does.
            # Later, the light where they are may have changed: a looser match.
            gate = self.same_look + (0.0 if lost <= self.retarget_any_s else 0.1)
            like = {i: look_distance(self.target_look, c.look) for i, c in live.items()
                    if c.look is not None}
            like = {i: d for i, d in like.items() if d <= gate}
            if lost <= self.retarget_any_s and last is not None:
                # About as tall as they were, unless the colours leave no doubt (the last box
                # may have been a passer-by's, or cut by the picture's edge).
                h = last[3] - last[1]
                like = {i: d for i, d in like.items() if d <= self.learn_look or
                        0.6 * h <= _height(live[i]) <= 1.6 * h}
            if not like:
                return
            pick = live[min(like, key=like.get)]
        elif last is None or lost > self.retarget_any_s:
            pick = max(live.values(), key=_height)  # the nearest
        else:
            # The followed person again: about where and about as tall as they were last
            # (a detector's false alarm on a door or a far stranger does not qualify).
            h = last[3] - last[1]
            like = [c for c in live.values() if 0.6 * h <= _height(c) <= 1.6 * h]
            if not like:
                return
            cx, cy = (last[0] + last[2]) / 2, (last[1] + last[3]) / 2
            pick = min(like, key=lambda c: math.hypot((c.box[0] + c.box[2]) / 2 - cx,
                                                      (c.box[1] + c.box[3]) / 2 - cy))
        self.target_id = pick.id
        self._unlike = 0
        self._verified_t = self._t
        self._target_last = pick.box
        self._target_t = self._t
        if last is None:
            self._first_t = self._t

    def _forget_look(self) -> None:
        """Drop the followed person's colours, and every track's count of sightings like
        them: a count made against colours no longer theirs would hand the target back to
        whoever it counted (the take-off re-pick, before the new person is seen clear)."""
        self.target_look = None
        for tr in self.tracks:
            tr.like_n = 0

    @property
    def target(self) -> Track | None:
        return next((tr for tr in self.tracks if tr.id == self.target_id), None)


def range_from_box(box, focal_px: float, image_height: int,
                   person_height: float = PERSON_HEIGHT_M) -> float | None:
    """Metres to a person from their box's height (pinhole camera, standing person); None
    when the box is cut by the top or bottom of the picture (its height says nothing)."""
    x0, y0, x1, y1 = box
    if y0 <= 1 or y1 >= image_height - 1 or y1 - y0 < 4:
        return None
    return focal_px * person_height / (y1 - y0)


def range_from_width(box, focal_px: float) -> float:
    """Metres to a person from their box's width, assuming them facing the camera: for
    boxes the picture cuts (near people fill it from top to bottom). Side-on they are
    narrower, so this reads them further than they are."""
    x0, _, x1, _ = box
    return focal_px * PERSON_WIDTH_M / max(x1 - x0, 1.0)


class PersonPerception:
    """Detector → tracker → heading of the followed person, on one frame: what the follow
    flight runs on its people thread. ``heading``: a HeadingEstimator or None (no
    feed-forward). The oracle detector reads the simulator's boxes from the frame."""

    def __init__(self, detector: PersonDetector, heading, focal_px: float,
                 person_height: float = PERSON_HEIGHT_M):
        self.detector, self.heading = detector, heading
        self.focal_px, self.person_height = focal_px, person_height
        self.tracker = PersonTracker()
        self.name = detector.name + (f"+{heading.name}" if heading else "")

    def __call__(self, frame):
        from ..types import PersonTrack
        from .heading import box_bearing
        image = frame.image
        dets = self.detector(image, frame.people) if isinstance(self.detector, OracleDetector) \
            else self.detector(image)
        dets = merge_duplicates(dets)
        self.tracker.update(frame.t, dets, image)
        tr = self.tracker.target
        if tr is None:
            return None
        seen = tr.t_seen == frame.t
        box = tr.box if seen else tr.predicted()
        heading = self.heading(image, box, self.focal_px) if (self.heading and seen) else None
        rng = range_from_box(box, self.focal_px, image.shape[0], self.person_height)
        # The feet's angle below the axis gives the range on a level camera only: the
        # Crazyflie pitches 5–10° as it speeds up or brakes, which moves the feet by 10–30 px
        # and the range by 2–3× at 3 m. A tight box's height does not care; the feet are
        # offered when there is no height (head cut off) or the boxes are loose (HOG).
        feet = None if box[3] >= image.shape[0] - 1 or (self.detector.tight and rng is not None) \
            else math.atan((box[3] - image.shape[0] / 2) / self.focal_px)
        return PersonTrack(frame.t, tr.id, tuple(float(v) for v in box), seen, rng,
                           box_bearing(box, image.shape[1], self.focal_px), heading,
                           self.name, box[3] >= image.shape[0] - 1, feet,
                           range_from_width(box, self.focal_px) if box[1] <= 1 else None)
