"""The flight recorder (`fly/follow --record DIR`, `recording show`): what a dry run keeps,
that keeping it changes nothing in the flight, its outcome on failure, and bad folders."""
import csv
import json

import cv2
import numpy as np
import pytest

from groundstation import cli, recorder
from groundstation.errors import FlightError, InterruptedFlight, UsageError
from groundstation.maps import parse_map
from groundstation.planner import plan
from groundstation.overlay import STRIP_PX
from groundstation.recorder import FlightRecorder
from groundstation.sim.dryrun import dry_run, dry_run_follow

from test_fly import STRAIGHT_WITH_BOX


def rows(folder, name):
    with open(folder / f"{name}.csv", newline="") as fh:
        return list(csv.DictReader(fh))


def times(table):
    return [float(r["t"]) for r in table]


@pytest.fixture(scope="module")
def box_map():
    return parse_map(STRAIGHT_WITH_BOX, "box-in-the-way")


@pytest.fixture(scope="module")
def recorded(box_map, tmp_path_factory):
    """A dry run past the box, with a Multi-ranger, recorded: (folder, result, lines)."""
    folder = tmp_path_factory.mktemp("rec") / "flight"
    lines = []
    with FlightRecorder(folder, {"kind": "fly", "map": "box-in-the-way.yaml"}) as rec:
        kept = dry_run(box_map, plan(box_map, "end"), seed=4, fps=10.0, recorder=rec,
                       progress=rec.tee(lines.append), multiranger=True)
    return folder, kept, lines


def test_a_recorded_dry_run_keeps_every_stream_and_flies_as_unrecorded(box_map, recorded):
    folder, kept, lines = recorded
    plain = dry_run(box_map, plan(box_map, "end"), seed=4, fps=10.0, progress=lambda _: None,
                    multiranger=True)
    assert kept.error is None and plain.error is None
    # Recording adds no timers and no waits: the simulated flight is the same to the bit.
    assert kept.trajectory == plain.trajectory

    info = json.loads((folder / "info.json").read_text())
    assert info["outcome"] == "landed" and info["kind"] == "fly"
    frames = rows(folder, "frames")
    assert info["frames"] == len(frames) > 50 and info["frames_dropped"] == 0
    # Frame i of the video is row i, and the dry run's truth rides along.
    cap = cv2.VideoCapture(str(folder / recorder.VIDEO))
    n = 0
    while cap.read()[0]:
        n += 1
    assert n == len(frames)
    assert all(r["truth_centre"] != "" for r in frames)
    assert [int(r["i"]) for r in frames] == list(range(len(frames)))
    for name in ("frames", "pose", "distances", "setpoints", "status", "ranges"):
        t = times(rows(folder, name))
        assert len(t) > 10 and t == sorted(t), name
    # The position estimate reaches the goal's x; the setpoints include the cruise.
    pose = rows(folder, "pose")
    assert max(float(r["x"]) for r in pose) > 8.5
    assert max(float(r["vx"]) for r in rows(folder, "setpoints")) >= 0.5
    events = rows(folder, "events")
    assert [r["line"] for r in events] == lines and any("landed" in line for line in lines)
    assert not (folder / "people.csv").exists()  # a fly flight tracks nobody


def test_a_recorded_follow_keeps_the_person_tracks(tmp_path):
    m = parse_map({"name": "hall", "cruise_height": 1.0,
                   "places": [{"id": "a", "xy": [0, 0]}, {"id": "b", "xy": [14, 0]}],
                   "corridors": [{"between": ["a", "b"], "width": 3.0}]}, "hall")
    folder = tmp_path / "follow"
    with FlightRecorder(folder, {"kind": "follow", "people": True}) as rec:
        r = dry_run_follow(m, seed=1, walk=([(2.2, 0.0), (9.0, 0.0)], (0.0, 0.0, 0.0)),
                           detector="oracle", fps=10.0, progress=lambda _: None, recorder=rec)
    assert r.error is None, r.error
    tracks = rows(folder, "people")
    assert len(tracks) > 20 and times(tracks) == sorted(times(tracks))
    seen = [t for t in tracks if t["seen"] == "1"]
    assert seen and all(float(t["x1"]) > float(t["x0"]) for t in seen)
    s = recorder.summary(folder)
    assert s["outcome"] == "landed" and s["people_rows"] == len(tracks)
    assert s["airborne_s"] > 5 and s["frames_per_s"] == pytest.approx(10.0, abs=0.5)


