"""NSIDORA: discretizations, decoders, the network, labels, training (also under DDP)."""
import math
import os
import subprocess
import sys
from types import SimpleNamespace

import numpy as np
import pytest
import torch

from groundstation.maps import load_map
from groundstation.perception import checkpoint
from groundstation.perception.discretization import Discretization
from groundstation.perception.nsidora import (NSIDORA, WINDOWS, CoralBlock, NSIDORNet,
                                              TwoStreamNet, ordinal_loss)
from groundstation.perception.windows import windows_of
from groundstation.sim.world import MapWorld
from groundstation.training.depth_data import DepthFrames, generate
from groundstation.training.depth_metrics import evaluate_predictions
from groundstation.types import Frame


# ---------------------------------------------------------------------- discretizations
def test_nsid_thresholds_follow_equation_3():
    d = Discretization("nsid")
    e = d.edges_m
    assert len(e) == d.K + 1 and e[0] == 0.0 and e[-1] == 10.0
    assert e[1] == pytest.approx(d.d_low) and e[d.K - 1] == pytest.approx(d.d_high)
    ratios = np.diff(np.log(d.thresholds[1:d.K]))
    assert np.allclose(ratios, ratios[0])  # log-uniform in the offset space (d + Δ)
    assert d.thresholds[1] == pytest.approx(1.0)  # d_L + Δ = 1, as in the paper
    assert np.all(np.diff(e[1:d.K]) > 0) and np.all(np.diff(np.diff(e[1:d.K])) > 0)  # widening


def test_other_strategies():
    ud, sid, nud = Discretization("ud"), Discretization("sid"), Discretization("nud")
    assert np.allclose(np.diff(ud.edges_m), 10.0 / 15)
    assert np.allclose(np.diff(np.log(sid.thresholds)), np.log(sid.thresholds[1] / sid.thresholds[0]))
    mid = np.diff(nud.edges_m[1:nud.K])
    assert np.allclose(mid, mid[0]) and nud.edges_m[1] == pytest.approx(0.5)
    with pytest.raises(ValueError):
        Discretization("nsid", d_low=3.0, d_high=2.0)


@pytest.mark.parametrize("strategy", ["nsid", "nud", "sid", "ud"])
def test_classes_at_thresholds_and_beyond_the_range(strategy):
    d = Discretization(strategy)
    e = d.edges_m
    for k in range(1, d.K):
        assert d.classify(e[k]) == k  # a value on a threshold belongs to the interval above
        assert d.classify(e[k] - 1e-6) == k - 1
    assert d.classify(-3.0) == 0 and d.classify(0.0) == 0  # below D_0
    assert d.classify(50.0) == d.K - 1 and d.classify(math.inf) == d.K - 1  # above D_K
    t = d.targets([e[3], 50.0, -1.0])
    assert t.shape == (3, d.K - 1)
    assert t[0].tolist() == [1, 1, 1] + [0] * (d.K - 4)
    assert t[1].all() and not t[2].any()


def test_decoders_agree_on_consistent_labels_and_differ_on_inconsistent_ones():
    d = Discretization()
    mids = d.midpoints_m()
    for c in range(d.K):
        labels = torch.tensor([1.0] * c + [0.0] * (d.K - 1 - c))
        assert float(d.decode_dorn(labels)) == pytest.approx(mids[c])
        assert float(d.decode_penalty(labels)) == pytest.approx(mids[c], abs=1e-5)
    bad = torch.tensor([1, 1, 0, 1, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0], dtype=torch.float32)
    assert float(d.decode_dorn(bad)) == pytest.approx(mids[3])  # counts three
    pen = float(d.decode_penalty(bad))
    assert mids[2] < pen < mids[3]  # the late 1 counts half
    worse = torch.tensor([1, 0, 0, 0, 1, 1, 1, 0, 0, 0, 0, 0, 0, 0], dtype=torch.float32)
    assert float(d.decode_penalty(worse)) < float(d.decode_dorn(worse))
    probs = torch.tensor([0.9, 0.8, 0.6, 0.4, 0.1] + [0.05] * 9)
    assert float(d.decode_coral(probs)) == pytest.approx(mids[3])


def _penalty_step_by_step(d: Discretization, labels: np.ndarray) -> np.ndarray:
    """Eq. 10 as its docstring says it, one threshold at a time, in float32."""
    mids = d.midpoints_m().astype(np.float32)
    out = np.empty(labels.shape[:-1], np.float32)
    for idx in np.ndindex(out.shape):
        total, w = np.float32(mids[0]), np.float32(1.0)
        for k, passed in enumerate(labels[idx]):
            total = np.float32(total + np.float32(mids[k + 1] - mids[k]) * np.float32(passed) * w)
            w = np.float32(min(w * (2.0 if passed else 0.5), 1.0))
        out[idx] = total
    return out


