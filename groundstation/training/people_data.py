"""Frames with every person's box: the data set a learned person detector trains on.

``groundstation dataset people --out DIR [--maps …] [--frames N] [--seed S]`` renders FPV
frames (256×160, analog artefacts) in the simulated world: mostly from where a following or
passing drone would be — 1.2 to 7 m from one of six walkers, from any side, the walker
anywhere across the view — and one frame in five from anywhere at all (corridors, doors,
corridor ends: what a detector must not take for a person). Every person in the view whose
chest is in line of sight is a box (the simulator's exact one, clipped to the picture).

``--near P``: that fraction of the walker frames from 0.6–1.2 m instead, where a hovering
drone meets people who wait for it or step aside (the shipped detector, trained from 1.2 m,
found 30 % of people 0.6 m away and 87 % at 0.8 m; twenty-second session). Those frames are
not kept when someone nearer than ``MIN_DISTANCE_M`` is in view: unlabelled, they would
teach that a person filling the picture is not one.

``--hard P``: that fraction of all frames close up to a wall or a box face (0.1–1.4 m, facing
it), the worlds with 2–5 boxes in their corridors: what the drone sees most of while it
avoids, and where the detector trained without them fired on walls and box faces with
scores above a real person's (0.57–0.65 against 0.39–0.45; thirty-second session). People
in those frames are boxed as in any other; a frame with someone nearer than
``MIN_DISTANCE_M`` in view is not kept (see above).

On disk (a user's own labelled frames can be written the same way)::

    DIR/frames/000000.jpg …      the frames (any size; boxes in its pixels)
    DIR/frames.csv               frame,map,world_seed   one row per frame, boxes or none
    DIR/boxes.csv                frame,x0,y0,x1,y1      one row per person
    DIR/info.json                counts, maps, seed
"""
from __future__ import annotations

import csv
import json
import math
from pathlib import Path

import cv2
import numpy as np

from ..maps import load_map
from .depth_data import facing_box_pose, free_pose, random_obstacles
from .heading_data import walking_world

FRAMES_PER_WORLD = 60
MIN_BOX_H = 8  # px: smaller people are not labelled (nor expected to be found)
MIN_DISTANCE_M = 0.6  # nearer, a body part beside the lens projects across the whole frame
WALKER_M = (1.2, 7.0)  # camera to the walker a frame is taken near, metres
NEAR_M = (MIN_DISTANCE_M, WALKER_M[0])  # ... for the ``near`` share
CLOSE_UP_M = (0.1, 1.2)  # camera to the wall ahead in a ``hard`` frame (box faces: 0.08–1.4)


