"""Heading data: person crops rendered in the simulated world, each labelled with the person's
walking direction in the thesis's convention, in ordered per-actor sequences (the unlabeled
sequences of the semi-supervised loss), and the loader the trainer uses.

On disk (a user's own labeled crops can be written the same way; leave ``bearing_rad`` 0 and
``box`` empty if the frame is unknown)::

    DIR/crops/000000.jpg …   the person's box plus 10 % on each side, resized to 96×96
    DIR/labels.csv           one row per crop, in sequence order:
        crop,actor,seq,t,map,world_seed,heading_rad,bearing_rad,distance_m,camera_z,
        x0,y0,x1,y1
    DIR/info.json            how the set was made

An empty ``heading_rad`` marks an unlabeled crop (``--from-video`` writes only those: the
tracked people of a recording, for the semi-supervised loss).

``heading_rad`` is the walking direction relative to the camera's optical axis, projected on
the ground (Table 4.1: E = 0 to the image's right, N = π/2 away from the camera, S = −π/2
towards it). ``bearing_rad`` is the angle of the box centre right of that axis: a crop shows
the person as seen along *its* ray, so the network learns ``heading + bearing`` and the
estimator subtracts the bearing of the box it was given (``HeadingEstimator``). Rows with the
same ``actor`` are one simulated person, ``seq`` in time order at 5 frames/s, as the thesis
sampled its videos.

How the crops vary: buildings (the maps given, with the world seed's textures and lights),
bodies and clothes (``Appearance.random``), walks along random corridor routes with their
turns, the camera circling the walker at 1–5 m, 0.4–2 m high, the person anywhere across the
view, pitch and roll of a flying drone, the analog-video artefacts, and other walkers passing
in front (partial occlusion).
"""
from __future__ import annotations

import csv
import json
import math
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np

from ..errors import UsageError
from ..maps import CorridorMap, load_map
from ..perception.heading import CROP, MARGIN, box_bearing, crop_box

FIELDS = ("crop", "actor", "seq", "t", "map", "world_seed", "heading_rad", "bearing_rad",
          "distance_m", "camera_z", "x0", "y0", "x1", "y1")
FPS = 5.0
WALKERS_PER_WORLD = 6
SEQ_FRAMES = 32  # the thesis's unlabeled sequence length on DroLAB


def wrap(a: float) -> float:
    return (a + math.pi) % (2 * math.pi) - math.pi


def camera_heading(walk_rad: float, camera_yaw_rad: float) -> float:
    """The thesis's label from world-frame angles: a person walking the way the camera looks
    is N (π/2); one walking to the camera's right is E (0)."""
    return wrap(walk_rad - camera_yaw_rad + math.pi / 2)


def random_walk(m: CorridorMap, rng: np.random.Generator, legs: int = 8) -> list[tuple]:
    """A walk along the map's corridors from a random place: at each junction a random next
    corridor, preferring not to turn back."""
    ends = {}
    for c in m.corridors:
        a, b = (tuple(map(float, c.ends[0])), tuple(map(float, c.ends[1])))
        ends.setdefault(a, []).append(b)
        ends.setdefault(b, []).append(a)
    nodes = list(ends)
    here = nodes[int(rng.integers(len(nodes)))]
    path, previous = [here], None
    for _ in range(legs):
        options = [n for n in ends[here] if n != previous] or ends[here]
        previous, here = here, options[int(rng.integers(len(options)))]
        path.append(here)
    return path


def walking_world(m: CorridorMap, world_seed: int, rng: np.random.Generator, obstacles=()):
    """A MapWorld of ``m`` with WALKERS_PER_WORLD people on random routes at 0.6–1.5 m/s (and
    ``obstacles``, boxes in its corridors)."""
    from ..sim.world import MapWorld
    people = [(random_walk(m, rng), float(rng.uniform(0.6, 1.5)))
              for _ in range(WALKERS_PER_WORLD)]
    return MapWorld(m, world_seed, people=people, obstacles=list(obstacles))