@pytest.mark.parametrize("strategy,K", [("nsid", 15), ("nud", 15), ("sid", 5), ("ud", 40)])
def test_penalty_decoder_is_eq_10_to_the_bit_on_any_label_vector(strategy, K):
    d = Discretization(strategy, K)
    rng = np.random.default_rng(K)
    for p in (0.1, 0.5, 0.9):  # mostly 0s, mixed, mostly 1s: long runs and many flips
        labels = rng.random((50, 3, K - 1)) < p
        assert np.array_equal(d.decode_penalty(labels), _penalty_step_by_step(d, labels))
    one = np.array([True, False, True] + [False] * (K - 4))
    assert np.array_equal(d.decode_penalty(one), _penalty_step_by_step(d, one[None])[0])


# ---------------------------------------------------------------------- the networks
def test_nsidor_net_shapes_and_windows():
    net = NSIDORNet(15).eval()
    x = torch.rand(2, 3, 160, 256)
    with torch.no_grad():
        assert net.features(x).shape == (2, 128, 5, 8)  # the paper's 128×5×8
        out = net(x)
    assert out.shape == (2, 3, 14)
    assert WINDOWS == ((0, 4), (2, 6), (4, 8))  # overlapping 128×5×4 windows
    assert all(h.fc.in_features == 128 * 5 * 4 for h in net.heads)
    loss = ordinal_loss(out, torch.ones_like(out))
    assert loss.item() > 0


def test_the_column_head_reads_each_feature_map_column_and_leaves_the_flights_graph_alone():
    torch.manual_seed(0)
    net = NSIDORNet(15, columns=True).eval()
    x = torch.rand(2, 3, 160, 256)
    with torch.no_grad():
        windows, columns = net(x, columns=True)
        assert torch.equal(windows, net(x))  # the flight's forward(x) is the paper's
        assert columns.shape == (2, 8, 14)
        a = net.features(x)
        a[:, :, :, 6] += 1.0  # change feature-map column 6 alone
        strips = net.column_head(a.permute(0, 3, 1, 2).flatten(2))
    moved = (strips - columns).abs().amax(dim=(0, 2))
    assert moved[6] > 0 and torch.all(moved[[0, 1, 2, 3, 4, 5, 7]] == 0)
    assert NSIDORNet(15).column_head is None  # off unless asked for: shipped shapes unchanged


def test_the_fine_variant_keeps_twice_the_columns_and_each_window_reads_only_its_own():
    torch.manual_seed(0)
    net = NSIDORNet(15, fine=True).eval()
    x = torch.rand(2, 3, 160, 256)
    with torch.no_grad():
        a = net.features(x)
        assert a.shape == (2, 128, 10, 16)  # the last block undivided
        out = net(x)
        assert out.shape == (2, 3, 14)
        assert all(h.fc.in_features == 128 * 10 * 8 for h in net.heads)
        windows = lambda a: torch.stack([h(a[:, :, :, 2 * c0:2 * c1].flatten(1))  # noqa: E731
                                         for h, (c0, c1) in zip(net.heads, WINDOWS)], dim=1)
        assert torch.allclose(windows(a), out, atol=1e-6)
        b = a.clone()
        b[:, :, :, 15] += 1.0  # the rightmost fine column: the right window's alone
        moved = (windows(b) - out).abs().amax(dim=(0, 2))
    assert moved[2] > 0 and torch.all(moved[:2] == 0)
    assert NSIDORNet(15).features.blocks[2].conv1.stride == (2, 2)  # the paper's, unless asked
    with pytest.raises(ValueError, match="column head"):
        NSIDORNet(15, columns=True, fine=True)


def test_a_wider_net_keeps_the_papers_windows_and_loads_back_as_saved(tmp_path):
    torch.manual_seed(0)
    net = NSIDORNet(15, width=2).eval()
    x = torch.rand(2, 3, 160, 256)
    with torch.no_grad():
        assert net.features(x).shape == (2, 256, 5, 8)  # twice the channels, the same grid
        want = net(x)
    assert want.shape == (2, 3, 14)
    assert all(h.fc.in_features == 256 * 5 * 4 for h in net.heads)
    path = tmp_path / "wide.pt"
    checkpoint.save(path, "nsidora", net, {"model": "nsidora", "K": 15, "width": 2})
    back, _ = checkpoint.load(path, expect="nsidora")
    with torch.no_grad():
        assert torch.equal(back.eval()(x), want)
    with pytest.raises(ValueError, match="width"):
        NSIDORNet(15, width=0)


def test_coral_head_is_rank_consistent():
    head = CoralBlock(10, 14)
    with torch.no_grad():
        head.steps.normal_()
        p = torch.sigmoid(head(torch.randn(50, 10)))
    assert torch.all(p[:, 1:] <= p[:, :-1] + 1e-6)


def test_two_stream_regresses_three_distances():
    net = TwoStreamNet().eval()
    with torch.no_grad():
        assert net(torch.rand(1, 3, 160, 256), torch.rand(1, 3, 160, 256)).shape == (1, 3)


