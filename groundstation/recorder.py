"""A flight's black box: ``fly … --record DIR`` and ``follow … --record DIR`` keep what the
camera saw and what the ground station knew, read and sent, each value with its own timestamp
(the flight's clock: the event loop's — simulated time in dry runs), so that a flight can be
looked at afterwards (``groundstation recording show DIR``) and its video cut into training
data (``dataset heading --from-video DIR/video.avi``).

    DIR/info.json       the command line, the map, the models; at the end the outcome:
                        "landed", "failed" (with the error's one line and exit code) or
                        "interrupted". A folder whose outcome is null was cut short (the
                        ground station itself died): what was written up to then is kept.
    DIR/video.avi       the camera's frames as they arrived (MJPG); frame i is row i of
    DIR/frames.csv      i,t,seq[,truth_left,truth_centre,truth_right] (truth: dry runs only)
    DIR/pose.csv        t,x,y,z,yaw,vx,vy: the drone's own position estimate (estimate frame)
    DIR/distances.csv   t,left,centre,right,source: obstacle perception, stamped with its frame
    DIR/people.csv      t,id,seen,x0,y0,x1,y1,range_m,bearing_deg,heading_deg (follow only)
    DIR/setpoints.csv   t,vx,vy,yaw_rate,z: each changed hover setpoint
    DIR/status.csv      t,vbat,battery_level,zrange
    DIR/ranges.csv      t,front,back,left,right,up: a Multi-ranger deck's ranges (m; empty: out
                        of range), the truth a real flight's obstacle readings can be held to
    DIR/events.csv      t,line: the progress lines, as printed

Recording is not flight-critical: a disk that fills or a writer that fails says so once and
the flight goes on unrecorded. The video is encoded on a thread of its own (the loop only
queues frames; a full queue drops the frame and counts it in ``info.json``).
"""
from __future__ import annotations

import asyncio
import contextlib
import csv
import json
import math
import queue
import shlex
import sys
import threading
import time
from datetime import datetime, timezone
from pathlib import Path
from typing import Callable

import cv2

from .errors import InterruptedFlight, UsageError

STREAMS = {
    "frames": ("i", "t", "seq", "truth_left", "truth_centre", "truth_right"),
    "pose": ("t", "x", "y", "z", "yaw", "vx", "vy"),
    "distances": ("t", "left", "centre", "right", "source"),
    "people": ("t", "id", "seen", "x0", "y0", "x1", "y1", "range_m", "bearing_deg",
               "heading_deg"),
    "setpoints": ("t", "vx", "vy", "yaw_rate", "z"),
    "status": ("t", "vbat", "battery_level", "zrange"),
    "ranges": ("t", "front", "back", "left", "right", "up"),
    "events": ("t", "line"),
}
VIDEO = "video.avi"
FLUSH_EVERY_S = 1.0
AIRBORNE_Z = 0.3  # m: above this the drone counts as flying
VIDEO_QUEUE = 60  # frames (4 s at 15 frames/s) before the loop starts dropping them


def _num(v, digits: int = 4) -> str:
    if v is None or (isinstance(v, float) and not math.isfinite(v)):
        return ""
    return f"{v:.{digits}f}" if isinstance(v, float) else str(v)


def _deg(rad) -> str:
    return "" if rad is None else _num(math.degrees(rad), 2)


