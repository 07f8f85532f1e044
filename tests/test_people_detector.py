"""The learned person detector: targets and decoding agree, the loss and a tiny training run,
the people data set (format, resumable), scoring, and bad input."""
import math

import numpy as np
import pytest
import torch

from groundstation.evaluation.people import average_precision, match, summarize
from groundstation.perception.people_net import PeopleNet, decode, loss, targets
from groundstation.training import people_data as pdata


def _logit(p):
    return np.log(p / (1 - p))


def test_targets_decode_back_to_the_boxes():
    boxes = np.array([[40.0, 20.0, 70.0, 140.0], [180.0, 60.0, 196.0, 100.0]], np.float32)
    heat, reg, mask = targets(boxes)
    assert heat.shape == (1, 20, 32) and mask.sum() == 2 and heat.max() == 1.0
    out = np.concatenate([_logit(np.clip(heat, 1e-4, 1 - 1e-4)), reg])
    found = sorted(decode(out, threshold=0.5), key=lambda d: d[0][0])
    assert len(found) == 2
    for (box, score), truth in zip(found, boxes):
        assert box == pytest.approx(tuple(truth), abs=1e-3) and score > 0.99
    # Frames of another size: boxes scaled back into that frame's pixels.
    (box, _), _ = sorted(decode(out, 0.5, scale=(2.5, 3.0)), key=lambda d: d[0][0])
    assert box == pytest.approx((100.0, 60.0, 175.0, 420.0), abs=1e-3)
    # An empty frame: no peaks.
    assert decode(np.concatenate([_logit(np.full((1, 20, 32), 0.01)), reg * 0]), 0.35) == []


def test_loss_is_lower_for_the_right_answer():
    boxes = np.array([[40.0, 20.0, 70.0, 140.0]], np.float32)
    heat, reg, mask = (torch.from_numpy(a)[None] for a in targets(boxes))
    right = torch.cat([torch.logit(heat.clamp(1e-3, 1 - 1e-3)), reg], 1)
    wrong = torch.cat([torch.logit(heat.flip(-1).clamp(1e-3, 1 - 1e-3)), reg + 1.0], 1)
    lh_r, lr_r = loss(right, heat, reg, mask)
    lh_w, lr_w = loss(wrong, heat, reg, mask)
    assert lh_r < lh_w and lr_r == pytest.approx(0.0, abs=1e-6) and lr_w == pytest.approx(1.0)


def test_matching_and_average_precision():
    truth = np.array([[0, 0, 10, 20], [50, 0, 60, 20]], np.float32)
    dets = [((0, 0, 10, 20), 0.9), ((1, 0, 11, 20), 0.8), ((100, 0, 110, 20), 0.7)]
    tp, hit = match(dets, truth)
    assert tp == [True, False, False] and hit.tolist() == [True, False]  # one box, one match
    assert average_precision([0.9, 0.8], [True, True], 2) == pytest.approx(1.0)
    assert average_precision([0.9, 0.8], [False, True], 2) == pytest.approx(0.25)
    s = summarize([(dets, truth)], threshold=0.75)
    assert s["recall"] == 0.5 and s["precision"] == 0.5 and s["false_alarms_per_frame"] == 1.0


def test_duplicate_boxes_on_one_person_are_merged_and_scored_both_ways():
    from types import SimpleNamespace

    from groundstation.evaluation.people import score_detector
    from groundstation.perception.people import Detection, PersonDetector, merge_duplicates
    body, part, other = (100.0, 10.0, 160.0, 150.0), (104.0, 14.0, 160.0, 140.0), \
        (170.0, 10.0, 230.0, 150.0)
    kept = merge_duplicates([Detection(part, 0.6), Detection(body, 0.8), Detection(other, 0.5)])
    assert sorted(d.box for d in kept) == [body, other]  # the best of the pair, and the other

    class Twice(PersonDetector):  # each person boxed twice, as a near one is by the heat map
        name, tight = "twice", True

        def __call__(self, image):
            return [Detection(body, 0.9), Detection(part, 0.7)]

    frames = SimpleNamespace(images=[np.zeros((160, 256, 3), np.uint8)] * 4,
                             boxes=[np.array([body], np.float32)] * 4)
    r = score_detector(Twice(), frames)
    assert r["recall"] == 1.0 and r["false_alarms_per_frame"] == 1.0
    assert r["merged"]["recall"] == 1.0 and r["merged"]["false_alarms_per_frame"] == 0.0