def test_metrics_count_danger_safe_and_decision_areas():
    d = Discretization()
    true = np.array([0.2, 0.3, 1.0, 1.5, 5.0, 6.0])
    pred = np.array([0.25, 0.7, 1.1, 1.5, 5.5, 1.9])
    m = evaluate_predictions(pred, true, d)
    assert m["danger"]["support"] == 2 and m["danger"]["recall"] == 0.5
    assert m["danger"]["precision"] == 1.0
    assert m["safe"]["recall"] == 0.5 and m["safe"]["precision"] == 1.0
    assert m["decision_rmse_m"] == pytest.approx(math.sqrt((0.1 ** 2 + 0) / 2))


# ---------------------------------------------------------------------- data and training
@pytest.fixture(scope="module")
def tiny_set(tmp_path_factory):
    out = tmp_path_factory.mktemp("depth")
    generate(out, ["maps/lab.yaml"], 48, seed=3, clutter=False)
    return out


def test_labels_are_the_world_geometry_at_each_frame(tiny_set):
    frames = DepthFrames(tiny_set)
    assert len(frames) == 48
    lab = load_map("maps/lab.yaml")
    worlds = {}
    for i, r in enumerate(frames.rows[::6]):
        w = worlds.setdefault(r.world_seed, MapWorld(lab, r.world_seed, people=[]))
        want = w.window_distances(r.x, r.y, r.z, r.yaw)
        assert [r.left, r.centre, r.right] == pytest.approx(want, abs=2e-3)
        cols = w.column_distances(r.x, r.y, r.z, r.yaw)
        assert list(r.columns) == pytest.approx(list(np.minimum(cols, 99)), abs=5e-3)
        assert windows_of(cols) == pytest.approx(want)  # windows: minima over columns
        assert frames.image(i * 6).shape == (160, 256, 3)
    by_flight = {}
    for r in frames.rows:
        by_flight.setdefault(r.flight, []).append(r.seq)
    assert all(seqs == list(range(len(seqs))) for seqs in by_flight.values())
    assert frames.previous(1) == 0 or frames.rows[1].seq == 0


def test_a_set_made_before_the_columns_resumes_in_its_own_format(tmp_path):
    generate(tmp_path, ["maps/lab.yaml"], 8, seed=4, clutter=False)
    labels = tmp_path / "labels.csv"
    lines = labels.read_text().splitlines()
    labels.write_text("".join(",".join(line.split(",")[:13]) + "\n" for line in lines))
    generate(tmp_path, ["maps/lab.yaml"], 16, seed=4, clutter=False)
    assert {len(line.split(",")) for line in labels.read_text().splitlines()} == {13}
    frames = DepthFrames(tmp_path)
    assert len(frames) == 16 and np.isnan(frames.columns).all()
    assert np.isfinite(frames.labels).all()


def test_short_flights_give_more_views_for_the_same_frames(tmp_path):
    generate(tmp_path, ["maps/lab.yaml"], 9, seed=4, clutter=False, frames_per_flight=3)
    rows = DepthFrames(tmp_path).rows
    assert [r.seq for r in rows] == [0, 1, 2] * 3 and len({r.flight for r in rows}) == 3
    assert len({(r.x, r.y) for r in rows if r.seq == 0}) == 3  # three places, not one


def test_facing_box_flights_start_close_in_front_of_a_box():
    from groundstation.training.depth_data import facing_box_pose, random_obstacles
    lab = load_map("maps/lab.yaml")
    rng = np.random.default_rng(7)
    world = MapWorld(lab, 7, obstacles=random_obstacles(lab, rng, 4), people=[])
    assert world.obstacles
    near = []
    for _ in range(30):
        x, y, z, yaw = facing_box_pose(lab, world, rng)
        assert world.collision(x, y, z) is None
        gap = min(math.hypot(max(b.min[0] - x, 0, x - b.max[0]), max(b.min[1] - y, 0, y - b.max[1]))
                  for b in world.obstacles)
        assert 0.08 - 1e-6 <= gap <= 1.4 + 0.36  # within reach of a face (or beside its edge)
        near.append(min(world.window_distances(x, y, z, yaw)))
    assert np.mean(np.array(near) < 1.0) > 0.5  # most of them see something within a metre
    bare = MapWorld(lab, 7, people=[])
    assert facing_box_pose(lab, bare, rng) is None or bare.obstacles



def test_level_box_flights_put_the_drone_at_the_boxs_top_and_the_labels_see_it():
    from groundstation.training.depth_data import facing_box_pose, random_obstacles
    lab = load_map("maps/lab.yaml")
    rng = np.random.default_rng(8)
    world = MapWorld(lab, 8, obstacles=random_obstacles(lab, rng, 4), people=[])
    tops = {round(b.height, 6) for b in world.obstacles}
    met = cleared = 0
    for _ in range(40):
        x, y, z, yaw = facing_box_pose(lab, world, rng, level=1.0)
        top = min(tops, key=lambda h: abs(h - z))
        assert -0.03 - 1e-9 <= z - top <= 0.07 + 1e-9  # 3 cm under to 7 cm over a top
        met += z - top < 0.03  # the body (±2 cm, labels ±3 cm) meets the box
        cleared += z - top > 0.035
    assert met > 10 and cleared > 10


