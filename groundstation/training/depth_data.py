"""Obstacle-distance data: frames rendered along randomized flights in the simulated world,
each with the three window labels, and the loader the trainers use.

On disk (a user's own recordings can be written the same way)::

    DIR/frames/000000.jpg …        the camera frames, 256×160 (any size is resized on load)
    DIR/labels.csv                 one row per frame, in flight order:
        frame,flight,seq,t,map,world_seed,x,y,z,yaw,left,centre,right[,col0,…,col7]
    DIR/info.json                  how the set was made (command, maps, seed, counts)

``left, centre, right`` are metres to the nearest surface along horizontal rays through each
window's pixel columns (empty: not known — training and scoring leave that window out), at the camera's height and 3 cm above and below the drone's centre
(``MapWorld.window_distances``: what the drone's body would meet; sets made before
2026-12-18's twenty-first session have the camera's row only). Rows with the same ``flight`` are
consecutive frames of one flight at ``seq`` order (the two-stream model needs the previous one).
``col0 … col7`` (optional; sets rendered since 2026-12-24's fiftieth session have them) are the
same distance through each eighth of the picture's width, left to right
(``MapWorld.column_distances``): the windows are their minima over columns 0–3, 2–5 and 4–7.
``train depth --column-weight`` teaches them as an auxiliary target.

:func:`from_recordings` writes flights kept with ``fly/follow --record`` in this format: a dry
run's frames with the simulator's exact labels, a real flight's with its Multi-ranger's front
range as the centre window's label (the side windows unknown).
"""
from __future__ import annotations

import csv
import json
import math
import os
import shutil
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np

from ..errors import UsageError
from ..maps import CorridorMap, Obstacle, load_map
from ..perception.windows import COLUMNS, windows_of

FIELDS = ("frame", "flight", "seq", "t", "map", "world_seed", "x", "y", "z", "yaw", "left",
          "centre", "right")
COLUMN_FIELDS = tuple(f"col{i}" for i in range(COLUMNS))
FRAMES_PER_FLIGHT = 16
FPS = 15.0


@dataclass
class Row:
    frame: str
    flight: int
    seq: int
    t: float
    map: str
    world_seed: int
    x: float
    y: float
    z: float
    yaw: float
    left: float
    centre: float
    right: float
    columns: tuple = (math.nan,) * COLUMNS  # per-column distances where the set has them


def random_obstacles(m: CorridorMap, rng: np.random.Generator, n: int, corridors=None,
                     keep_clear: tuple = (), clear_m: float = 1.2,
                     gap_m: float = 0.7) -> list[Obstacle]:
    """Boxes in the corridors (``corridors``: a subset; axis-aligned ones only, as boxes are),
    each leaving a gap of at least ``gap_m`` on one side, none within ``clear_m`` of a point
    of ``keep_clear`` (where the drone takes off, turns and lands) or within 0.8 m of
    another box."""
    straight = [c for c in (corridors or m.corridors)
                if min(abs(c.ends[0][0] - c.ends[1][0]), abs(c.ends[0][1] - c.ends[1][1])) < 0.05
                and c.width - gap_m >= 0.3]
    out = []
    for _ in range(n * 10 if straight else 0):
        if len(out) >= n:
            break
        c = straight[int(rng.integers(len(straight)))]
        (x0, y0), (x1, y1) = c.ends
        length = math.dist(c.ends[0], c.ends[1])
        across = float(rng.uniform(0.25, min(0.9, c.width - gap_m - 0.05)))
        along = float(rng.uniform(0.25, 0.9))
        if length < along + 0.5:
            continue
        u = rng.uniform((along / 2 + 0.25) / length, 1 - (along / 2 + 0.25) / length)
        # the box's near side this far from one wall; the far gap is then at least gap_m
        side = float(rng.uniform(0.0, c.width - across - gap_m))
        off = (-c.width / 2 + side + across / 2) * (1 if rng.random() < 0.5 else -1)
        ux, uy = (x1 - x0) / length, (y1 - y0) / length
        cx, cy = x0 + u * (x1 - x0) - uy * off, y0 + u * (y1 - y0) + ux * off
        hx, hy = (along / 2, across / 2) if abs(ux) > abs(uy) else (across / 2, along / 2)
        if any(math.dist((cx, cy), q) < clear_m + max(hx, hy) for q in keep_clear):
            continue
        if any(abs(cx - (b.min[0] + b.max[0]) / 2) < hx + (b.max[0] - b.min[0]) / 2 + 0.8 and
               abs(cy - (b.min[1] + b.max[1]) / 2) < hy + (b.max[1] - b.min[1]) / 2 + 0.8
               for b in [*out, *m.obstacles]):
            continue  # two boxes side by side could close the gap
        out.append(Obstacle((cx - hx, cy - hy), (cx + hx, cy + hy),
                            float(rng.uniform(0.5, 2.0))))
    return out