def generate(out: Path, maps: list[str], frames: int, seed: int, progress=None,
             near: float = 0.0, hard: float = 0.0) -> int:
    """Render ``frames`` frames into ``out`` (resumable: rows already there are kept).
    ``near``: the fraction of walker frames from 0.6–1.2 m; ``hard``: the fraction of all
    frames close up to a wall or box face (see above). Returns the number of frames in the
    set."""
    from ..sim.camera import Artefacts

    out.mkdir(parents=True, exist_ok=True)
    (out / "frames").mkdir(exist_ok=True)
    index, boxes = out / "frames.csv", out / "boxes.csv"
    world_n = (len(read_frames(out)[0]) if index.exists() else 0) // FRAMES_PER_WORLD
    done = world_n * FRAMES_PER_WORLD  # whole worlds only: each is made from its own seed
    _truncate(out, done)
    loaded = [load_map(p) for p in maps]
    new = not index.exists()
    with index.open("a", newline="") as fi, boxes.open("a", newline="") as fb:
        wi, wb = csv.writer(fi), csv.writer(fb)
        if new:
            wi.writerow(["frame", "map", "world_seed"])
            wb.writerow(["frame", "x0", "y0", "x1", "y1"])
        while done < frames:
            rng = np.random.default_rng([seed, world_n, 23])
            mi, wseed = int(rng.integers(len(loaded))), int(seed * 100_000 + world_n)
            m = loaded[mi]
            boxes = random_obstacles(m, rng, int(rng.integers(2, 6))) if hard > 0 else []
            world = walking_world(m, wseed, rng, obstacles=boxes)
            artefacts = Artefacts(noise=float(rng.uniform(0, 10)), blur=float(rng.uniform(0, 1.2)),
                                  colour_shift=float(rng.uniform(0, 10)),
                                  chroma_offset=int(rng.integers(0, 3)), dropout=0.0)
            try:
                t = float(rng.uniform(0, 60))
                k = 0
                while k < FRAMES_PER_WORLD and done < frames:
                    t += float(rng.uniform(0.3, 1.5))
                    world.advance_to(t)
                    close_up = hard > 0 and rng.random() < hard
                    pose = close_up_pose(m, world, rng) if close_up else \
                        _camera_pose(m, world, rng, near)
                    if pose is None:
                        continue
                    x, y, z, yaw = pose
                    pitch, roll = float(rng.normal(0, 4)), float(rng.normal(0, 3))
                    seen = world.person_views(x, y, z, yaw, pitch, roll)
                    if (near > 0 or close_up) and any(v.distance < MIN_DISTANCE_M for v in seen):
                        continue
                    views = [v for v in seen
                             if v.visible and v.box[3] - v.box[1] >= MIN_BOX_H
                             and v.distance >= MIN_DISTANCE_M]
                    rgb = world.render(x, y, z, yaw, pitch, roll)
                    image = artefacts.apply(cv2.cvtColor(rgb, cv2.COLOR_RGB2BGR), rng)
                    name = f"{done:06d}.jpg"
                    cv2.imwrite(str(out / "frames" / name), image, [cv2.IMWRITE_JPEG_QUALITY, 92])
                    wi.writerow([name, Path(maps[mi]).stem, wseed])
                    for v in views:
                        wb.writerow([name, *(f"{b:.1f}" for b in v.box)])
                    k += 1
                    done += 1
                    if progress:
                        progress(1)
            finally:
                world.close()
            # A world ends with its rows on disk: a resumed run starts at the next world.
            fi.flush()
            fb.flush()
            world_n += 1
    info = {"frames": done, "maps": maps, "seed": seed, "near": near, "hard": hard,
            "width": 256, "height": 160}
    (out / "info.json").write_text(json.dumps(info, indent=1))
    return done


def _camera_pose(m, world, rng, near: float = 0.0) -> tuple[float, float, float, float] | None:
    """Where the drone's camera is: near a walker (4 in 5), or anywhere free. ``near``: the
    fraction of walker views from 0.6–1.2 m rather than 1.2–7 m."""
    states = world.people_states()
    if rng.random() < 0.8 and states:
        px, py, walk = states[int(rng.integers(len(states)))]
        lo, hi = NEAR_M if near > 0 and rng.random() < near else WALKER_M
        angle, dist = float(rng.uniform(-math.pi, math.pi)), float(rng.uniform(lo, hi))
        for shrink in (1.0, 0.7, 0.45):
            d = max(lo, dist * shrink)
            x, y = px + d * math.cos(walk + angle), py + d * math.sin(walk + angle)
            if m.is_free(x, y, margin=0.15):
                to = math.atan2(py - y, px - x)
                return x, y, float(rng.uniform(0.4, 1.8)), math.degrees(to + rng.uniform(-0.6, 0.6))
        return None
    c = m.corridors[int(rng.integers(len(m.corridors)))]
    (ax, ay), (bx, by) = c.ends
    u = float(rng.uniform(0, 1))
    x, y = ax + u * (bx - ax), ay + u * (by - ay)
    if not m.is_free(x, y, margin=0.15):
        return None
    along = math.degrees(math.atan2(by - ay, bx - ax)) + (180 if rng.random() < 0.5 else 0)
    return x, y, float(rng.uniform(0.4, 1.8)), along + float(rng.normal(0, 40))