def test_facing_person_flights_start_near_a_person_anywhere_across_the_view():
    from groundstation.training.depth_data import _facing_person_pose
    lab = load_map("maps/lab.yaml")
    world = MapWorld(lab, 3, people=[([(2.0, 0.0), (9.0, 0.0)], 1.0)])
    world.advance_to(2.0)
    (px, py, _), = world.people_states()
    rng = np.random.default_rng(3)
    bearings = []
    for _ in range(30):
        x, y, z, yaw = _facing_person_pose(lab, world, rng)
        assert world.collision(x, y, z) is None
        assert 0.35 <= math.hypot(px - x, py - y) <= 1.65
        off = (math.degrees(math.atan2(py - y, px - x)) - yaw + 180) % 360 - 180
        bearings.append(off)
    assert max(bearings) > 30 and min(bearings) < -30  # at both edges of the view, not only ahead
    assert _facing_person_pose(lab, MapWorld(lab, 3, people=[]), rng) is None


def test_augmentation_mirrors_the_labels_and_repeats_for_a_seed(tiny_set):
    from groundstation.training.train_depth import TorchFrames
    frames = DepthFrames(tiny_set)
    torch.manual_seed(5)  # the per-process seed the draws start from
    a, b = TorchFrames(frames, False, True, 1), TorchFrames(frames, False, True, 1)
    firsts = [a[i] for i in range(6)]
    seconds = [b[i] for i in range(6)]
    for (xa, ya), (xb, yb) in zip(firsts, seconds):
        assert torch.equal(xa, xb) and torch.equal(ya, yb)  # same seed, same draws
    plain = TorchFrames(frames, False, False, 1)
    mirrored = 0
    for i, (x, y) in enumerate(firsts):
        x0, y0 = plain[i]
        swapped = torch.cat([y0[:3].flip(0), y0[3:].flip(0)])  # windows, then columns
        if torch.equal(y, swapped) and not torch.equal(y, y0):
            mirrored += 1  # left and right swapped with the picture
            assert np.corrcoef(x.flip(2).flatten(), x0.flatten())[0, 1] > 0.9
        else:
            assert torch.equal(y, y0)
        assert not torch.equal(x, x0)  # brightness, contrast and colour always move
    assert 0 < mirrored < 6
    again = [a[i] for i in range(6)]  # the next epoch draws afresh
    assert not all(torch.equal(p[0], q[0]) for p, q in zip(firsts, again))


def test_the_motion_between_two_frames_is_read_from_their_poses(tmp_path):
    header = "frame,flight,seq,t,map,world_seed,x,y,z,yaw,left,centre,right\n"
    (tmp_path / "labels.csv").write_text(
        header + "a.jpg,0,0,0.0,lab,1,0.0,0.0,1.2,90.0,1,1,1\n"
        "b.jpg,0,1,0.1,lab,1,0.05,0.02,1.2,100.0,1,1,1\n"
        "c.jpg,1,0,0.0,lab,1,3.0,3.0,0.7,-179.0,1,1,1\n"
        "d.jpg,1,1,0.2,lab,1,3.0,3.0,0.7,179.0,1,1,1\n")
    frames = DepthFrames(tmp_path)
    # facing +y, moved 2 cm ahead and 5 cm to the right (+x), turned 10° left, in 0.1 s
    assert frames.motion(1) == pytest.approx([0.2, -0.5, math.radians(100), 1.2], abs=1e-5)
    assert frames.motion(0).tolist() == pytest.approx([0, 0, 0, 1.2])  # a flight's first
    assert frames.motion(3)[2] == pytest.approx(math.radians(-2) / 0.2)  # the short way round


def test_sliding_flights_drift_sideways_and_others_keep_to_their_heading(tmp_path):
    generate(tmp_path / "slide", ["maps/lab.yaml"], 32, seed=6, clutter=False,
             frames_per_flight=4, slide=0.6)
    generate(tmp_path / "plain", ["maps/lab.yaml"], 32, seed=6, clutter=False,
             frames_per_flight=4)
    for name, most in (("slide", 0.6), ("plain", 0.0)):
        frames = DepthFrames(tmp_path / name)
        moving = np.array([frames.motion(i) for i in range(32) if frames.rows[i].seq])
        assert np.all(np.abs(moving[:, 1]) <= most + 0.05)  # poses are kept to the mm
        assert np.all(moving[:, 0] >= -0.05) and np.all(moving[:, 0] <= 0.85)
        if most:
            assert np.abs(moving[:, 1]).max() > 0.1