def free_pose(m, world, rng) -> tuple[float, float, float, float]:
    """A random pose in free space, at least 0.15 m from anything, heading mostly along a
    corridor, sometimes straight at a wall or obstacle from close by."""
    for _ in range(200):
        c = m.corridors[int(rng.integers(len(m.corridors)))]
        (x0, y0), (x1, y1) = c.ends
        u = rng.uniform(-0.1, 1.1)
        half = c.width / 2 - 0.15
        length = math.dist(c.ends[0], c.ends[1])
        nx, ny = -(y1 - y0) / length, (x1 - x0) / length
        off = rng.uniform(-half, half)
        x, y = x0 + u * (x1 - x0) + nx * off, y0 + u * (y1 - y0) + ny * off
        z = float(rng.uniform(0.5, min(1.8, m.ceiling - 0.4)))
        if not m.is_free(x, y, margin=0.15) or world.collision(x, y, z):
            continue
        along = math.degrees(math.atan2(y1 - y0, x1 - x0)) + (180.0 if rng.random() < 0.5 else 0)
        yaw = along + rng.normal(0, 25) if rng.random() < 0.7 else rng.uniform(-180, 180)
        if rng.random() < 0.3:  # close up to whatever is ahead: the danger class needs frames
            ahead = world.window_distances(x, y, z, yaw)[1]
            if math.isfinite(ahead) and ahead > 0.8:
                step = ahead - rng.uniform(0.15, 0.7)
                cx = x + step * math.cos(math.radians(yaw))
                cy = y + step * math.sin(math.radians(yaw))
                if m.is_free(cx, cy, margin=0.12) and not world.collision(cx, cy, z):
                    x, y = cx, cy
        return x, y, z, float(yaw)
    raise UsageError(f"{m.source}: found no free place to put the camera")


def _facing_person_pose(m, world, rng) -> tuple[float, float, float, float] | None:
    """A pose 0.1–1.4 m from a person's body (its centre 0.35–1.65 m away), seen from any
    side, the person anywhere up to 50° off the camera's axis (just out of view, too); None if
    nobody is in the world. Walkers who wait for the drone stand like this beside it, and
    NSIDORA read them 0.1–0.4 m away as 1.0–2.0 m, at the window's edge (eval missions seed
    0 mission 1, seed 1 mission 10: both flown into)."""
    people = world.people_states()
    for _ in range(50 if people else 0):
        px, py, _ = people[int(rng.integers(len(people)))]
        d, around = float(rng.uniform(0.35, 1.65)), float(rng.uniform(-math.pi, math.pi))
        x, y = px + d * math.cos(around), py + d * math.sin(around)
        z = float(rng.uniform(0.5, min(1.8, m.ceiling - 0.4)))
        if m.is_free(x, y, margin=0.1) and not world.collision(x, y, z):
            return x, y, z, math.degrees(math.atan2(py - y, px - x)) + float(rng.uniform(-50, 50))
    return None


