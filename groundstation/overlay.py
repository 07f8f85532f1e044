"""A recorded flight's video with what the ground station knew drawn on every frame:
`groundstation recording video DIR --out FILE`.

Each frame of ``DIR/video.avi`` gets, from the streams recorded beside it (``recorder.py``):
the three obstacle windows as bars over the columns they cover (left, centre and right
overlap by half, as the network's feature-map windows do), coloured by the NSIDORA zone of
the reading (danger red, decision amber, safe green) with the reading in metres and, in dry
runs, the simulator's truth after it; the followed person's box, identity, range and heading
arrow; and in a strip below, the flight's time, the position estimate, the hover setpoint in
force and the latest progress line. Beside it, the flight on its map (``MapPanel``): the
planned route, the position estimate's trail so far and the drone with its heading. Every
value is the latest one stamped at or before the frame's own time, so the picture shows what
the controller could have known then.
"""
from __future__ import annotations

import bisect
import math
import os
from pathlib import Path

import cv2
import numpy as np

from .errors import UsageError
from .perception.discretization import Discretization
from .recorder import VIDEO, as_float, load

DANGER, DECISION, SAFE = (40, 40, 230), (0, 170, 255), (60, 180, 60)  # BGR
STRIP_PX = 72  # the text strip below the picture, output pixels
PERSON_WITHIN_S = 0.25  # a track older than this at a frame is not drawn on it
EVENT_FOR_S = 3.0  # a progress line stays on screen this long
WRITERS = {".avi": "MJPG", ".mp4": "mp4v"}  # what OpenCV's FFmpeg writes (no H.264 here)


def zone_colour(d: float, disc: Discretization = Discretization()) -> tuple[int, int, int]:
    return DANGER if d < disc.d_low else SAFE if d >= disc.d_high else DECISION


class Stream:
    """One recorded stream, its rows in time order: ``at(t)`` is the last row stamped at or
    before ``t`` (None before the first)."""

    def __init__(self, rows: list[dict]):
        rows = [r for r in rows if r.get("t") not in ("", None)]
        rows.sort(key=lambda r: float(r["t"]))
        self.rows, self.ts = rows, [float(r["t"]) for r in rows]

    def at(self, t: float, within: float = math.inf) -> dict | None:
        k = bisect.bisect_right(self.ts, t + 1e-9) - 1
        return self.rows[k] if k >= 0 and t - self.ts[k] <= within else None


def _f(row: dict | None, key: str) -> float | None:
    return as_float(row.get(key)) if row else None


ASCII = str.maketrans({"→": "->", "–": "-", "—": "-", "°": " deg", "×": "x", "≥": ">=",
                       "≤": "<=", "…": "...", "±": "+/-", "Δ": "d"})


def _text(img, s: str, org, scale: float, colour=(255, 255, 255)) -> None:
    """Text with a dark outline, in ASCII (OpenCV's Hershey fonts have nothing else)."""
    s = s.translate(ASCII).encode("ascii", "replace").decode()
    cv2.putText(img, s, org, cv2.FONT_HERSHEY_SIMPLEX, scale, (0, 0, 0), 3, cv2.LINE_AA)
    cv2.putText(img, s, org, cv2.FONT_HERSHEY_SIMPLEX, scale, colour, 1, cv2.LINE_AA)