def test_the_motion_input_variant_sees_the_previous_frame_and_the_motion():
    torch.manual_seed(0)
    net = NSIDORNet(15, motion=True).eval()
    x, prev = torch.rand(2, 3, 160, 256), torch.rand(2, 3, 160, 256)
    m = torch.tensor([[0.3, 0.0, 0.0, 1.0], [0.3, 0.0, 0.0, 1.0]])
    with torch.no_grad():
        out = net(x, prev, m)
        assert out.shape == (2, 3, 14)
        assert not torch.equal(out, net(x, x, m))  # the previous frame counts
        assert not torch.equal(out, net(x, prev, m * 2))  # and so does the motion
    assert net.features.pre[0].in_channels == 3 + 3 + 4
    assert NSIDORNet(15).features.pre[0].in_channels == 3  # the paper's, unless asked


def test_motion_augmentation_mirrors_the_sideways_speed_and_the_turn(tmp_path):
    from groundstation.training.train_depth import TorchFrames
    generate(tmp_path, ["maps/lab.yaml"], 12, seed=7, clutter=False, frames_per_flight=4,
             slide=0.5)
    frames = DepthFrames(tmp_path)
    torch.manual_seed(5)
    aug = TorchFrames(frames, False, True, 1, motion=True)
    plain = TorchFrames(frames, False, False, 1, motion=True)
    mirrored = 0
    for i in range(12):
        x, prev, m, y = aug[i]
        x0, prev0, m0, y0 = plain[i]
        if not torch.equal(y, y0):
            mirrored += 1
            assert torch.equal(m, m0 * torch.tensor([1.0, -1.0, -1.0, 1.0]))
            assert np.corrcoef(prev.flip(2).flatten(), prev0.flatten())[0, 1] > 0.9
        else:
            assert torch.equal(m, m0)
            assert np.corrcoef(prev.flatten(), prev0.flatten())[0, 1] > 0.9
    assert 0 < mirrored < 12
    assert [r.seq for r in frames.rows[4:6]] == [0, 1]
    assert torch.equal(plain[4][1], plain[4][0])  # a flight's first frame: itself before
    assert torch.equal(plain[5][1], plain[4][0])


def _args(data, out, **kw):
    base = dict(data=[str(data)], out=str(out), discretization="nsid", head="ordinal",
                model="nsidora", epochs=1, batch=8, lr=2e-3, seed=0, workers=0, bf16=False,
                max_steps=0, resume=False, quiet=True, init=None, column_weight=0.0,
                motion=False, fine=False, width=1, correlate=False)
    base.update(kw)
    return SimpleNamespace(**base)


def test_data_loader_processes_default_to_none_for_one_core_ranks_and_obey_workers():
    from groundstation.training.train_depth import loader_workers
    assert loader_workers(None, 1, 2) == 0  # torchrun on 2 cores: load inside each rank
    assert loader_workers(None, 1, 1) == 1  # one process, one core: a loader as before
    assert loader_workers(None, 4, 2) == 1
    assert loader_workers(3, 1, 2) == 3  # asked for: obeyed


def test_a_tiny_training_run_lowers_the_loss_and_keeps_a_loadable_checkpoint(tiny_set, tmp_path):
    from groundstation.training.train_depth import train
    torch.manual_seed(0)
    out = tmp_path / "tiny.pt"
    record = train(_args(tiny_set, out, epochs=4))
    state = torch.load(str(out) + ".state", weights_only=True)
    history = __import__("json").loads(state["history"])
    losses = [h["train_loss"] for h in history]
    assert len(losses) >= 1 and record["epoch"] == 4
    assert min(losses[1:]) < losses[0]
    model = NSIDORA(out)
    img = DepthFrames(tiny_set).image(0)
    d = model(Frame(1.0, img, 1, "test"))
    assert d.t == 1.0 and all(0.0 <= v <= 10.0 for v in d.as_tuple())
    # Resume: the state file continues the run where it stopped.
    resumed = train(_args(tiny_set, out, epochs=5, resume=True))
    assert resumed["epoch"] == 5


def test_the_column_head_trains_beside_the_windows_and_needs_column_labels(tiny_set, tmp_path):
    from groundstation.errors import UsageError
    from groundstation.training.train_depth import train
    torch.manual_seed(0)
    out = tmp_path / "cols.pt"
    train(_args(tiny_set, out, epochs=4, column_weight=1.0))
    history = __import__("json").loads(torch.load(str(out) + ".state",
                                                  weights_only=True)["history"])
    losses = [h["train_loss"] for h in history]
    assert min(losses[1:]) < losses[0]
    model, ck = checkpoint.load(out)
    assert ck["config"]["columns"] is True and model.column_head is not None
    d = NSIDORA(out)(Frame(2.0, DepthFrames(tiny_set).image(0), 1, "test"))
    assert d.t == 2.0 and all(0.0 <= v <= 10.0 for v in d.as_tuple())
    old = tmp_path / "old-set"  # a set written before the columns: no col0…col7
    old.mkdir()
    (old / "frames").symlink_to(tiny_set / "frames")
    with (tiny_set / "labels.csv").open() as src, (old / "labels.csv").open("w") as dst:
        for line in src:
            dst.write(",".join(line.rstrip("\n").split(",")[:13]) + "\n")
    assert np.isnan(DepthFrames(old).columns).all()
    with pytest.raises(UsageError, match="per-column labels"):
        train(_args(old, tmp_path / "x.pt", column_weight=1.0))
    with pytest.raises(UsageError, match="two-stream model has none"):
        train(_args(tiny_set, tmp_path / "y.pt", model="two-stream", column_weight=1.0))