def facing_box_pose(m, world, rng, level: float = 0.0) -> tuple[float, float, float, float] | None:
    """A pose 0.08–1.4 m in front of one face of a box, facing it (± 20°), shifted along the
    face so that the box fills one, two or all three windows; None if the world has no box
    with free space in front of it. The flights in which boxes were hit began here: from
    ordinary poses a box face fills the view too rarely to be learnt. With probability
    ``level`` the drone is 3 cm under to 7 cm over the box's top: its body meets a box whose
    top the camera's own row passes over, and a box 4 cm under it is clear."""
    boxes = world.obstacles
    for _ in range(100 if boxes else 0):
        b = boxes[int(rng.integers(len(boxes)))]
        nx, ny = [(-1, 0), (1, 0), (0, -1), (0, 1)][int(rng.integers(4))]
        hx, hy = (b.max[0] - b.min[0]) / 2, (b.max[1] - b.min[1]) / 2
        half_face = hy if nx else hx
        d = float(rng.uniform(0.08, 1.4))
        lateral = float(rng.uniform(-half_face - 0.35, half_face + 0.35))
        x = (b.min[0] + b.max[0]) / 2 + nx * (hx + d) - ny * lateral
        y = (b.min[1] + b.max[1]) / 2 + ny * (hy + d) + nx * lateral
        z = float(rng.uniform(0.5, min(1.8, m.ceiling - 0.4)))
        if level and rng.random() < level:
            z = b.height + float(rng.uniform(-0.03, 0.07))
        if m.is_free(x, y, margin=0.1) and not world.collision(x, y, z):
            return x, y, z, math.degrees(math.atan2(-ny, -nx)) + float(rng.normal(0, 20))
    return None