def draw_frame(image: np.ndarray, t: float, t0: float, streams: dict[str, Stream],
               truth: tuple[float | None, ...], scale: int) -> np.ndarray:
    """One annotated frame: ``image`` (the recorded BGR frame) ``scale`` times larger, with a
    strip below it."""
    h, w = image.shape[:2]
    big = cv2.resize(image, (w * scale, h * scale), interpolation=cv2.INTER_LINEAR)
    out = np.zeros((h * scale + STRIP_PX, w * scale, 3), np.uint8)
    out[:h * scale] = big
    W = w * scale
    d = streams["distances"].at(t)
    for k, key in enumerate(("left", "centre", "right")):
        v = _f(d, key)
        x0, x1 = int(W * k / 4) + 2, int(W * (k + 2) / 4) - 2
        y0 = 4 + k * 22
        if v is None:
            continue
        cv2.rectangle(out, (x0, y0), (x1, y0 + 18), zone_colour(v), -1)
        label = f"{key} {v:.2f} m" + (f" (true {truth[k]:.2f})" if truth[k] is not None else "")
        _text(out, label, (x0 + 4, y0 + 14), 0.45)
    p = streams["people"].at(t, PERSON_WITHIN_S)
    if p and p.get("seen") == "1" and _f(p, "x0") is not None:
        x0, y0, x1, y1 = (int(_f(p, k) * scale) for k in ("x0", "y0", "x1", "y1"))
        cv2.rectangle(out, (x0, y0), (x1, y1), (255, 200, 0), 2)
        rng = _f(p, "range_m")
        _text(out, f"#{p['id']}" + (f" {rng:.1f} m" if rng is not None else ""),
              (x0, max(y0 - 6, 80)), 0.5, (255, 220, 120))
        hd = _f(p, "heading_deg")
        if hd is not None:  # E = 0 walks right, N = 90 walks away (Table 4.1)
            cx, cy, r = (x0 + x1) // 2, (y0 + y1) // 2, max(12, (x1 - x0) // 2)
            tip = (int(cx + r * math.cos(math.radians(hd))),
                   int(cy - r * math.sin(math.radians(hd))))
            cv2.arrowedLine(out, (cx, cy), tip, (255, 220, 120), 2, tipLength=0.3)
    pose, sp = streams["pose"].at(t), streams["setpoints"].at(t)
    line1 = f"t {t - t0:6.2f} s"
    if pose:
        line1 += (f"   x {_f(pose, 'x'):+.2f}  y {_f(pose, 'y'):+.2f}  z {_f(pose, 'z'):.2f} m"
                  f"  yaw {round(_f(pose, 'yaw')):+d}")
    _text(out, line1, (6, h * scale + 18), 0.45)
    if sp:
        _text(out, f"setpoint vx {_f(sp, 'vx'):+.2f}  vy {_f(sp, 'vy'):+.2f} m/s  yaw rate "
                   f"{round(_f(sp, 'yaw_rate')):+d} deg/s", (6, h * scale + 40), 0.45)
    ev = streams["events"].at(t, EVENT_FOR_S)
    if ev:
        _text(out, ev["line"][:110], (6, h * scale + 62), 0.42, (200, 230, 255))
    return out


class MapPanel:
    """The flight on its map, beside the picture: the planned route, the position estimate's
    trail up to the frame and the drone (a dot and its heading), ``height`` pixels tall."""

    def __init__(self, m, height: int, route: list[str] = (), poses: list[dict] = ()):
        from .mapdraw import draw
        x0, y0, x1, y1 = m.bounds()
        scale = max(5.0, min((height - 40) / max(y1 - y0, 1e-6),
                              1.6 * height / max(x1 - x0, 1e-6)))
        self.base, self.px = draw(m, scale, bottom=20)
        if self.base.shape[0] < height:  # the map is wide: centre it in the panel's height
            pad = height - self.base.shape[0]
            self.base = cv2.copyMakeBorder(self.base, pad // 2, pad - pad // 2, 0, 0,
                                           cv2.BORDER_CONSTANT, value=(70, 70, 70))
            px, top = self.px, pad // 2
            self.px = lambda x, y: (px(x, y)[0], px(x, y)[1] + top)
        self.base = self.base[:height]
        places = {p.id: p.xy for p in m.places}
        pts = [self.px(*places[r]) for r in route if r in places]
        if len(pts) > 1:
            cv2.polylines(self.base, [np.array(pts, np.int32)], False, (200, 170, 120), 1)
        self.ts = [float(r["t"]) for r in poses]
        self.trail = np.array([self.px(float(r["x"]), float(r["y"])) for r in poses],
                              np.int32).reshape(-1, 2)
        self.yaw = [float(r["yaw"]) for r in poses]

    def draw(self, t: float) -> np.ndarray:
        img = self.base.copy()
        k = bisect.bisect_right(self.ts, t + 1e-9)
        if k > 1:
            cv2.polylines(img, [self.trail[:k]], False, (200, 80, 0), 2)
        if k:
            x, y = (int(v) for v in self.trail[k - 1])
            a = math.radians(self.yaw[k - 1])
            cv2.line(img, (x, y), (int(x + 14 * math.cos(a)), int(y - 14 * math.sin(a))),
                     (255, 255, 255), 2)
            cv2.circle(img, (x, y), 5, (255, 0, 0), -1)
        return img