def test_fine_tuning_starts_from_the_given_weights_and_refuses_another_model(tiny_set, tmp_path):
    from groundstation.errors import UsageError
    from groundstation.training.train_depth import train
    first = tmp_path / "first.pt"
    train(_args(tiny_set, first, max_steps=3))
    start, _ = checkpoint.load(first)
    tuned = tmp_path / "tuned.pt"
    train(_args(tiny_set, tuned, max_steps=1, lr=1e-6, init=str(first)))
    after, ck = checkpoint.load(tuned)
    assert ck["meta"]["init"] == str(first)
    w0, w1 = dict(start.named_parameters()), dict(after.named_parameters())  # not BN's stats
    assert all(torch.allclose(w0[k], w1[k], atol=1e-4) for k in w0)
    fresh = dict(NSIDORNet(15).named_parameters())
    assert not all(torch.allclose(w0[k], fresh[k], atol=1e-4) for k in w0)
    with pytest.raises(UsageError, match="same model.*head: ordinal here coral"):
        train(_args(tiny_set, tmp_path / "x.pt", head="coral", init=str(first)))


def test_training_runs_under_torchrun_with_two_processes(tiny_set, tmp_path):
    import socket
    out = tmp_path / "ddp.pt"
    env = {**os.environ, "OMP_NUM_THREADS": "1"}
    with socket.socket() as s:  # torchrun's static rendezvous needs a real port
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    proc = subprocess.Popen(
        [sys.executable, "-m", "torch.distributed.run", "--nproc_per_node=2",
         f"--master_port={port}",
         "-m", "groundstation", "train", "depth", "--data", str(tiny_set), "--out", str(out),
         "--epochs", "1", "--max-steps", "2", "--batch", "4", "--workers", "0", "--quiet"],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env,
        start_new_session=True)
    try:
        _, err = proc.communicate(timeout=300)
    except subprocess.TimeoutExpired:
        os.killpg(proc.pid, 9)  # the workers too, not just torchrun
        raise
    assert proc.returncode == 0, err[-2000:]
    model, ck = checkpoint.load(out, expect="nsidora")
    assert ck["meta"]["epochs"] == 1


def test_a_two_stream_checkpoint_is_not_an_nsidora_model(tmp_path):
    path = tmp_path / "ts.pt"
    checkpoint.save(path, "two-stream", TwoStreamNet(), {"model": "two-stream"})
    with pytest.raises(checkpoint.CheckpointError, match="where a 'nsidora' model is needed"):
        NSIDORA(path)
    bad = tmp_path / "shapes.pt"
    checkpoint.save(bad, "nsidora", NSIDORNet(15), {"model": "nsidora", "K": 9})
    with pytest.raises(checkpoint.CheckpointError, match="shape"):
        NSIDORA(bad)


def test_eval_depth_prints_the_papers_metrics_and_a_json_line(tiny_set, tmp_path, capsys):
    import json
    from groundstation import cli
    from groundstation.training.train_depth import train
    out = tmp_path / "m.pt"
    train(_args(tiny_set, out, epochs=1, max_steps=2))
    png = tmp_path / "per-class.png"
    assert cli.main(["eval", "depth", "--model", str(out), "--data", str(tiny_set),
                     "--plot", str(png), "--json"]) == 0
    text = capsys.readouterr().out
    result = json.loads(text.strip().splitlines()[-1])
    for key in ("danger_f1", "safe_f1", "decision_rmse_m", "top10_rmse_m", "fps"):
        assert key in result
    assert len(result["per_class_rmse_m"]) == 15 and png.stat().st_size > 1000
    assert "danger area: accuracy" in text


def _trained_and_scored(data, out, capsys, **variant):
    """A variant trained 4 epochs on ``data`` (its loss falling), then scored by ``eval
    depth --json``: its (model, checkpoint) as loaded back."""
    import json
    from groundstation import cli
    from groundstation.training.train_depth import train
    torch.manual_seed(0)
    train(_args(data, out, epochs=4, **variant))
    history = json.loads(torch.load(str(out) + ".state", weights_only=True)["history"])
    losses = [h["train_loss"] for h in history]
    assert min(losses[1:]) < losses[0]
    assert cli.main(["eval", "depth", "--model", str(out), "--data", str(data), "--json"]) == 0
    result = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert 0.0 <= result["decision_rmse_m"] < 10 and result["fps"] > 0
    return checkpoint.load(out, expect="nsidora")