@pytest.fixture(scope="module")
def people_sets(tmp_path_factory):
    root = tmp_path_factory.mktemp("people")
    train, val = root / "train", root / "val"
    assert pdata.generate(train, ["maps/lab.yaml"], 90, seed=1) == 90
    assert pdata.generate(val, ["maps/office.yaml"], 30, seed=2) == 30
    return train, val


def test_people_set_format_resume_and_loader(people_sets, tmp_path):
    train, _ = people_sets
    names, boxes = pdata.read_frames(train)
    assert len(names) == 90 and sum(len(b) for b in boxes.values()) > 20
    assert any(not b for b in boxes.values())  # frames without people are in the set too
    frames = pdata.PeopleFrames(train)
    assert frames.images.shape == (90, 160, 256, 3)
    for b in frames.boxes:
        assert ((b[:, 2] > b[:, 0]) & (b[:, 3] - b[:, 1] >= pdata.MIN_BOX_H)).all()
    # Resumed from a partial world: the same frames as one run.
    part = tmp_path / "part"
    pdata.generate(part, ["maps/lab.yaml"], 70, seed=1)
    pdata.generate(part, ["maps/lab.yaml"], 90, seed=1)
    assert (part / "boxes.csv").read_text() == (train / "boxes.csv").read_text()
    # A user's frames of another size load scaled; a box on an unknown frame is refused.
    import cv2
    user = tmp_path / "user"
    (user / "frames").mkdir(parents=True)
    cv2.imwrite(str(user / "frames" / "a.png"), np.zeros((480, 640, 3), np.uint8))
    (user / "frames.csv").write_text("frame\na.png\n")
    (user / "boxes.csv").write_text("frame,x0,y0,x1,y1\na.png,64,48,128,480\n")
    f = pdata.PeopleFrames(user)
    assert f.boxes[0].tolist() == [[25.6, 16.0, 51.2, 160.0]]
    (user / "boxes.csv").write_text("frame,x0,y0,x1,y1\nb.png,1,2,3,4\n")
    with pytest.raises(Exception, match="not in frames.csv"):
        pdata.read_frames(user)


def test_hard_frames_are_close_up_to_a_wall_or_a_box_face(tmp_path):
    from groundstation.maps import load_map
    from groundstation.training.depth_data import random_obstacles
    from groundstation.training.heading_data import walking_world
    lab = load_map("maps/lab.yaml")
    rng = np.random.default_rng(4)
    world = walking_world(lab, 7, rng, obstacles=random_obstacles(lab, rng, 4))
    try:
        walls = at_box = 0
        for _ in range(80):
            pose = pdata.close_up_pose(lab, world, rng)
            if pose is None:
                continue
            x, y, z, _ = pose
            assert lab.is_free(x, y, margin=0.07) and not world.collision(x, y, z)
            if any(b.min[0] - 1.5 < x < b.max[0] + 1.5 and b.min[1] - 1.5 < y < b.max[1] + 1.5
                   for b in world.obstacles):
                at_box += 1  # in front of a box face, near its middle or off its edge
            else:  # a wall (or whatever else) 0.1-1.2 m along the camera's axis
                assert 0.09 <= world.along(*pose) <= 1.21
                walls += 1
        assert walls >= 12 and at_box >= 20, (walls, at_box)
    finally:
        world.close()
    # A set of them: written like any other, its share recorded.
    out = tmp_path / "hard"
    assert pdata.generate(out, ["maps/lab.yaml"], 30, seed=3, hard=1.0) == 30
    import json
    assert json.loads((out / "info.json").read_text())["hard"] == 1.0
    assert len(pdata.PeopleFrames(out)) == 30