@dataclass
class _Orbit:
    """Where the camera is relative to its walker: slowly varying polar offset."""
    distance: float
    angle: float  # rad, from the walker's heading (0: in front, π: behind)
    height: float
    bearing: float  # rad, where in the view the walker is (right of the axis)

    def step(self, rng) -> None:
        self.distance = float(np.clip(self.distance + rng.normal(0, 0.25), 1.4, 5.0))
        self.angle = wrap(self.angle + rng.normal(0, 0.3))
        self.height = float(np.clip(self.height + rng.normal(0, 0.08), 0.4, 2.0))
        self.bearing = float(np.clip(self.bearing + rng.normal(0, 0.08), -0.6, 0.6))


def _bin(alpha: float) -> int:
    """One of 8 compass bins (E = 0, NE = 1, … counter-clockwise)."""
    return int(round(alpha / (math.pi / 4))) % 8


def generate(out: Path, maps: list[str], crops: int, seed: int, progress=None,
             seq_frames: int = SEQ_FRAMES, balance: bool = True) -> int:
    """Render ``crops`` labelled crops into ``out`` (resumable: existing rows are kept and
    actors continue their numbering). Returns the number of crops in the set.

    ``balance`` flattens the histogram of the angle the crops show (the 8 compass bins of the
    heading relative to the ray): each walker's camera starts where the rarest bin is seen,
    and a frame whose bin is already over-full is skipped before it is rendered. Corridors
    otherwise give mostly front and back views (E and W were 5 % each) and a network then
    never learns left from right. ``balance=False`` keeps the views a corridor gives (test
    sets that should look like flying)."""
    from ..sim.camera import Artefacts

    out.mkdir(parents=True, exist_ok=True)
    (out / "crops").mkdir(exist_ok=True)
    labels = out / "labels.csv"
    rows = read_rows(out) if labels.exists() else []
    done = len(rows)
    actor = (rows[-1].actor + 1) if rows else 0
    loaded = [load_map(p) for p in maps]
    rng = np.random.default_rng([seed, done, 17])
    shown = np.zeros(8)
    for r in rows:
        if not math.isnan(r.heading):
            shown[_bin(r.heading + r.bearing)] += 1
    new_file = not labels.exists()
    with labels.open("a", newline="") as fh:
        writer = csv.writer(fh)
        if new_file:
            writer.writerow(FIELDS)
        while done < crops:
            mi, wseed = int(rng.integers(len(loaded))), int(seed * 100_000 + actor)
            m, world = loaded[mi], walking_world(loaded[mi], wseed, rng)
            cam = world.camera
            try:
                for who in range(WALKERS_PER_WORLD):
                    if done >= crops:
                        break
                    artefacts = Artefacts(noise=float(rng.uniform(0, 10)),
                                          blur=float(rng.uniform(0, 1.2)),
                                          colour_shift=float(rng.uniform(0, 10)),
                                          chroma_offset=int(rng.integers(0, 3)), dropout=0.0)
                    orbit = _Orbit(float(rng.uniform(1.5, 4.0)), float(rng.uniform(-math.pi, math.pi)),
                                   float(rng.uniform(0.5, 1.8)), float(rng.uniform(-0.5, 0.5)))
                    if balance:  # start where the rarest view is seen (angle = −α − π/2)
                        want = int(rng.choice(np.flatnonzero(shown == shown.min())))
                        alpha = want * math.pi / 4 + float(rng.uniform(-math.pi / 8, math.pi / 8))
                        orbit.angle = wrap(-alpha - math.pi / 2)
                    t0 = float(rng.uniform(0, 120))
                    k = 0
                    for n in range(seq_frames * 3):  # frames where the camera cannot stand are skipped
                        if k >= seq_frames or done >= crops:
                            break
                        orbit.step(rng)
                        t = t0 + n / FPS
                        world.advance_to(t)
                        px, py, walk = world.people_states()[who]
                        view = None
                        for shrink in (1.0, 0.75, 0.55, 0.4):
                            d = max(1.4, orbit.distance * shrink)
                            cx = px + d * math.cos(walk + orbit.angle)
                            cy = py + d * math.sin(walk + orbit.angle)
                            if m.is_free(cx, cy, margin=0.15):
                                view = (cx, cy)
                                break
                        if view is None:
                            continue
                        cx, cy = view
                        to_person = math.atan2(py - cy, px - cx)
                        yaw = math.degrees(to_person + orbit.bearing)
                        pitch, roll = float(rng.normal(0, 4)), float(rng.normal(0, 3))
                        z = min(orbit.height, m.ceiling - 0.3)
                        seen = [v for v in world.person_views(cx, cy, z, yaw, pitch, roll)
                                if v.index == who]
                        if not seen or not seen[0].visible:
                            continue
                        v = seen[0]
                        bw, bh = v.box[2] - v.box[0], v.box[3] - v.box[1]
                        if bh < 24 or bw < 8:
                            continue  # too small or cut to a sliver by the edge
                        if (v.box[1] <= 0.5 or v.box[3] >= cam.height - 0.5) and rng.random() < 0.8:
                            continue  # mostly whole people: cut at the top or bottom only now and then
                        label = camera_heading(walk, math.radians(yaw))
                        bearing = box_bearing(v.box, cam.width, cam.focal_px)
                        b = _bin(label + bearing)
                        if balance and shown[b] > 1.2 * shown.min() + 24:
                            continue  # this view is over-full: skip it before rendering
                        rgb = world.render(cx, cy, z, yaw, pitch, roll)
                        image = artefacts.apply(cv2.cvtColor(rgb, cv2.COLOR_RGB2BGR), rng)
                        # Boxes as detectors give them: a little off, a little loose or tight.
                        jitter = rng.normal(0, 0.04, 4) * np.array([bw, bh, bw, bh])
                        box = tuple(float(b) for b in np.asarray(v.box) + jitter)
                        bearing = box_bearing(box, cam.width, cam.focal_px)
                        shown[b] += 1
                        name = f"{done:06d}.jpg"
                        cv2.imwrite(str(out / "crops" / name), crop_box(image, box),
                                    [cv2.IMWRITE_JPEG_QUALITY, 92])
                        writer.writerow([name, actor, k, f"{t:.2f}", Path(maps[mi]).stem, wseed,
                                         f"{label:.5f}", f"{bearing:.5f}", f"{v.distance:.3f}",
                                         f"{z:.3f}", *(f"{b:.1f}" for b in box)])
                        k += 1
                        done += 1
                        if progress:
                            progress(1)
                    actor += 1
                    fh.flush()
            finally:
                world.close()
    info = {"crops": done, "actors": actor, "maps": maps, "seed": seed, "fields": FIELDS,
            "crop_px": CROP, "margin": MARGIN, "fps": FPS}
    (out / "info.json").write_text(json.dumps(info, indent=1))
    return done