def write(folder, out, scale: int = 3, progress=print, map_path=None, panel: bool = True) -> int:
    """Write the annotated video of the recording in ``folder`` to ``out`` (.avi: MJPG, .mp4:
    mp4v) through a temporary file, with the map panel beside it (``panel``; the recording's
    map, or ``map_path``); returns the frames written."""
    folder, out = Path(folder), Path(out)
    fourcc = WRITERS.get(out.suffix.lower())
    if fourcc is None:
        raise UsageError(f"--out {out}: give a .avi (MJPG) or .mp4 (mp4v) file name")
    rec = load(folder)
    frames = rec["frames"]
    cap = cv2.VideoCapture(str(folder / VIDEO))
    if not (folder / VIDEO).exists() or not cap.isOpened():
        raise UsageError(f"{folder}: no {VIDEO} to annotate (was the flight recorded without "
                         f"a camera?)")
    streams = {name: Stream(rec[name]) for name in ("distances", "people", "pose",
                                                    "setpoints", "events")}
    ts = [float(r["t"]) for r in frames]
    panel = _panel(rec, map_path, 160 * scale + STRIP_PX, progress) if panel else None
    t0 = (rec["info"].get("clock") or {}).get("t")
    t0 = t0 if t0 is not None else (ts[0] if ts else 0.0)
    fps = (len(ts) - 1) / (ts[-1] - ts[0]) if len(ts) > 1 and ts[-1] > ts[0] else 15.0
    tmp = out.with_name(out.stem + ".part" + out.suffix)
    writer, n = None, 0
    try:
        for row in frames:
            ok, image = cap.read()
            if not ok:
                break
            truth = tuple(_f(row, f"truth_{k}") for k in ("left", "centre", "right"))
            frame = draw_frame(image, float(row["t"]), t0, streams, truth, scale)
            if panel is not None and panel.base.shape[0] == frame.shape[0]:
                frame = np.hstack([frame, panel.draw(float(row["t"]))])
            if writer is None:
                writer = cv2.VideoWriter(str(tmp), cv2.VideoWriter_fourcc(*fourcc), fps,
                                         (frame.shape[1], frame.shape[0]))
                if not writer.isOpened():
                    raise UsageError(f"--out {out}: cannot write a video there; pick a "
                                     f"writable path")
            writer.write(frame)
            n += 1
            if n % 150 == 0:
                progress(f"  {n} of {len(frames)} frames")
        if writer is None:
            raise UsageError(f"{folder}: the recording has no frames to annotate")
        writer.release()
        writer = None
        os.replace(tmp, out)
    finally:
        cap.release()
        if writer is not None:
            writer.release()
        tmp.unlink(missing_ok=True)
    return n


def _panel(rec: dict, map_path, height: int, progress) -> MapPanel | None:
    """The map panel of a recording (its own map, or ``map_path``), or None with a line
    saying why there is none."""
    from .maps import MapError, load_map
    path = map_path or rec["info"].get("map")
    if not path:
        progress("  no map in the recording's info.json: the video has no map panel "
                 "(give --map FILE)")
        return None
    try:
        m = load_map(path)
    except MapError as exc:
        if map_path:
            raise
        progress(f"  {exc}: the video has no map panel (give --map FILE)")
        return None
    return MapPanel(m, height, rec["info"].get("route") or (), rec["pose"])