def test_the_outcome_of_a_failed_or_interrupted_flight_is_kept(tmp_path):
    with pytest.raises(FlightError):
        with FlightRecorder(tmp_path / "a", {}) as rec:
            rec.event("taking off")
            raise FlightError("crash: the drone hit an obstacle at (4.0, 0.1)")
    info = json.loads((tmp_path / "a" / "info.json").read_text())
    assert info["outcome"] == "failed" and info["exit_code"] == 5
    assert info["error"].startswith("crash: the drone hit")
    assert [r["line"] for r in rows(tmp_path / "a", "events")] == ["taking off"]

    with pytest.raises(InterruptedFlight):
        with FlightRecorder(tmp_path / "b", {}):
            raise InterruptedFlight("interrupted (Ctrl-C): landed at (1.0, 2.0)")
    assert recorder.summary(tmp_path / "b")["outcome"] == "interrupted"

    # The ground station itself died mid-flight: no outcome, and the summary says so.
    FlightRecorder(tmp_path / "c", {}).open()
    assert recorder.summary(tmp_path / "c")["outcome"] == "cut short"


def test_a_writer_that_fails_stops_the_recording_not_the_flight(box_map, tmp_path):
    class FullDisk:
        def writerow(self, values):
            raise OSError(28, "No space left on device")

    lines = []
    with FlightRecorder(tmp_path / "f", {}) as rec:
        rec._writers["pose"] = FullDisk()
        result = dry_run(box_map, plan(box_map, "end"), seed=4, fps=5.0, recorder=rec,
                         progress=lines.append)
    assert result.error is None and result.truth_miss_m < 0.5
    warned = [line for line in lines if line.startswith("recorder stopped")]
    assert warned == ["recorder stopped (writing pose.csv: No space left on device) — the "
                      "flight goes on unrecorded"]
    info = json.loads((tmp_path / "f" / "info.json").read_text())
    assert info["outcome"] == "landed" and "No space left" in info["recorder_failed"]


def test_a_folder_in_use_or_not_a_recording_is_refused_in_one_line(tmp_path, capsys):
    (tmp_path / "used").mkdir()
    (tmp_path / "used" / "keep.txt").write_text("mine")
    rc = cli.main(["fly", "--to", "room235", "--dry-run", "--record", str(tmp_path / "used")])
    err = capsys.readouterr().err
    assert rc == 2 and "is not empty; name a new folder" in err and len(err.splitlines()) == 1
    assert sorted(p.name for p in (tmp_path / "used").iterdir()) == ["keep.txt"]

    with pytest.raises(UsageError, match="no info.json — not a folder written by --record"):
        recorder.load(tmp_path)
    (tmp_path / "info.json").write_text("{not json")
    with pytest.raises(UsageError, match="info.json: unreadable"):
        recorder.load(tmp_path)
    rc = cli.main(["recording", "show", str(tmp_path / "used")])
    assert rc == 2 and "not a folder written by --record" in capsys.readouterr().err


def test_recording_show_sums_up_a_flight(tmp_path, capsys):
    folder = tmp_path / "r"
    rec = FlightRecorder(folder, {"kind": "fly"}).open()
    for t, z, left in ((0.0, 0.0, 0.2), (1.0, 1.0, 1.5), (2.0, 1.0, 0.6), (3.0, 0.0, 0.1)):
        rec._row("pose", (t, 0, 0, z, 0, 0, 0))
        rec._row("distances", (t, left, 2.0, 2.0, "nsidora"))
    rec._row("events", ("1.000", "taking off to 1.0 m"))
    rec.finish("landed")
    assert cli.main(["recording", "show", str(folder)]) == 0
    out = capsys.readouterr().out
    assert "outcome: landed" in out and "taking off to 1.0 m" in out
    # On the floor (z 0) the 0.2 and 0.1 m readings are the floor's edge: the nearest in the
    # air is the 0.6 m one, at 2 s.
    assert "nearest obstacle reading in the air 0.60 m at 2.0 s" in out
    assert cli.main(["recording", "show", str(folder), "--json"]) == 0
    s = json.loads(capsys.readouterr().out)
    assert s["airborne_s"] == 1.0 and s["nearest_m"] == 0.6


