"""Heading-direction estimation: the label convention, the thesis's networks, losses and
metrics, augmentation, the data set, a tiny training run, evaluation, checkpoints."""
import math
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest
import torch

from groundstation.maps import load_map
from groundstation.perception import checkpoint
from groundstation.perception.heading import (HeadingEstimator, HeadingNet, angle_diff,
                                              metrics, mirror, random_triplets,
                                              supervised_loss, temporal_triplet_loss, unit)
from groundstation.training import heading_data as hd
from groundstation.training.train_heading import augment, train

ROOT = Path(__file__).resolve().parent.parent
LAB = ROOT / "maps" / "lab.yaml"


# ------------------------------------------------------------------ the convention
@pytest.mark.parametrize("walk_deg, expected_deg, name", [
    (0, 90, "N: walking the way the camera looks (away)"),
    (-90, 0, "E: walking to the camera's right"),
    (90, 180, "W: walking to the camera's left"),
    (180, -90, "S: walking towards the camera"),
    (-45, 45, "NE"), (135, -135, "SW")])
def test_label_convention_table_4_1(walk_deg, expected_deg, name):
    # The camera looks along +x; a person walking ``walk_deg`` in the map frame.
    got = math.degrees(hd.camera_heading(math.radians(walk_deg), 0.0))
    assert angle_diff(math.radians(got), math.radians(expected_deg)) < 1e-9, name
    # Turning camera and walker together leaves the label alone.
    got2 = math.degrees(hd.camera_heading(math.radians(walk_deg + 70), math.radians(70)))
    assert angle_diff(math.radians(got2), math.radians(expected_deg)) < 1e-9


@pytest.mark.parametrize("direction, label_deg", [((1, 0), 90), ((0, -1), 0), ((0, 1), 180)])
def test_a_simulated_figure_gets_its_label(direction, label_deg):
    """A figure in the world walking east/south/north of a camera looking +x: the world's own
    view of it (box, walking direction) gives the thesis's label."""
    from groundstation.sim.world import MapWorld
    m = load_map(LAB)
    start = np.array([8.0, 0.0])
    path = [tuple(start), tuple(start + 1.0 * np.array(direction))]
    world = MapWorld(m, 3, people=[(path, 0.0001)])
    try:
        world.walkers[0].travelled = world.walkers[0].offset = 0.0
        world.advance_to(0.05)  # the figure is placed on the next people step
        (view,) = world.person_views(5.5, 0.0, 1.0, 0.0)
        assert view.visible and view.box[0] < 128 < view.box[2]  # straight ahead, centred
        label = math.degrees(hd.camera_heading(view.heading, 0.0))
        assert abs(((label - label_deg) + 180) % 360 - 180) < 1.0
        # The box is where the person is drawn: yaw the camera left, the box moves right.
        (right,) = world.person_views(5.5, 0.0, 1.0, 20.0)
        assert (right.box[0] + right.box[2]) / 2 > (view.box[0] + view.box[2]) / 2 + 30
    finally:
        world.close()


# ------------------------------------------------------------------ metrics and losses
def test_angle_diff_wraps_into_0_pi():
    assert angle_diff(math.pi - 0.1, -math.pi + 0.1) == pytest.approx(0.2)
    assert angle_diff(0.0, 2 * math.pi) == pytest.approx(0.0, abs=1e-12)
    assert angle_diff(0.0, math.pi) == pytest.approx(math.pi)
    assert angle_diff(-3.0, 3.0) == pytest.approx(2 * math.pi - 6.0)
    a = np.random.default_rng(0).uniform(-10, 10, (2, 1000))
    d = angle_diff(a[0], a[1])
    assert (d >= 0).all() and (d <= math.pi + 1e-12).all()


def test_metrics_acc_is_within_pi_over_8():
    truth = np.array([0.0, 0.0, 0.0, 1.0])
    pred = unit(np.array([0.1, math.pi / 8 - 1e-6, math.pi / 8 + 0.01, 1.0 + math.pi]))
    m = metrics(pred, truth)
    assert m["acc"] == pytest.approx(0.5)
    assert m["angle_diff_rad"] == pytest.approx((0.1 + math.pi / 8 - 1e-6 + math.pi / 8 + 0.01
                                                 + math.pi) / 4)
    assert metrics(unit(truth), truth)["mse"] == pytest.approx(0.0, abs=1e-12)