def generate(out: Path, maps: list[str], frames: int, seed: int, progress=None,
             world_seeds_per_map: int = 8, clutter: bool = True,
             frames_per_flight: int = FRAMES_PER_FLIGHT, facing_boxes: float = 0.0,
             level_boxes: float = 0.0, facing_people: float = 0.0, slide: float = 0.0) -> int:
    """Render ``frames`` frames into ``out`` (resumable: existing rows are kept and the count
    continues), ``frames_per_flight`` consecutive frames a flight; the building and its look
    change every ``4 × FRAMES_PER_FLIGHT`` frames or 4 flights, whichever is more (building a
    world costs about 20 frames' rendering). ``clutter=False`` leaves out random obstacles
    and people (the map's own obstacles stay), so a frame's world is rebuilt from its map and
    world seed alone. ``facing_boxes``: the fraction of flights that start close in front of a
    box (see ``facing_box_pose``); with it, each building gets 2–5 boxes instead of 0–3.
    ``level_boxes``: the fraction of those with the camera near the box's top, where the
    labels (rays over the drone's body height) say near or clear by a few centimetres.
    ``facing_people``: the fraction of flights that start 0.1–1.4 m from a person, anywhere
    across the view (see ``_facing_person_pose``). ``slide`` (m/s): each flight also
    drifts sideways at a speed drawn from ±``slide``, as the drone does when it sidesteps an
    obstacle (0: along the heading only, as every set before the fifty-fourth session).
    Returns the number of frames in the set."""
    from ..sim.camera import Artefacts
    from ..sim.world import MapWorld

    out.mkdir(parents=True, exist_ok=True)
    (out / "frames").mkdir(exist_ok=True)
    labels = out / "labels.csv"
    rows = read_rows(out) if labels.exists() else []
    done = len(rows)
    flight = (rows[-1].flight + 1) if rows else 0
    loaded = [load_map(p) for p in maps]
    rng = np.random.default_rng([seed, done])
    per_world = max(4, 4 * FRAMES_PER_FLIGHT // frames_per_flight)
    new_file = not labels.exists()
    with_columns = new_file or _has_columns(labels)  # an older set resumes in its own format
    with labels.open("a", newline="") as fh:
        writer = csv.writer(fh)
        if new_file:
            writer.writerow(FIELDS + COLUMN_FIELDS)
        world = None
        while done < frames:
            if world is None or flight % per_world == 0:  # a new building every few flights
                if world is not None:
                    world.close()
                mi = int(rng.integers(len(loaded)))
                m = loaded[mi]
                wseed = int(seed * 1000 + rng.integers(world_seeds_per_map * 1000))
                n_boxes = int(rng.integers(2, 6) if facing_boxes else rng.integers(0, 4))
                obstacles = random_obstacles(m, rng, n_boxes) if clutter else []
                people = [(p.path, p.speed) for p in m.people] + [
                    ([tuple(c.ends[0]), tuple(c.ends[1])], float(rng.uniform(0.6, 1.4)))
                    for c in rng.choice(m.corridors, int(rng.integers(0, 3)))] if clutter else []
                world = MapWorld(m, wseed, obstacles=obstacles, people=people)
                map_name = Path(maps[mi]).stem
            artefacts = Artefacts(noise=float(rng.uniform(0, 10)), blur=float(rng.uniform(0, 1.2)),
                                  colour_shift=float(rng.uniform(0, 10)),
                                  chroma_offset=int(rng.integers(0, 3)), dropout=0.02)
            pose, t0 = None, None
            if facing_people and rng.random() < facing_people:
                t0 = float(rng.uniform(0, 60))
                world.advance_to(t0)  # the people where they will be in the first frame
                pose = _facing_person_pose(m, world, rng)
            elif facing_boxes and rng.random() < facing_boxes:
                pose = facing_box_pose(m, world, rng, level_boxes)
            x, y, z, yaw = pose or free_pose(m, world, rng)
            speed, yaw_rate = rng.uniform(0.0, 0.8), rng.normal(0, 30)
            sideways = float(rng.uniform(-slide, slide)) if slide else 0.0  # older sets' draws kept
            drawn = float(rng.uniform(0, 60))  # drawn anyway: sets made without people
            t0 = drawn if t0 is None else t0      # facing keep their random stream
            for k in range(min(frames_per_flight, frames - done)):
                t = t0 + k / FPS
                world.advance_to(t)
                if world.collision(x, y, z):
                    break
                image = cv2.cvtColor(world.render(x, y, z, yaw), cv2.COLOR_RGB2BGR)
                image = artefacts.apply(image, rng)
                columns = world.column_distances(x, y, z, yaw)
                left, centre, right = windows_of(columns)
                name = f"{done:06d}.jpg"
                cv2.imwrite(str(out / "frames" / name), image, [cv2.IMWRITE_JPEG_QUALITY, 92])
                writer.writerow([name, flight, k, f"{t:.3f}", map_name, wseed, f"{x:.3f}",
                                 f"{y:.3f}", f"{z:.3f}", f"{yaw:.2f}", f"{min(left, 99):.3f}",
                                 f"{min(centre, 99):.3f}", f"{min(right, 99):.3f}",
                                 *([f"{min(c, 99):.3f}" for c in columns] if with_columns
                                   else [])])
                done += 1
                if progress:
                    progress(1)
                c, s_ = math.cos(math.radians(yaw)), math.sin(math.radians(yaw))
                nx = x + speed / FPS * c - sideways / FPS * s_  # as before when not sliding
                ny = y + speed / FPS * s_ + sideways / FPS * c
                if not m.is_free(nx, ny, margin=0.12):
                    speed = sideways = 0.0
                else:
                    x, y = nx, ny
                yaw += yaw_rate / FPS
            fh.flush()
            flight += 1
        if world is not None:
            world.close()
    info = {"frames": done, "maps": maps, "seed": seed,
            "fields": FIELDS + (COLUMN_FIELDS if with_columns else ()),
            "flight_frames": frames_per_flight, "facing_boxes": facing_boxes,
            "level_boxes": level_boxes, "facing_people": facing_people, "slide": slide,
            "labels": "body band"}
    (out / "info.json").write_text(json.dumps(info, indent=1))
    return done


def _label(text: str) -> float:
    """A window's label: metres, or NaN where it is not known (an empty field)."""
    return float(text) if text.strip() else math.nan


def _has_columns(labels: Path) -> bool:
    with labels.open(newline="") as fh:
        return set(COLUMN_FIELDS) <= set(next(csv.reader(fh), []))


def read_rows(data: Path) -> list[Row]:
    from . import read_labels
    return read_labels(data, "depth", FIELDS, lambda r: Row(
        r["frame"], int(r["flight"]), int(r["seq"]), float(r["t"]), r["map"],
        int(r["world_seed"]), float(r["x"]), float(r["y"]), float(r["z"]), float(r["yaw"]),
        _label(r["left"]), _label(r["centre"]), _label(r["right"]),
        tuple(_label(r.get(f) or "") for f in COLUMN_FIELDS)))


FRONT_WITHIN_S = 0.06  # a Multi-ranger range labels a frame this near it in time (20 Hz log)
RECORDED_FLIGHT_S = 10.0  # a recording is cut into flights this long: every 10th validates


def from_recordings(out: Path, recordings, progress=None, every: int = 1,
                    nearer_than: float | None = None) -> int:
    """Frames of flights recorded with ``--record`` (folders, in order) as a depth set in
    ``out`` (a new or empty folder): each recording cut into flights of 10 s (so that one
    recording has a validation split: every 10th flight), each frame with the window
    labels it has — the simulator's exact ones (dry runs), else the Multi-ranger's front range
    as the centre's (its ToF cone, ~27°, is narrower than the centre window's 45°: a stand-in,
    not the same label) — and the position estimate at the frame's time. Frames with no label
    are left out, and so are frames on the floor (before take-off, after landing: the
    network reads only in the air); recordings with none at all are an error. ``every``: keep every n-th frame
    (consecutive frames at 15–30 frames/s are near-duplicates). ``nearer_than``: keep only
    frames whose centre window is labelled nearer than this (metres): where the flight
    decides (the flight's zones follow the centre distance: a box, a wall or a person ahead),
    not the long runs of open corridor that make most of a flight (in corridors 1.2–3 m wide
    a side window reads a wall within 1 m in half the frames). Returns the frames written."""
    from .. import recorder
    if out.exists() and (not out.is_dir() or any(out.iterdir())):
        raise UsageError(f"--out {out}: not an empty folder; name a new one")
    loaded = [(Path(r), recorder.load(r)) for r in recordings]  # every folder checked first
    for path, rec in loaded:
        if not (path / recorder.VIDEO).exists():
            raise UsageError(f"{path}: no {recorder.VIDEO}; the recording kept no frames")
    made = not out.exists()
    (out / "frames").mkdir(parents=True)
    done, skipped, floor, far = 0, 0, 0, 0
    with (out / "labels.csv").open("w", newline="") as fh:
        writer = csv.writer(fh)
        writer.writerow(FIELDS)
        for n, (path, rec) in enumerate(loaded):
            pose = np.array([[float(r[k]) for k in ("t", "x", "y", "z", "yaw")]
                             for r in rec["pose"]]) if rec["pose"] else np.zeros((0, 5))
            if len(pose):
                pose[:, 4] = np.degrees(np.unwrap(np.radians(pose[:, 4])))
            front = np.array([(float(r["t"]), float(r["front"]) if r["front"] else math.nan)
                              for r in rec["ranges"]]).reshape(-1, 2)
            info = rec["info"]
            cap = cv2.VideoCapture(str(path / recorder.VIDEO))
            t_first = float(rec["frames"][0]["t"]) if rec["frames"] else 0.0
            for row in rec["frames"]:
                ok, image = cap.read()
                if not ok:
                    break  # a recording cut short: its video may end before its table
                if int(row["i"]) % every:
                    continue
                t = float(row["t"])
                x, y, z, yaw = (float(np.interp(t, pose[:, 0], pose[:, c])) if len(pose)
                                else math.nan for c in range(1, 5))
                if not z > recorder.AIRBORNE_Z:  # not known (no pose) counts as on the floor
                    floor += 1
                    continue
                labels = [_label(row.get(f"truth_{w}", "")) for w in ("left", "centre", "right")]
                if all(map(math.isnan, labels)) and len(front):
                    j = int(np.argmin(np.abs(front[:, 0] - t)))
                    if abs(front[j, 0] - t) <= FRONT_WITHIN_S:
                        labels[1] = front[j, 1]
                if all(map(math.isnan, labels)):
                    skipped += 1
                    continue
                if nearer_than is not None and not labels[1] < nearer_than:
                    far += 1
                    continue
                if image.shape[:2] != (160, 256):
                    image = cv2.resize(image, (256, 160), interpolation=cv2.INTER_AREA)
                name = f"{done:06d}.jpg"
                cv2.imwrite(str(out / "frames" / name), image, [cv2.IMWRITE_JPEG_QUALITY, 92])
                flight = n * 1000 + int((t - t_first) // RECORDED_FLIGHT_S)
                writer.writerow([name, flight, int(row["i"]), f"{t:.3f}",
                                 Path(str(info.get("map") or "recording")).stem,
                                 info.get("seed") if info.get("seed") is not None else -1,
                                 f"{x:.3f}", f"{y:.3f}", f"{z:.3f}", f"{yaw:.2f}",
                                 *("" if math.isnan(v) else f"{min(v, 99):.3f}" for v in labels)])
                done += 1
                if progress:
                    progress(1)
            cap.release()
    if not done:
        if made:
            shutil.rmtree(out)
        else:
            shutil.rmtree(out / "frames")
            (out / "labels.csv").unlink()
        which = ', '.join(str(p) for p, _ in loaded)
        if far:
            raise UsageError(f"no frame of {which} has its centre window labelled nearer than "
                             f"{nearer_than:g} m: raise --nearer-than, or leave it out")
        raise UsageError(f"no frame of {which} has a label: a dry run's frames carry the "
                         f"simulator's, a real flight needs a Multi-ranger deck in range (its "
                         f"front range labels the centre)")
    (out / "info.json").write_text(json.dumps({
        "frames": done, "recordings": [str(p) for p, _ in loaded], "fields": FIELDS,
        "unlabeled_frames_left_out": skipped, "floor_frames_left_out": floor,
        "far_frames_left_out": far, "nearer_than_m": nearer_than,
        "labels": "the simulator's (dry runs); a Multi-ranger's front range as the centre's"},
        indent=1))
    return done


class DepthFrames:
    """Frames and labels of a data set, with the previous frame of each flight at hand.
    ``split``: "train" or "val" (every 10th flight; the last flight of a set with fewer than
    ten) or "all"."""

    def __init__(self, data, split: str = "all"):
        roots = [Path(d) for d in (data if isinstance(data, (list, tuple)) else [data])]
        rows, self._roots = [], []
        for n, root in enumerate(roots):  # several sets: flights renumbered apart
            for r in read_rows(root):
                r.flight += n * 1_000_000
                rows.append(r)
                self._roots.append(root)
        self.root = roots[0]
        flights = {r.flight for r in rows}
        val = {f for f in flights if f % 10 == 9} or ({max(flights)} if len(flights) > 1
                                                      else set())
        keep = [i for i, r in enumerate(rows) if split == "all" or
                (r.flight in val) == (split == "val")]
        self.rows = [rows[i] for i in keep]
        self._roots = [self._roots[i] for i in keep]
        rows = self.rows
        self._index = {(r.flight, r.seq): i for i, r in enumerate(rows)}
        self.labels = np.array([[r.left, r.centre, r.right] for r in rows], dtype=np.float32)
        self.columns = np.array([r.columns for r in rows], dtype=np.float32).reshape(-1, COLUMNS)

    def __len__(self) -> int:
        return len(self.rows)

    def keep_first(self, n: int) -> None:
        """Only the first ``n`` frames (smoke runs); what goes with each frame is cut alike."""
        self.rows, self._roots = self.rows[:n], self._roots[:n]
        self.labels, self.columns = self.labels[:n], self.columns[:n]

    def image(self, i: int) -> np.ndarray:
        path = self._roots[i] / "frames" / self.rows[i].frame
        img = cv2.imread(str(path), cv2.IMREAD_COLOR)
        if img is None:
            raise UsageError(f"{path}: missing or unreadable frame")
        if img.shape[:2] != (160, 256):
            img = cv2.resize(img, (256, 160), interpolation=cv2.INTER_AREA)
        return img

    def previous(self, i: int) -> int:
        """Index of the frame before ``i`` in its flight (itself for the first)."""
        r = self.rows[i]
        return self._index.get((r.flight, r.seq - 1), i)

    def motion(self, i: int) -> np.ndarray:
        """The camera's motion from the previous frame to ``i`` and its height, as the
        motion-input model takes them (``perception.nsidora.MOTION``): forward and leftward
        speed (m/s, in the previous frame's heading), yaw rate (rad/s, left positive) and
        height (m); zero motion for a flight's first frame (its previous is itself)."""
        from ..perception.nsidora import camera_motion
        r, p = self.rows[i], self.rows[self.previous(i)]
        return camera_motion((p.x, p.y, p.z, p.yaw), (r.x, r.y, r.z, r.yaw), r.t - p.t)


def workers() -> int:
    return max(1, min(4, (os.cpu_count() or 2) - 1))