class FlightRecorder:
    """Records one flight into ``folder`` (a new or empty folder). ``open()`` before the
    flight; the flight calls :meth:`start` once its streams exist and :meth:`stop` when it
    ends; :meth:`finish` writes the outcome. As a context manager it opens, and on exit
    writes the outcome from the exception (none: "landed")."""

    def __init__(self, folder, info: dict | None = None):
        self.folder = Path(folder)
        self.info = {"format": 1, "started": datetime.now(timezone.utc).isoformat(timespec="seconds"),
                     "command": shlex.join(["groundstation", *sys.argv[1:]]), **(info or {}), "outcome": None}
        self._files: dict = {}
        self._writers: dict = {}
        self._tasks: list[asyncio.Task] = []
        self._video: queue.Queue | None = None
        self._video_thread: threading.Thread | None = None
        self._video_fps = 30.0
        self.frames = self.dropped = 0
        self._next_flush = 0.0
        self.failed = ""
        self._warn: Callable[[str], None] = print

    # ------------------------------------------------------------------ lifecycle
    def open(self) -> "FlightRecorder":
        f = new_folder(self.folder, "one per flight")
        try:
            f.mkdir(parents=True, exist_ok=True)
            # First, so that a folder always says what it is.
            self._write_info()
            for name, fields in STREAMS.items():
                if name == "people" and not self.info.get("people"):
                    continue
                fh = open(f / f"{name}.csv", "w", newline="", buffering=1 << 16)
                self._files[name], self._writers[name] = fh, csv.writer(fh)
                self._writers[name].writerow(fields)
        except OSError as exc:
            self._close_files()
            raise UsageError(f"--record {f}: cannot write there ({exc.strerror}); name a "
                             f"folder you can write to") from None
        return self

    def __enter__(self) -> "FlightRecorder":
        return self.open()

    def __exit__(self, kind, exc, tb) -> None:
        self.finish(outcome_of(exc), exc)

    def start(self, camera, telemetry, distances=None, setpoints=None, tracks=None, *,
              progress: Callable[[str], None] = print) -> None:
        """Begin recording a flight's streams (on the running loop)."""
        self._warn = progress
        # The stamps are the loop's clock (monotonic seconds; simulated in dry runs): this
        # instant on both clocks turns them into wall time.
        self.info["clock"] = {"t": round(asyncio.get_running_loop().time(), 4),
                              "utc": datetime.now(timezone.utc).isoformat(timespec="milliseconds")}
        with contextlib.suppress(OSError):
            self._write_info()
        self._video_fps = float(getattr(camera, "fps", 0) or 30.0)
        watch = [(camera.frames, self._on_frame), (telemetry.pose_channel, self._on_pose),
                 (telemetry.status_channel, self._on_status),
                 (telemetry.ranges_channel, self._on_ranges)]
        if distances is not None:
            watch.append((distances, self._on_distances))
        if setpoints is not None:
            watch.append((setpoints, self._on_setpoint))
        if tracks is not None and "people" in self._writers:
            watch.append((tracks, self._on_track))
        # No timers of its own: on the simulated clock a timer is an instant the simulators
        # are stepped to, and a recorded dry run must fly as the same run unrecorded.
        self._tasks = [asyncio.create_task(self._watch(ch, fn), name=f"record-{ch.name}")
                       for ch, fn in watch]

    async def stop(self) -> None:
        for task in self._tasks:
            task.cancel()
        for task in self._tasks:
            with contextlib.suppress(BaseException):
                await task
        self._tasks = []
        if self._video is not None:
            self._video.put(None)
            await asyncio.to_thread(self._video_thread.join)
            self._video = None
        self._flush()

    def finish(self, outcome: str, error: BaseException | None = None) -> None:
        """The outcome into info.json; closes the files (after :meth:`stop`)."""
        self._close_files()
        self.info.update(outcome=outcome, frames=self.frames, frames_dropped=self.dropped,
                         ended=datetime.now(timezone.utc).isoformat(timespec="seconds"))
        if error is not None:
            self.info.update(error=str(error) or type(error).__name__,
                             exit_code=getattr(error, "exit_code", 1))
        if self.failed:
            self.info["recorder_failed"] = self.failed
        with contextlib.suppress(OSError):
            self._write_info()

    # ------------------------------------------------------------------ what is written
    def event(self, line: str) -> None:
        """A progress line, stamped with the loop's clock (blank before the loop runs)."""
        try:
            t = _num(asyncio.get_running_loop().time(), 3)
        except RuntimeError:
            t = ""
        self._row("events", (t, line))

    def tee(self, progress: Callable[[str], None]) -> Callable[[str], None]:
        """``progress`` that also records each line."""
        def both(line: str) -> None:
            progress(line)
            self.event(line)
        return both

    def _on_frame(self, frame) -> None:
        truth = frame.truth
        self._row("frames", (self.frames, _num(frame.t), frame.seq,
                             *((_num(truth.left), _num(truth.centre), _num(truth.right))
                               if truth is not None else ("", "", ""))))
        self.frames += 1
        if self._video is None:
            self._start_video(frame.image.shape)
        try:
            self._video.put_nowait(frame.image)
        except queue.Full:
            self.dropped += 1

    def _on_pose(self, p) -> None:
        self._row("pose", (_num(p.t), _num(p.x), _num(p.y), _num(p.z), _num(p.yaw, 2),
                           _num(p.vx), _num(p.vy)))

    def _on_status(self, s) -> None:
        self._row("status", (_num(s.t), _num(s.vbat, 3), s.battery_level, _num(s.zrange, 3)))

    def _on_ranges(self, r) -> None:
        self._row("ranges", (_num(r.t), *(_num(v, 3) for v in (r.front, r.back, r.left,
                                                                 r.right, r.up))))

    def _on_distances(self, d) -> None:
        self._row("distances", (_num(d.t), _num(d.left), _num(d.centre), _num(d.right),
                                d.source))

    def _on_setpoint(self, sp) -> None:
        self._row("setpoints", (_num(sp.t), _num(sp.vx), _num(sp.vy), _num(sp.yaw_rate, 2),
                                _num(sp.z, 3)))

    def _on_track(self, tr) -> None:
        if tr is None:
            return
        self._row("people", (_num(tr.t), tr.id, int(tr.seen), *(_num(v, 1) for v in tr.box),
                             _num(tr.range_m, 3), _deg(tr.bearing), _deg(tr.heading)))

    # ------------------------------------------------------------------ plumbing
    async def _watch(self, channel, write) -> None:
        async for value in channel:
            if value is not None and not self.failed:
                write(value)

    def _row(self, name: str, values) -> None:
        w = self._writers.get(name)
        if w is None or self.failed:
            return
        try:
            w.writerow(values)
            if time.monotonic() >= self._next_flush:
                self._next_flush = time.monotonic() + FLUSH_EVERY_S
                self._flush()
        except (OSError, ValueError) as exc:
            self._fail_writing(name, exc)

    def _flush(self) -> None:
        for name, fh in list(self._files.items()):
            try:
                fh.flush()
            except (OSError, ValueError) as exc:
                self._fail_writing(name, exc)

    def _fail_writing(self, name: str, exc: Exception) -> None:
        self._fail(f"writing {name}.csv: {getattr(exc, 'strerror', None) or exc}")

    def _fail(self, why: str) -> None:
        if not self.failed:
            self.failed = why
            with contextlib.suppress(Exception):
                self._warn(f"recorder stopped ({why}) — the flight goes on unrecorded")

    def _start_video(self, shape) -> None:
        h, w = shape[:2]
        writer = cv2.VideoWriter(str(self.folder / VIDEO), cv2.VideoWriter_fourcc(*"MJPG"),
                                 self._video_fps, (w, h))
        self._video = queue.Queue(VIDEO_QUEUE)
        if not writer.isOpened():
            self._fail(f"OpenCV cannot write {VIDEO}")
        self._video_thread = threading.Thread(target=self._encode, args=(writer, self._video),
                                              name="record-video", daemon=True)
        self._video_thread.start()

    @staticmethod
    def _encode(writer, frames: queue.Queue) -> None:
        try:
            while (image := frames.get()) is not None:
                writer.write(image)
        finally:
            writer.release()

    def _write_info(self) -> None:
        tmp = self.folder / "info.json.tmp"
        tmp.write_text(json.dumps(self.info, indent=2) + "\n")
        tmp.replace(self.folder / "info.json")

    def _close_files(self) -> None:
        for fh in self._files.values():
            with contextlib.suppress(Exception):
                fh.close()
        self._files, self._writers = {}, {}