def test_a_model_that_tells_only_front_from_back_is_named():
    """The state every heading run starts in (docs/results-heading.md): the answer lies on the
    N-S axis, right for front and back views, wrong for side views."""
    from groundstation.perception.heading import front_back_only
    from groundstation.training.train_heading import front_back_only_warning
    rng = np.random.default_rng(0)
    truth = rng.uniform(-math.pi, math.pi, 4000)
    collapsed = np.stack([np.zeros_like(truth), np.sign(np.sin(truth))], 1)  # N or S only
    m = metrics(collapsed, truth)
    assert m["side_acc"] == 0.0 and m["axis_acc"] == pytest.approx(1.0)
    assert front_back_only(m["side_acc"], m["axis_acc"])
    good = metrics(unit(truth + rng.normal(0, 0.1, truth.shape)), truth)
    assert good["side_acc"] > 0.9 and good["axis_acc"] > 0.9
    assert not front_back_only(good["side_acc"], good["axis_acc"])
    north = metrics(unit(np.array([2.0])), np.array([2.0]))  # no side view in the set
    assert north["side_acc"] is None and not front_back_only(north["side_acc"], north["axis_acc"])
    line = front_back_only_warning({"val_side_acc": m["side_acc"], "val_axis_acc": m["axis_acc"]})
    assert line.startswith("warning:") and "--estimator ssl" in line and "0 %" in line
    assert front_back_only_warning({"val_side_acc": 0.8, "val_axis_acc": 0.9}) is None
    assert front_back_only_warning({}) is None  # a run from before these keys


def test_mirror_flips_the_angle():
    for a, b in [(0.0, math.pi), (math.pi / 2, math.pi / 2), (-math.pi / 2, -math.pi / 2),
                 (math.pi / 4, 3 * math.pi / 4), (-math.pi / 4, -3 * math.pi / 4)]:
        assert angle_diff(mirror(a), b) < 1e-9
    img = np.zeros((96, 96, 3), np.uint8)
    img[:, :20] = 255  # bright on the left
    out, alpha = augment(img, 0.3, 64, np.random.default_rng(0), flip=True)
    assert angle_diff(alpha, math.pi - 0.3) < 1e-9
    assert out[:, -5:].mean() > out[:, :5].mean() + 100  # the bright side moved right
    same, alpha2 = augment(img, 0.3, 64, np.random.default_rng(0), flip=False)
    assert alpha2 == 0.3 and same[:, :5].mean() > same[:, -5:].mean() + 100


def test_temporal_triplet_loss_on_hand_made_sequences():
    # Predictions drifting steadily with time: nearer in time is nearer in output, no loss.
    smooth = torch.tensor([[math.cos(a), math.sin(a)] for a in np.linspace(0, 1, 8)])
    triplets = [(0, 1, 2), (0, 3, 7), (2, 4, 6)]
    assert temporal_triplet_loss(smooth, triplets, eps=0.005).item() == 0.0
    # x_j far from x_i but x_k back at x_i: Ω(i,j) − Ω(i,k) − ε = ½·4 − 0 − ε.
    jumpy = torch.tensor([[1.0, 0.0], [-1.0, 0.0], [1.0, 0.0]])
    assert temporal_triplet_loss(jumpy, [(0, 1, 2)], eps=0.005).item() == pytest.approx(2 - 0.005)
    # ε forgives a small inversion.
    small = torch.tensor([[0.0, 0.0], [0.05, 0.0], [0.04, 0.0]])
    assert temporal_triplet_loss(small, [(0, 1, 2)], eps=0.005).item() == 0.0
    t = random_triplets(10, 50, np.random.default_rng(0))
    assert (t[:, 0] < t[:, 1]).all() and (t[:, 1] < t[:, 2]).all() and t.max() < 10


def test_supervised_loss_is_eq_3_1():
    pred, y = torch.tensor([[1.0, 0.0], [0.0, 0.0]]), torch.tensor([[0.0, 0.0], [0.0, 2.0]])
    assert supervised_loss(pred, y).item() == pytest.approx((1 + 4) / (2 * 2))


# ------------------------------------------------------------------ the networks
@pytest.mark.parametrize("extractor", ["base", "mobile"])
@pytest.mark.parametrize("estimator", ["vanilla", "rnn", "ssl"])
@pytest.mark.parametrize("size", [64, 192])
def test_networks_give_256_features_and_two_outputs(extractor, estimator, size):
    net = HeadingNet(extractor, estimator, size).eval()
    x = torch.rand(2, 3, size, size)
    assert net.extractor(x).shape == (2, 256)
    assert net(x).shape == (2, 2)