@dataclass
class Row:
    crop: str
    actor: int
    seq: int
    t: float
    map: str
    world_seed: int
    heading: float
    bearing: float
    distance: float
    camera_z: float


def read_rows(data: Path) -> list[Row]:
    from . import read_labels
    return read_labels(data, "heading", ("crop", "actor", "seq", "heading_rad"), lambda r: Row(
        r["crop"], int(r["actor"]), int(r["seq"]), float(r.get("t") or 0), r.get("map") or "",
        int(r.get("world_seed") or 0),
        float(r["heading_rad"]) if r["heading_rad"] else math.nan,  # empty: unlabeled
        float(r.get("bearing_rad") or 0), float(r.get("distance_m") or 0),
        float(r.get("camera_z") or 0)))


class HeadingCrops:
    """All crops of one or more sets in memory (uint8 BGR, 96×96), with ``target`` (the angle
    the crop shows: heading + bearing), ``heading``, ``bearing`` and ``actor`` arrays, and the
    per-actor sequences (index arrays in time order)."""

    def __init__(self, data):
        roots = [Path(d) for d in (data if isinstance(data, (list, tuple)) else [data])]
        self.rows: list[Row] = []
        images = []
        for n, root in enumerate(roots):
            for r in read_rows(root):
                img = cv2.imread(str(root / "crops" / r.crop), cv2.IMREAD_COLOR)
                if img is None:
                    raise UsageError(f"{root / 'crops' / r.crop}: missing or unreadable crop")
                if img.shape[:2] != (CROP, CROP):
                    img = cv2.resize(img, (CROP, CROP), interpolation=cv2.INTER_AREA)
                r.actor += n * 1_000_000  # several sets: actors kept apart
                self.rows.append(r)
                images.append(img)
        if not self.rows:
            raise UsageError(f"{roots[0]}: the set holds no crops")
        self.images = np.stack(images)
        self.heading = np.array([r.heading for r in self.rows])
        self.bearing = np.array([r.bearing for r in self.rows])
        self.target = np.angle(np.exp(1j * (self.heading + self.bearing)))
        self.actor = np.array([r.actor for r in self.rows])
        order = {}
        for i, r in enumerate(self.rows):
            order.setdefault(r.actor, []).append((r.seq, i))
        self.sequences = [np.array([i for _, i in sorted(v)]) for v in order.values()]

    def __len__(self) -> int:
        return len(self.rows)