def outcome_of(error: BaseException | None) -> str:
    """A flight's outcome in info.json, from how it ended."""
    if error is None:
        return "landed"
    return "interrupted" if isinstance(error, (InterruptedFlight, KeyboardInterrupt)) else "failed"


def new_folder(folder, why: str) -> Path:
    """``--record DIR`` as a new or empty folder, else a one-line error."""
    f = Path(folder)
    if f.exists() and (not f.is_dir() or any(f.iterdir())):
        raise UsageError(f"--record {f}: {'is a file' if not f.is_dir() else 'is not empty'}"
                         f"; name a new folder ({why})")
    return f


@contextlib.contextmanager
def maybe_recording(folder, info: dict):
    """A :class:`FlightRecorder` for ``--record folder``, or None without one."""
    if folder is None:
        yield None
        return
    with FlightRecorder(folder, info) as rec:
        yield rec


# ---------------------------------------------------------------------- reading
def _read(path: Path) -> list[dict]:
    if not path.exists():
        return []
    with open(path, newline="") as fh:
        return list(csv.DictReader(fh))


def as_float(v) -> float | None:
    """A recorded number: None for an empty cell."""
    return float(v) if v not in ("", None) else None


def load(folder) -> dict:
    """A recording's info and streams (lists of dicts, strings as written); a folder that is
    not one is a one-line error."""
    f = Path(folder)
    try:
        info = json.loads((f / "info.json").read_text())
    except FileNotFoundError:
        raise UsageError(f"{f}: no info.json — not a folder written by --record") from None
    except (OSError, ValueError) as exc:
        raise UsageError(f"{f}/info.json: unreadable ({exc}); was the recording cut short "
                         f"while it was written?") from None
    if not isinstance(info, dict) or info.get("format") != 1:
        raise UsageError(f"{f}/info.json: not a recording of format 1")
    return {"info": info, **{name: _read(f / f"{name}.csv") for name in STREAMS}}