def test_table_3_1_and_3_2_at_192():
    base = HeadingNet("base", "vanilla", 192).extractor
    convs = [m for m in base.modules() if isinstance(m, torch.nn.Conv2d)]
    assert [(c.in_channels, c.out_channels, c.kernel_size[0], c.stride[0], c.padding[0])
            for c in convs] == [(3, 32, 3, 2, 1), (32, 32, 5, 3, 1), (32, 64, 5, 3, 0),
                                (64, 64, 3, 3, 1), (64, 256, 4, 1, 0)]
    mobile = HeadingNet("mobile", "vanilla", 192).extractor
    depthwise = [m for m in mobile.modules() if isinstance(m, torch.nn.Conv2d) and m.groups > 1]
    assert len(depthwise) == 11
    assert [c.stride[0] for c in depthwise] == [1, 2, 1, 2, 1, 2, 1, 2, 1, 2, 1]
    assert mobile.conv2.kernel_size == (3, 3)  # 3×3×256 → 1×1×256
    bns = [m for m in mobile.modules() if isinstance(m, torch.nn.BatchNorm2d)]
    assert all(b.eps == 1e-3 for b in bns)


# ------------------------------------------------------------------ data, training, eval
@pytest.fixture(scope="module")
def tiny_set(tmp_path_factory):
    out = tmp_path_factory.mktemp("heading") / "set"
    n = hd.generate(out, [str(LAB)], 72, seed=5, seq_frames=12, balance=False)
    assert n == 72
    return out


def test_dataset_format_and_loader(tiny_set):
    crops = hd.HeadingCrops(tiny_set)
    assert len(crops) == 72 and crops.images.shape == (72, 96, 96, 3)
    assert (np.abs(crops.heading) <= math.pi).all() and (np.abs(crops.bearing) < 0.9).all()
    for seq in crops.sequences:  # ordered per actor
        steps = [crops.rows[i].seq for i in seq]
        assert steps == sorted(steps) and len({crops.rows[i].actor for i in seq}) == 1
    # Resumable: asking for more adds to the set, numbering actors on.
    n = hd.generate(tiny_set, [str(LAB)], 80, seed=5, seq_frames=12, balance=False)
    assert n == 80 and len(hd.read_rows(tiny_set)) == 80


def test_balanced_crops_show_every_direction(tmp_path):
    """Side views are rare in corridors; the generator flattens the 8 compass bins."""
    import yaml
    from groundstation.mapgen import generate
    hall = tmp_path / "hall.yaml"
    hall.write_text(yaml.safe_dump(generate(3, 8, widths=(5.0, 6.0))))
    hd.generate(tmp_path / "set", [str(hall)], 120, seed=4, seq_frames=12)
    shown = np.bincount([hd._bin(r.heading + r.bearing) for r in hd.read_rows(tmp_path / "set")],
                        minlength=8)
    assert shown.sum() == 120 and shown.min() >= 8 and shown.max() <= 2.5 * shown.min()


def test_a_users_own_crops_load(tmp_path):
    import cv2
    (tmp_path / "crops").mkdir()
    cv2.imwrite(str(tmp_path / "crops" / "a.png"), np.full((120, 50, 3), 128, np.uint8))
    (tmp_path / "labels.csv").write_text("crop,actor,seq,heading_rad\na.png,0,0,1.5708\n")
    crops = hd.HeadingCrops(tmp_path)
    assert crops.images.shape == (1, 96, 96, 3) and crops.bearing[0] == 0.0
    (tmp_path / "labels.csv").write_text("crop,heading_rad\na.png,1\n")
    with pytest.raises(Exception, match="missing columns"):
        hd.HeadingCrops(tmp_path)


def _args(data, out, **kw):
    base = dict(data=[data], val=None, out=str(out), extractor="base", estimator="ssl",
                labeled_fraction=1.0, size=64, epochs=4, steps_per_epoch=6, batch=16,
                sequence=8, triplets=16, lam=0.005, epsilon=0.005, lr=2e-3, seed=0, threads=0,
                resume=False, quiet=True)
    base.update(kw)
    return SimpleNamespace(**base)