def test_a_multiranger_decks_ranges_are_kept_with_their_stamps(tmp_path):
    import asyncio

    from groundstation.channels import Latest
    from groundstation.drone import Telemetry
    from groundstation.types import Ranges

    class NoCamera:
        frames = Latest("frames")

    async def flight(rec):
        tm = Telemetry()
        rec.start(NoCamera(), tm)
        await asyncio.sleep(0)
        for k, front in enumerate((1.25, None, 0.4)):
            tm.ranges_channel.publish(Ranges(0.1 * k, front, 2.0, None, 0.8, None, k))
            await asyncio.sleep(0)
        await rec.stop()

    with FlightRecorder(tmp_path / "m", {}) as rec:
        asyncio.run(flight(rec))
    got = [(r["t"], r["front"], r["left"], r["right"]) for r in rows(tmp_path / "m", "ranges")]
    assert got == [("0.0000", "1.250", "", "0.800"), ("0.1000", "", "", "0.800"),
                   ("0.2000", "0.400", "", "0.800")]


def test_recorded_flights_become_a_depth_set(recorded, tmp_path):
    from groundstation.training.depth_data import FRONT_WITHIN_S, DepthFrames, from_recordings
    folder = recorded[0]
    # A dry run's frames carry the simulator's exact labels.
    n = from_recordings(tmp_path / "sim", [folder])
    frames, every = DepthFrames(tmp_path / "sim"), rows(folder, "frames")
    # Frames on the floor (before take-off, after landing) are left out: flown in the air only.
    pose = rows(folder, "pose")
    z = {float(r["t"]): float(r["z"]) for r in pose}
    up = [r for r in every if np.interp(float(r["t"]), list(z), list(z.values())) > 0.3]
    info = json.loads((tmp_path / "sim" / "info.json").read_text())
    assert n == len(frames) == len(up) and info["floor_frames_left_out"] == len(every) - n > 20
    assert all(r.z > 0.3 for r in frames.rows)
    assert frames.labels[:, 1] == pytest.approx([float(r["truth_centre"]) for r in up],
                                                abs=1e-3)
    assert [r.seq for r in frames.rows] == [int(r["i"]) for r in up]
    t0 = float(every[0]["t"])  # cut into 10 s flights, so that one recording has a validation split
    assert [r.flight for r in frames.rows] == [int((float(r["t"]) - t0) // 10) for r in up]
    assert len(DepthFrames(tmp_path / "sim", "val")) > 0
    assert frames.image(0).shape == (160, 256, 3)
    last = frames.rows[-1]
    assert last.x == pytest.approx(float(pose[-1]["x"]), abs=0.05) and last.map == "box-in-the-way"

    # A real flight has no truth: its Multi-ranger's front range labels the centre window,
    # the sides stay unknown, and frames with no range near them are left out.
    real = tmp_path / "real"
    real.mkdir()
    for f in folder.iterdir():
        (real / f.name).write_bytes(f.read_bytes())
    with open(real / "frames.csv", "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(recorder.STREAMS["frames"])
        w.writerows([(r["i"], r["t"], r["seq"], "", "", "") for r in every])
    ranges = [(float(r["t"]), r["front"]) for r in rows(folder, "ranges")]
    expect, table = [], up
    for r in table:
        t = float(r["t"])
        near = min(ranges, key=lambda q: abs(q[0] - t))
        if abs(near[0] - t) <= FRONT_WITHIN_S and near[1]:
            expect.append(float(near[1]))
    assert 20 < len(expect) < len(table)  # out of range (> 4 m) early on: no label there
    from_recordings(tmp_path / "from-real", [folder, real])  # two recordings, flights apart
    got = DepthFrames(tmp_path / "from-real")
    assert len({r.flight for r in got.rows[:n]} & {r.flight for r in got.rows[n:]}) == 0
    got.labels = got.labels[n:]
    assert got.labels[:, 1] == pytest.approx(expect, abs=1e-3)
    assert np.isnan(got.labels[:, [0, 2]]).all()
    info = json.loads((tmp_path / "from-real" / "info.json").read_text())
    assert info["unlabeled_frames_left_out"] == len(table) - len(expect)
    assert from_recordings(tmp_path / "thin", [folder], every=3) == len(
        [r for r in up if int(r["i"]) % 3 == 0])
    # Where the flight decides: only frames with something within a metre ahead.
    near = [r for r in up if float(r["truth_centre"]) < 1.0]
    assert 0 < from_recordings(tmp_path / "near", [folder], nearer_than=1.0) == len(near) < n
    assert json.loads((tmp_path / "near" / "info.json").read_text())[
        "far_frames_left_out"] == len(up) - len(near)
    with pytest.raises(UsageError, match="nearer than 0.01 m: raise --nearer-than"):
        from_recordings(tmp_path / "none-near", [folder], nearer_than=0.01)
    assert not (tmp_path / "none-near").exists()

    (tmp_path / "blind").mkdir()
    with pytest.raises(UsageError, match="has a label: a dry run's frames carry the simulator's"):
        from_recordings(tmp_path / "blind", [real] if not expect else [_no_ranges(real)])
    assert list((tmp_path / "blind").iterdir()) == []  # nothing left half-written
    with pytest.raises(UsageError, match="not an empty folder"):
        from_recordings(tmp_path / "sim", [folder])
    (tmp_path / "novideo").mkdir()
    (tmp_path / "novideo" / "info.json").write_text((folder / "info.json").read_text())
    with pytest.raises(UsageError, match="no video.avi"):
        from_recordings(tmp_path / "new", [tmp_path / "novideo"])
    assert not (tmp_path / "new").exists()  # refused before anything was written


def _no_ranges(folder):
    with open(folder / "ranges.csv", "w") as fh:
        fh.write(",".join(recorder.STREAMS["ranges"]) + "\n")
    return folder


def test_windows_without_a_label_count_nowhere():
    import torch

    from groundstation.perception.discretization import Discretization
    from groundstation.perception.nsidora import ordinal_loss
    from groundstation.training.depth_metrics import evaluate_predictions
    disc = Discretization("nsid")
    rng = np.random.default_rng(0)
    logits = torch.from_numpy(rng.normal(size=(4, 3, disc.K - 1)).astype(np.float32))
    y = np.array([[0.4, 1.0, np.nan], [np.nan, 2.5, np.nan], [3.0, 0.7, 1.2],
                  [np.nan, np.nan, 0.3]], np.float32)
    known = torch.from_numpy(np.isfinite(y))
    loss = [ordinal_loss(logits, torch.from_numpy(disc.targets(np.nan_to_num(y, nan=fill))),
                         known) for fill in (0.3, 9.0)]
    assert float(loss[0]) == pytest.approx(float(loss[1]))  # what stands in for NaN: nothing
    per = torch.nn.functional.binary_cross_entropy_with_logits(
        logits, torch.from_numpy(disc.targets(np.nan_to_num(y, nan=1.0))), reduction="none")
    assert float(loss[0]) == pytest.approx(float(per.sum(-1)[known].mean()), rel=1e-6)

    pred = np.array([[0.3, 1.0, 0.2], [5.0, 2.6, 0.2], [3.1, 0.7, 1.2], [9.0, 9.0, 0.35]])
    full = evaluate_predictions(pred[np.isfinite(y)], y[np.isfinite(y)], disc)
    masked = evaluate_predictions(pred, y, disc)
    assert masked["windows"] == 7 and masked["danger_f1"] == full["danger_f1"] == 1.0
    assert masked["decision_rmse_m"] == pytest.approx(full["decision_rmse_m"])


def test_recording_video_draws_each_frames_own_readings_in_their_zone_colours(recorded, tmp_path,
                                                                               capsys):
    folder = recorded[0]
    out = tmp_path / "annotated.avi"
    assert cli.main(["recording", "video", str(folder), "--out", str(out), "--scale", "2"]) == 0
    frames = rows(folder, "frames")
    assert capsys.readouterr().out.splitlines()[-1] == f"{out}: {len(frames)} frames annotated"
    # Each frame's reading is the one stamped with that frame's time: the bar over the centre
    # window, at its right end (clear of the text), has the reading's zone colour.
    centre = {r["t"]: float(r["centre"]) for r in rows(folder, "distances")}
    cap = cv2.VideoCapture(str(out))
    zones, n = [], 0
    while True:
        ok, img = cap.read()
        if not ok:
            break
        assert img.shape == (160 * 2 + STRIP_PX, 256 * 2, 3)
        t = frames[n]["t"]
        n += 1
        if t not in centre:
            continue
        b, g, r = (int(v) for v in img[4 + 22 + 9, 3 * 512 // 4 - 8])
        zone = "danger" if centre[t] < 0.5 else "safe" if centre[t] >= 2.0 else "decision"
        seen = ("danger" if r > 150 and g < 90 else "decision" if r > 150 and g > 120
                else "safe" if g > 130 and r < 110 else "none")
        zones.append((zone, seen))
    assert n == len(frames) and len(zones) >= len(frames) - 1
    assert all(z == s for z, s in zones), [z for z in zones if z[0] != z[1]][:5]
    assert {z for z, _ in zones} >= {"decision", "safe"}  # the flight past the box shows both
    assert not any(p.name.endswith(".part.avi") for p in tmp_path.iterdir())


def test_recording_video_refuses_what_it_cannot_make_in_one_line(recorded, tmp_path, capsys):
    folder = recorded[0]
    assert cli.main(["recording", "video", str(folder), "--out", str(tmp_path / "a.gif")]) == 2
    bare = tmp_path / "bare"
    FlightRecorder(bare, {"kind": "fly"}).open().finish("landed")  # no camera, no video
    assert cli.main(["recording", "video", str(bare), "--out", str(tmp_path / "b.avi")]) == 2
    assert cli.main(["recording", "video", str(folder), "--out",
                     str(tmp_path / "no" / "such" / "c.avi")]) == 2
    err = capsys.readouterr().err.splitlines()
    assert len(err) == 3
    assert "give a .avi (MJPG) or .mp4" in err[0] and "no video.avi" in err[1]
    assert "cannot write a video there" in err[2]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["bare"]


def test_recording_video_draws_the_flight_on_its_map_beside_the_picture(recorded, tmp_path,
                                                                        capsys):
    import yaml

    from test_fly import STRAIGHT_WITH_BOX
    folder = recorded[0]
    map_file = tmp_path / "box.yaml"
    map_file.write_text(yaml.safe_dump(STRAIGHT_WITH_BOX))
    out = tmp_path / "with-map.avi"
    assert cli.main(["recording", "video", str(folder), "--out", str(out), "--scale", "2",
                     "--map", str(map_file)]) == 0
    cap = cv2.VideoCapture(str(out))
    pictures = []
    while True:
        ok, img = cap.read()
        if not ok:
            break
        pictures.append(img)
    assert len(pictures) == len(rows(folder, "frames"))
    first, last = pictures[0], pictures[-1]
    assert first.shape[1] > 512 and first.shape[0] == 160 * 2 + STRIP_PX
    panel_first, panel_last = first[:, 512:].astype(int), last[:, 512:].astype(int)
    trail = np.array([200, 80, 0])  # the estimate's trail (BGR), drawn as the flight goes on

    def trail_pixels(panel):
        return int((np.abs(panel - trail).max(axis=2) < 40).sum())

    assert trail_pixels(panel_first) < 20 < trail_pixels(panel_last)
    # The drone's dot ends at the estimate's last position: the panel's blue dot moved right
    # (the flight goes east along the corridor).
    def dot_x(panel):
        ys, xs = np.nonzero((np.abs(panel - np.array([255, 0, 0])).max(axis=2) < 60))
        return xs.mean()
    assert dot_x(panel_last) > dot_x(panel_first) + 50
    # Without a map it can find, the picture alone, and a line says why; --no-map, no line.
    capsys.readouterr()
    assert cli.main(["recording", "video", str(folder), "--out", str(tmp_path / "a.avi")]) == 0
    assert "box-in-the-way.yaml: no such map file" in capsys.readouterr().out
    assert cli.main(["recording", "video", str(folder), "--out", str(tmp_path / "b.avi"),
                     "--no-map"]) == 0
    assert "map panel" not in capsys.readouterr().out
    assert cv2.VideoCapture(str(tmp_path / "b.avi")).read()[1].shape[1] == 256 * 3