def close_up_pose(m, world, rng) -> tuple[float, float, float, float] | None:
    """Close up to what is ahead: half the time in front of a box face (if the world has
    boxes), else anywhere in a corridor facing any way, moved on along the camera's axis to
    0.1–1.2 m from the wall or whatever else is on it; None when that place is taken."""
    if world.obstacles and rng.random() < 0.5:
        return facing_box_pose(m, world, rng)
    x, y, z, yaw = free_pose(m, world, rng)
    yaw = float(rng.uniform(-180.0, 180.0))
    ahead = world.along(x, y, z, yaw)  # along the camera's axis, as it moves
    if not math.isfinite(ahead) or ahead <= CLOSE_UP_M[0]:
        return None
    step = ahead - float(rng.uniform(CLOSE_UP_M[0], min(CLOSE_UP_M[1], ahead)))
    x, y = x + step * math.cos(math.radians(yaw)), y + step * math.sin(math.radians(yaw))
    if not m.is_free(x, y, margin=0.08) or world.collision(x, y, z):
        return None
    return x, y, z, yaw


def _truncate(out: Path, frames: int) -> None:
    """Drop rows past the last whole world (a run killed mid-world)."""
    for name in ("frames.csv", "boxes.csv"):
        path = out / name
        if not path.exists():
            continue
        with path.open(newline="") as fh:
            rows = list(csv.reader(fh))
        keep = [rows[0]] + [r for r in rows[1:] if r and int(Path(r[0]).stem) < frames]
        if len(keep) != len(rows):
            with path.open("w", newline="") as fh:
                csv.writer(fh).writerows(keep)


def read_frames(data: Path) -> tuple[list[str], dict[str, list[tuple[float, ...]]]]:
    """(frame names in order, boxes by frame) of a set; a one-line error on a bad one."""
    from . import read_labels
    names = [r for r in read_labels(data, "people", ("frame",), lambda r: r["frame"],
                                    file="frames.csv")]
    boxes: dict[str, list[tuple[float, ...]]] = {n: [] for n in names}
    if (Path(data) / "boxes.csv").exists():
        for name, box in read_labels(data, "people", ("frame", "x0", "y0", "x1", "y1"),
                                     lambda r: (r["frame"], tuple(float(r[k]) for k in
                                                                  ("x0", "y0", "x1", "y1"))),
                                     file="boxes.csv"):
            if name not in boxes:
                from ..errors import UsageError
                raise UsageError(f"{data}/boxes.csv: frame {name} is not in frames.csv; add it "
                                 f"there (frames without people need a row too)")
            boxes[name].append(box)
    return names, boxes


class PeopleFrames:
    """A people set in memory: ``images`` N×H×W×3 BGR uint8 (resized to 256×160 if the frames
    are another size, boxes scaled with them) and ``boxes`` (per frame, a K×4 array)."""

    def __init__(self, data, width: int = 256, height: int = 160):
        data = Path(data)
        names, by_frame = read_frames(data)
        self.names = names
        self.images = np.empty((len(names), height, width, 3), np.uint8)
        self.boxes: list[np.ndarray] = []
        for i, n in enumerate(names):
            img = cv2.imread(str(data / "frames" / n))
            if img is None:
                from ..errors import UsageError
                raise UsageError(f"{data}/frames/{n}: missing or not an image; remove its rows "
                                 f"from frames.csv and boxes.csv or restore the file")
            sx, sy = width / img.shape[1], height / img.shape[0]
            if (sx, sy) != (1.0, 1.0):
                img = cv2.resize(img, (width, height), interpolation=cv2.INTER_AREA)
            self.images[i] = img
            b = np.asarray(by_frame[n], np.float32).reshape(-1, 4) * [sx, sy, sx, sy]
            self.boxes.append(b)

    def __len__(self) -> int:
        return len(self.names)