def test_tiny_training_lowers_the_loss_and_evaluates(tiny_set, tmp_path, capsys):
    out = tmp_path / "h.pt"
    # Unaugmented, a few steps must fit the crops better.
    best = train(_args(tiny_set, out, extractor="mobile", val=[tiny_set], epochs=3,
                       steps_per_epoch=15, augment=False))
    model, ck = checkpoint.load(out, expect="heading")
    import json
    history = json.loads(torch.load(f"{out}.state", weights_only=True)["history"])
    assert len(history) == 3
    assert history[-1]["train_loss"] < history[0]["train_loss"] - 0.05, history
    assert ck["config"] == {"extractor": "mobile", "estimator": "ssl", "size": 64}
    assert best["val_loss"] == min(r["val_loss"] for r in history)
    assert all(r["train_unsupervised"] is not None for r in history)
    from groundstation.training.eval_heading import run
    result = run(SimpleNamespace(model=str(out), data=[tiny_set], frames=None, maps=None,
                                 seed=0, backend="torch"))
    for key in ("angle_diff_rad", "acc", "mse", "fps"):
        assert key in result
    assert 0 <= result["angle_diff_rad"] <= math.pi and result["crops"] == len(hd.read_rows(tiny_set))


def test_the_estimator_takes_the_bearing_off(tmp_path):
    """A crop seen 20° right of the axis shows the heading + 20°; the estimator answers in the
    camera's frame."""
    net = HeadingNet("base", "vanilla", 64)
    out = tmp_path / "h.pt"
    checkpoint.save(out, "heading", net, {"extractor": "base", "estimator": "vanilla", "size": 64})
    est = HeadingEstimator(out, backend="torch")
    frame = np.random.default_rng(0).integers(0, 255, (160, 256, 3), dtype=np.uint8)
    f = 128.0
    u = 128 + f * math.tan(math.radians(20))
    box = (u - 20, 30, u + 20, 140)
    shown = est.shown(hd.crop_box(frame, box, margin=0.0, size=64))
    got = est(frame, box, f)
    assert angle_diff(got, math.atan2(shown[1], shown[0]) - math.radians(20)) < 1e-5


def test_heading_checkpoint_errors(tmp_path):
    from groundstation.perception.nsidora import NSIDORNet
    depth = tmp_path / "depth.pt"
    checkpoint.save(depth, "nsidora", NSIDORNet(15), {"model": "nsidora", "K": 15})
    with pytest.raises(checkpoint.CheckpointError):
        HeadingEstimator(depth)
    wrong = tmp_path / "wrong.pt"
    checkpoint.save(wrong, "heading", HeadingNet("base", "vanilla", 64),
                    {"extractor": "mobile", "estimator": "vanilla", "size": 64})
    with pytest.raises(checkpoint.CheckpointError):
        HeadingEstimator(wrong)


@pytest.mark.parametrize("detector", ["people", "hog"])
def test_unlabeled_sequences_from_a_recording(tmp_path, detector):
    """A recording of a walker: the detector (the shipped one by default, as follow uses)
    and the tracker turn it into one actor's ordered, unlabeled crops, which the loader
    reads and eval refuses to score."""
    import cv2

    from groundstation.perception.people import make_detector

    from groundstation.sim.world import MapWorld
    world = MapWorld(load_map(LAB), 1, people=[([(6.0, 0.0), (12.0, 0.0)], 0.6)])
    video = tmp_path / "walk.avi"
    writer = cv2.VideoWriter(str(video), cv2.VideoWriter_fourcc(*"MJPG"), 10, (256, 160))
    try:
        world.walkers[0].travelled = world.walkers[0].offset = 0.0
        for k in range(40):
            world.advance_to(0.05 + k / 10)
            px, py, _ = world.people_states()[0]
            writer.write(cv2.cvtColor(world.render(px - 2.6, 0.0, 1.0, 0.0), cv2.COLOR_RGB2BGR))
    finally:
        writer.release()
        world.close()
    n = hd.from_video(tmp_path / "set", str(video), fps=5.0, min_track=4,
                      detector=None if detector == "people" else make_detector(detector))
    assert n >= 6
    crops = hd.HeadingCrops(tmp_path / "set")
    assert np.isnan(crops.heading).all() and len(crops.sequences) >= 1
    assert [crops.rows[i].seq for i in crops.sequences[0]] == list(range(len(crops.sequences[0])))
    with pytest.raises(Exception, match="no labeled crops"):
        train(_args(tmp_path / "set", tmp_path / "h.pt", val=[tmp_path / "set"]))