def summary(folder) -> dict:
    """What ``recording show`` prints: the outcome, how long it flew, the frames' rate and
    gaps, the nearest obstacle reading in the air, the setpoints and the events."""
    r = load(folder)
    info = r["info"]
    out = {"folder": str(folder), "outcome": info.get("outcome") or "cut short",
           "error": info.get("error"), "command": info.get("command")}
    t0 = (info.get("clock") or {}).get("t")  # times below count from the recording's start
    t0 = t0 if t0 is not None else (as_float(r["pose"][0]["t"]) if r["pose"] else 0.0)
    ts = [t for t in (as_float(row["t"]) for row in r["pose"]) if t is not None]
    out["pose_s"] = round(ts[-1] - ts[0], 2) if len(ts) > 1 else 0.0
    ft = [as_float(row["t"]) for row in r["frames"]]
    gaps = [b - a for a, b in zip(ft, ft[1:])]
    out["frames"] = len(ft)
    out["frames_per_s"] = round((len(ft) - 1) / (ft[-1] - ft[0]), 2) if len(ft) > 1 and \
        ft[-1] > ft[0] else 0.0
    out["frame_gap_max_s"] = round(max(gaps), 3) if gaps else None
    out["video"] = (Path(folder) / VIDEO).exists()
    up = [as_float(row["t"]) for row in r["pose"] if (as_float(row["z"]) or 0.0) > AIRBORNE_Z]
    out["airborne_s"] = round(up[-1] - up[0], 2) if len(up) > 1 else 0.0
    nearest = None
    for row in r["distances"]:
        t = as_float(row["t"])
        if not up or not up[0] <= t <= up[-1]:
            continue  # on the floor the camera sees the floor's edge, not obstacles
        vals = [as_float(row[k]) for k in ("left", "centre", "right")]
        vals = [v for v in vals if v is not None]
        if vals and (nearest is None or min(vals) < nearest[0]):
            nearest = (min(vals), t)
    out["nearest_m"], out["nearest_at_s"] = (round(nearest[0], 3), round(nearest[1] - t0, 3)) \
        if nearest else (None, None)
    out["setpoints"] = len(r["setpoints"])
    out["people_rows"] = len(r["people"])
    out["events"] = [(round(as_float(row["t"]) - t0, 3) if row["t"] else None, row["line"])
                     for row in r["events"]]
    return out