def test_a_motion_input_model_trains_and_is_scored(tmp_path, capsys):
    from groundstation.errors import UsageError
    from groundstation.training.train_depth import train
    data = tmp_path / "slide"
    generate(data, ["maps/lab.yaml"], 48, seed=3, clutter=False, slide=0.4)
    out = tmp_path / "motion.pt"
    model, ck = _trained_and_scored(data, out, capsys, motion=True)
    assert ck["config"]["motion"] is True and model.features.pre[0].in_channels == 10
    assert NSIDORA(out).motion  # the flight hands it the poses (the test below)
    with pytest.raises(UsageError, match="two-stream model has its own"):
        train(_args(data, tmp_path / "x.pt", model="two-stream", motion=True))


def test_the_correlation_of_two_frames_peaks_where_each_cell_moved():
    from groundstation.perception.nsidora import correlation
    torch.manual_seed(0)
    a = torch.randn(2, 8, 6, 7)
    b = torch.roll(a, shifts=(1, -2), dims=(2, 3))  # b[y, x] = a[y - 1, x + 2]
    c = correlation(a, b, 3)
    assert c.shape == (2, 49, 6, 7)
    moved = (1 + 3) * 7 + (-2 + 3)  # (dy, dx) = (1, -2), rows dy-major
    assert torch.allclose(c[:, moved, 1:-1, 2:-2], torch.ones(2, 4, 3))  # away from the wrap
    assert (c.argmax(1)[:, 1:-1, 2:-2] == moved).all()
    an, bn = torch.nn.functional.normalize(a, dim=1), torch.nn.functional.normalize(b, dim=1)
    for dy, dx, y, x in ((-3, 3, 4, 2), (0, 0, 5, 6), (2, -1, 3, 1)):
        k = (dy + 3) * 7 + dx + 3  # the reference: one cell and one displacement by hand
        assert c[1, k, y, x] == pytest.approx(float(an[1, :, y, x] @ bn[1, :, y + dy, x + dx]),
                                              abs=1e-5)
    assert (c[:, 0, 0, :] == 0).all() and (c[:, 48, :, -3:] == 0).all()  # outside: zero


def test_a_correlation_model_trains_is_scored_and_agrees_on_every_runtime(tmp_path, capsys):
    from groundstation.errors import UsageError
    from groundstation.perception.nsidora import FrameDistances, PairResNet8, to_tensor
    from groundstation.training.train_depth import train
    data = tmp_path / "slide"
    generate(data, ["maps/lab.yaml"], 48, seed=3, clutter=False, slide=0.4)
    out = tmp_path / "corr.pt"
    model, ck = _trained_and_scored(data, out, capsys, correlate=True)
    assert ck["config"]["correlate"] is True and ck["config"]["motion"] is True
    assert isinstance(model.features, PairResNet8) and model.motion
    assert NSIDORA(out).motion  # the flight pairs its frames as for --motion
    frames = DepthFrames(data)
    now, before, motion = frames.image(5), frames.image(4), frames.motion(5)
    with torch.no_grad():
        want = model.eval()(to_tensor(now), to_tensor(before),
                            torch.from_numpy(motion)[None])[0].numpy()
    for backend in ("openvino", "onnx", "torch"):
        fd = FrameDistances(model, ck["config"], backend)
        got = fd.raw(now, before, motion)
        tol = 0.05 * np.abs(want).max() if "bf16" in fd.backend else 1e-4
        assert got.shape == (3, 14) and np.abs(got - want).max() <= tol
    with pytest.raises(UsageError, match="--fine changes"):
        train(_args(data, tmp_path / "x.pt", correlate=True, fine=True))
    with pytest.raises(UsageError, match="its own optical flow"):
        train(_args(data, tmp_path / "y.pt", model="two-stream", correlate=True))


def test_a_fine_model_trains_is_scored_and_flies_the_papers_interface(tiny_set, tmp_path, capsys):
    from groundstation.errors import UsageError
    from groundstation.training.train_depth import train
    out = tmp_path / "fine.pt"
    model, ck = _trained_and_scored(tiny_set, out, capsys, fine=True)
    assert ck["config"]["fine"] is True and model.fine
    d = NSIDORA(out)(Frame(3.0, DepthFrames(tiny_set).image(0), 1, "test"))
    assert d.t == 3.0 and all(0.0 <= v <= 10.0 for v in d.as_tuple())
    with pytest.raises(UsageError, match="--fine changes"):
        train(_args(tiny_set, tmp_path / "x.pt", fine=True, column_weight=1.0))
    with pytest.raises(UsageError, match="--width widens"):
        train(_args(tiny_set, tmp_path / "y.pt", model="two-stream", width=2))