def test_a_tiny_training_run_lowers_the_loss_and_loads_as_a_detector(people_sets, tmp_path,
                                                                     monkeypatch):
    from argparse import Namespace

    from groundstation.perception.people import LearnedDetector, make_detector
    from groundstation.training.train_people import train as train_people
    train, val = people_sets
    args = Namespace(data=[train], val=val, out=tmp_path / "p.pt", width=16, epochs=2,
                     steps_per_epoch=12, batch=8, lr=3e-3, seed=0, augment=True, threads=1,
                     resume=False, quiet=True)
    train_people(args)
    import json
    hist = json.loads(torch.load(tmp_path / "p.pt.state", weights_only=True)["history"])
    assert len(hist) == 2 and hist[1]["train_heat_loss"] < hist[0]["train_heat_loss"]
    det = make_detector(str(tmp_path / "p.pt"))
    assert isinstance(det, LearnedDetector)
    found = det(np.zeros((480, 640, 3), np.uint8))  # any frame size
    assert all(0 <= d.box[0] <= d.box[2] <= 640 and 0 <= d.box[1] <= d.box[3] <= 480 for d in found)
    # Resumable: a third epoch continues from the state.
    args.epochs, args.resume = 3, True
    train_people(args)
    hist = json.loads(torch.load(tmp_path / "p.pt.state", weights_only=True)["history"])
    assert [h["epoch"] for h in hist] == [1, 2, 3]
    # Fine-tuned from it (--init): its weights to start from, or a one-line refusal.
    from groundstation.errors import UsageError
    from groundstation.perception import checkpoint
    start = checkpoint.load(tmp_path / "p.pt")[1]["state_dict"]
    seen = {}
    real = torch.nn.Module.load_state_dict
    def spy(self, state, *a, **k):
        seen["state"] = state
        return real(self, state, *a, **k)
    tuned = Namespace(**{**vars(args), "out": tmp_path / "q.pt", "epochs": 1, "resume": False,
                         "init": str(tmp_path / "p.pt")})
    monkeypatch.setattr(torch.nn.Module, "load_state_dict", spy)
    train_people(tuned)
    monkeypatch.undo()
    assert all(torch.equal(seen["state"][k], v) for k, v in start.items())
    with pytest.raises(UsageError, match="same --width"):
        train_people(Namespace(**{**vars(tuned), "width": 32}))


def test_near_frames_come_from_close_to_a_walker():
    from groundstation.maps import load_map
    from groundstation.sim.world import MapWorld
    m = load_map("maps/lab.yaml")
    world = MapWorld(m, 7, people=[(((2.0, 0.0), (20.0, 0.0)), 1.0)])
    rng = np.random.default_rng(4)
    try:
        dist = {1.0: [], 0.0: []}
        for k in range(150):
            world.advance_to(0.1 * k)
            (wx, wy, _), = world.people_states()
            for frac, into in dist.items():
                pose = pdata._camera_pose(m, world, rng, frac)
                if pose is not None:
                    into.append(math.hypot(pose[0] - wx, pose[1] - wy))
    finally:
        world.close()
    near, far = np.array(dist[1.0]), np.array(dist[0.0])
    close = (near >= pdata.MIN_DISTANCE_M - 1e-9) & (near <= 1.2 + 1e-9)
    assert close.mean() > 0.6  # (a fifth are from anywhere, which may be anything)
    assert np.mean(far < 1.2 - 1e-9) < 0.15 and close.mean() > 0.6 + np.mean(far <= 1.2)