def from_video(out: Path, video: str, fps: float = FPS, progress=None, min_track: int = 8,
               detector=None) -> int:
    """Unlabeled per-person sequences from a recording: every 1/``fps`` s a frame, people
    found by ``detector`` (a ``perception.people`` detector; the shipped learned one by
    default, as ``follow`` uses) and kept apart by the tracker; each track of at least
    ``min_track`` crops becomes one actor. Returns the number of crops written."""
    from ..perception.people import PersonTracker, make_detector
    if Path(video).is_dir():  # a flight kept by `fly/follow --record DIR`
        video = str(Path(video) / "video.avi")
    cap = cv2.VideoCapture(video)
    if not cap.isOpened():
        raise UsageError(f"{video}: OpenCV cannot open this video (missing file or codec)")
    src_fps = cap.get(cv2.CAP_PROP_FPS) or 30.0
    step = max(1, int(round(src_fps / fps)))
    detector = detector or make_detector("people")
    tracker = PersonTracker(keep_crops=True)
    finished: list = []
    k = 0
    while True:
        ok, frame = cap.read()
        if not ok:
            break
        if k % step == 0:
            before = {tr.id: tr for tr in tracker.tracks}
            tracker.update(k / src_fps, detector(frame), frame)
            alive = {tr.id for tr in tracker.tracks}
            finished += [tr for i, tr in before.items() if i not in alive]
            if progress:
                progress(1)
        k += 1
    cap.release()
    finished += tracker.tracks
    out.mkdir(parents=True, exist_ok=True)
    (out / "crops").mkdir(exist_ok=True)
    labels = out / "labels.csv"
    rows = read_rows(out) if labels.exists() else []
    done, actor = len(rows), (rows[-1].actor + 1) if rows else 0
    written = 0
    with labels.open("a", newline="") as fh:
        writer = csv.writer(fh)
        if not rows:
            writer.writerow(FIELDS)
        for tr in finished:
            if len(tr.crops) < min_track:
                continue
            for seq, (t, crop) in enumerate(tr.crops):
                name = f"{done:06d}.jpg"
                cv2.imwrite(str(out / "crops" / name), crop, [cv2.IMWRITE_JPEG_QUALITY, 92])
                writer.writerow([name, actor, seq, f"{t:.2f}", Path(video).name, 0, "", "0",
                                 "", "", "", "", "", ""])
                done += 1
                written += 1
            actor += 1
    return written