# ---------------------------------------------------------------------- runtimes
@pytest.mark.parametrize("backend", ["openvino", "onnx", "torch"])
def test_every_runtime_gives_the_torch_networks_answer_from_a_bgr_frame(backend):
    from groundstation.perception.nsidora import FrameDistances, to_tensor
    torch.manual_seed(0)
    rng = np.random.default_rng(0)
    frames = [rng.integers(0, 255, (160, 256, 3), dtype=np.uint8) for _ in range(2)]
    net = NSIDORNet().eval()
    with torch.no_grad():  # the reference: RGB in [0, 1], NCHW, fp32
        want = net(to_tensor(frames[0]))[0].numpy()
    fd = FrameDistances(net, {}, backend)
    got = fd.raw(frames[0])
    # bf16 convolutions (OpenVINO on CPUs with AMX) agree to about 1 %, fp32 exactly
    tol = 0.05 * np.abs(want).max() if "bf16" in fd.backend else 1e-4
    assert got.shape == (3, 14) and np.abs(got - want).max() <= tol
    assert fd(frames[0]).shape == (3,)
    two = TwoStreamNet().eval()
    fd2 = FrameDistances(two, {"model": "two-stream"}, backend)
    d = fd2(frames[1], frames[0])
    assert d.shape == (3,) and np.all(np.isfinite(d))
    small = frames[0][::2, ::2]  # any frame size is resized to the network's input
    assert fd(np.ascontiguousarray(small)).shape == (3,)
    moving = NSIDORNet(motion=True).eval()  # the previous frame (float) and the motion too
    motion = np.array([0.4, -0.2, 0.3, 1.1], np.float32)
    with torch.no_grad():
        want = moving(to_tensor(frames[1]), to_tensor(frames[0]),
                      torch.from_numpy(motion)[None])[0].numpy()
    fdm = FrameDistances(moving, {"motion": True}, backend)
    got = fdm.raw(frames[1], frames[0], motion)
    tol = 0.05 * np.abs(want).max() if "bf16" in fdm.backend else 1e-4
    assert got.shape == (3, 14) and np.abs(got - want).max() <= tol


def test_numpy_decoders_take_batches_and_torch_tensors():
    d = Discretization()
    labels = np.zeros((4, 3, 14))
    labels[1, 2, :5] = 1
    out = d.decode_penalty(labels)
    assert out.shape == (4, 3) and out[1, 2] == pytest.approx(d.midpoints_m()[5])
    assert d.decode_dorn(torch.ones(14)) == pytest.approx(d.d_high)
    with pytest.raises(ValueError, match="unknown decoder"):
        d.decode(labels, "median")


def test_in_flight_the_motion_variant_pairs_frames_a_fifteenth_apart_with_the_poses(tmp_path):
    from groundstation.channels import Latest
    from groundstation.errors import PerceptionError
    from groundstation.perception import WithCue
    from groundstation.perception.nsidora import MOTION_GAP_S
    from groundstation.training import depth_data
    from groundstation.types import Pose
    assert MOTION_GAP_S == pytest.approx(1 / depth_data.FPS)  # the sets' spacing
    path = tmp_path / "m.pt"
    checkpoint.save(path, "nsidora", NSIDORNet(15, motion=True), {"model": "nsidora",
                                                                   "motion": True})
    model = NSIDORA(path, backend="torch")
    seen = []
    model.distances = lambda image, previous, motion: seen.append(
        (image, previous, motion)) or np.ones(3)
    rng = np.random.default_rng(0)
    images = [rng.integers(0, 255, (160, 256, 3), dtype=np.uint8) for _ in range(4)]
    with pytest.raises(PerceptionError, match="needs the drone's poses"):
        model(Frame(0.0, images[0], 0, "test"))
    poses = Latest("pose")
    WithCue(model, cue=None).watch_poses(poses)  # a wrapper hands the poses on

    class Plain:  # a user's own duck-typed model has no watch_poses: nothing to hand on
        name, threaded, exact = "plain", False, False
    WithCue(Plain(), cue=None).watch_poses(poses)
    for k, t in enumerate((0.0, 1 / 30, 2 / 30, 3 / 30)):  # a 30 fps camera, flying +y
        poses.value = Pose(t, 1.0, 2.0 + 0.5 * t, 0.8, 90.0 + 30.0 * t, 0.0, 0.5, 0)
        d = model(Frame(t, images[k], k, "test"))
        assert d.t == t
    (i0, p0, m0), (i1, p1, m1), (i2, p2, m2), (i3, p3, m3) = seen
    assert p0 is i0 and p1 is i1  # nothing 1/15 s before yet: the frame twice, no motion
    assert m1.tolist() == pytest.approx([0, 0, 0, 0.8])
    assert p2 is images[0] and p3 is images[1]  # two frames back at 30 fps
    yaw1 = math.radians(91.0)  # speeds in the earlier frame's heading
    assert m3 == pytest.approx([0.5 * math.sin(yaw1), 0.5 * math.cos(yaw1),
                                math.radians(30.0), 0.8], abs=1e-4)