def test_a_near_set_is_close_up(tmp_path):
    out = tmp_path / "near"
    assert pdata.generate(out, ["maps/lab.yaml"], 60, seed=3, near=1.0) == 60
    names, boxes = pdata.read_frames(out)
    labelled = [b for b in boxes.values() if b]
    assert len(labelled) > 30  # most frames hold the walker they were taken near
    tall = [y1 - y0 for bs in labelled for (x0, y0, x1, y1) in bs]
    assert np.median(tall) > 100  # close: a person 0.6-1.2 m off fills most of the height


def test_detector_files_that_are_wrong_fail_in_one_line(tmp_path):
    from groundstation.errors import UsageError
    from groundstation.perception.people import make_detector
    with pytest.raises(UsageError, match="no such"):
        make_detector(str(tmp_path / "none.pt"))
    (tmp_path / "junk.pt").write_bytes(b"not a model")
    with pytest.raises(UsageError):
        make_detector(str(tmp_path / "junk.pt"))
    from groundstation.perception import checkpoint
    checkpoint.save(tmp_path / "small.pt", "people", PeopleNet(32), {"width": 16})
    with pytest.raises(UsageError, match="shape|missing|unexpected"):
        make_detector(str(tmp_path / "small.pt"))


def test_people_found_bring_the_windows_they_cover_nearer():
    from groundstation.perception import ObstacleModel
    from groundstation.perception.fusion import WithPeople, nearer_with_people
    from groundstation.perception.people import Detection, PersonDetector
    from groundstation.types import Frame, WindowDistances

    w, h, f = 256, 160, 128.0  # 90° across 256 px: a focal length of 128 px
    # (seen, boxes, expected). A whole person 140 px tall: 128 × 1.75 / 140 = 1.6 m. Left of
    # the middle: the left and centre windows (they overlap). Across the middle: on the side of
    # the box's centre, so the drone passes on the other. Filling the middle half: all three.
    # Cut by the top and bottom: the range from the width (128 × 0.5 / 100 = 0.64 m); a nearer
    # window keeps its own distance.
    cases = [((3.0, 3.0, 3.0), (70, 10, 106, 150), (1.6, 1.6, 3.0)),
             ((3.0, 3.0, 3.0), (100, 10, 136, 150), (1.6, 1.6, 3.0)),
             ((3.0, 3.0, 3.0), (122, 10, 158, 150), (3.0, 1.6, 1.6)),
             ((3.0, 3.0, 3.0), (60, 10, 200, 150), (1.6, 1.6, 1.6)),
             ((3.0, 3.0, 3.0), (200, 10, 236, 150), (3.0, 3.0, 1.6)),
             ((2.0, 0.5, 2.0), (20, 0, 120, 160), (0.64, 0.5, 2.0))]
    for seen, box, expected in cases:
        assert nearer_with_people(seen, [box], w, h, 90.0) == pytest.approx(expected), box
    assert nearer_with_people((2.0, 1.0, 0.8), [], w, h, 90.0) == (2.0, 1.0, 0.8)

    class Network(ObstacleModel):
        name = "net"

        def __call__(self, frame):
            return WindowDistances(frame.t, 2.5, 2.5, 2.5, "net")

    class OnePerson(PersonDetector):
        name = "one"

        def __call__(self, image):
            return [Detection((200.0, 0.0, 250.0, 160.0), 0.9)]

    model = WithPeople(Network(), OnePerson())
    d = model(Frame(7.5, np.zeros((h, w, 3), np.uint8), 0, "test"))
    assert (d.t, d.source, model.name) == (7.5, "net", "net+one")
    assert d.as_tuple() == pytest.approx((2.5, 2.5, f * 0.5 / 50))  # 1.28 m, right window
    assert d.people == (False, False, True)  # and says where the person is (control/closing.py)
    # ... and where they stand, for the controller's memory: 1.28 m, the box's centre 97 px
    # right of the middle: atan(97 / 128) = 37.2° right (negative: left is positive).
    ((r, bearing),) = d.people_at
    assert r == pytest.approx(1.28) and math.degrees(bearing) == pytest.approx(-37.16, abs=0.01)
