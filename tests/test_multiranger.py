"""A Multi-ranger deck's ranges in the obstacle distances (perception/fusion.py: WithRanges),
from the simulated deck through cflib's log to the controller."""
import math

import pytest

from groundstation import cli
from groundstation.channels import Latest
from groundstation.maps import Obstacle, parse_map
from groundstation.perception.fusion import WithRanges, bounded_by_ranges
from groundstation.planner import plan
from groundstation.sim.camera import Artefacts
from groundstation.sim.dryrun import dry_run
from groundstation.sim.world import DRONE_RADIUS
from groundstation.types import Frame, Ranges, WindowDistances
from conftest import DRY_RUN_COMMANDS
from test_fly import STRAIGHT_WITH_BOX, Blind, box_clearance


def ranges(t=0.0, front=None, left=None, right=None):
    return Ranges(t, front, None, left, right, None, 0)


def test_the_front_range_bounds_the_centre_window_only():
    assert bounded_by_ranges((3.0, 3.0, 3.0), ranges(front=0.4)) == (3.0, 0.4, 3.0)
    # never farther than the camera read: a phantom near stays near
    assert bounded_by_ranges((3.0, 0.3, 3.0), ranges(front=2.0)) == (3.0, 0.3, 3.0)


def test_a_side_range_bounds_its_window_along_the_windows_outer_ray():
    # a wall 0.5 m to the left is 0.5 / sin 45° away along the left window's edge ray
    left, centre, right = bounded_by_ranges((3.0, 3.0, 3.0), ranges(left=0.5, right=2.0))
    assert left == pytest.approx(0.5 * math.sqrt(2)) and centre == 3.0
    assert right == pytest.approx(2.0 * math.sqrt(2))
    # a narrower camera's side windows end nearer the axis: the same wall is farther along them
    left, _, _ = bounded_by_ranges((3.0, 3.0, 3.0), ranges(left=0.5), hfov_deg=60.0)
    assert left == pytest.approx(1.0)


def test_nothing_within_reach_leaves_the_windows_as_read():
    assert bounded_by_ranges((1.0, 2.0, 3.0), ranges()) == (1.0, 2.0, 3.0)


class Reads:
    name, threaded, exact = "reads", True, False

    def __call__(self, frame):
        return WindowDistances(frame.t, 2.0, 2.0, 2.0, "reads", (False, True, False))


def test_ranges_older_than_the_frame_by_more_than_their_age_are_not_used():
    channel = Latest("ranges")
    model = WithRanges(Reads(), channel, max_age_s=0.25)
    frame = Frame(10.0, None, 1, "test")
    assert model(frame).centre == 2.0  # no ranges yet
    channel.publish(ranges(t=9.7, front=0.5))
    assert model(frame).centre == 2.0  # 0.3 s before the frame: stale
    channel.publish(ranges(t=9.9, front=0.5))
    d = model(frame)
    assert (d.t, d.centre, d.left, d.people) == (10.0, 0.5, 2.0, (False, True, False))
    channel.publish(ranges(t=10.1, front=0.6))  # newer than a frame stamped at capture: used
    assert model(frame).centre == 0.6
    assert (model.name, model.threaded, model.exact) == ("reads+multiranger", True, False)


def test_a_blind_camera_with_the_deck_stops_short_of_the_box_it_would_hit():
    """The flight of test_fly's crash test (a model that sees nothing, a box across the way),
    with the deck fitted: its front range stops the drone, which lands when its time is up."""
    m = parse_map({**STRAIGHT_WITH_BOX, "obstacles": []}, "box-in-the-way")
    box = Obstacle((4.0, -0.6), (4.6, 0.6), 1.5)
    lines = []
    result = dry_run(m, plan(m, "end"), seed=4, model=Blind(), progress=lines.append,
                     artefacts=Artefacts.none(), obstacles=[box], multiranger=True,
                     limit_s=25.0)
    assert not result.crashed, result.crash_reason
    assert "not at the goal after 25 s" in str(result.error)
    assert box_clearance(result.trajectory, (box.min, box.max)) > DRONE_RADIUS
    assert any(line.startswith("Multi-ranger deck: its front, left and right ranges bound")
               for line in lines)
    assert any("C  0.4" in line or "C  0.3" in line or "C  0.5" in line for line in lines)


def test_ignored_the_deck_is_only_logged():
    m = parse_map({**STRAIGHT_WITH_BOX, "obstacles": []}, "box-in-the-way")
    box = Obstacle((4.0, -0.6), (4.6, 0.6), 1.5)
    lines = []
    result = dry_run(m, plan(m, "end"), seed=4, model=Blind(), progress=lines.append,
                     artefacts=Artefacts.none(), obstacles=[box], multiranger=True,
                     ranges=False, limit_s=25.0)
    assert result.crashed and not any(line.startswith("Multi-ranger deck") for line in lines)


def test_multiranger_is_for_dry_runs_and_reaches_them(dry_run_keywords, capsys):
    for argv in DRY_RUN_COMMANDS:
        for more, deck, used in (([], False, True), (["--multiranger"], True, True),
                                 (["--multiranger", "--ignore-multiranger"], True, False)):
            seen = dry_run_keywords(argv + more)
            assert (seen["multiranger"], seen["ranges"]) == (deck, used)
    for argv in (["fly", "--to", "room235"], ["follow"]):
        assert cli.main(argv + ["--uri", "radio://0/80/2M/E7E7E7E7E7", "--multiranger"]) == 2
        err = capsys.readouterr().err
        assert "--multiranger is for dry runs" in err and len(err.strip().splitlines()) == 1


def test_eval_missions_and_eval_follow_fit_every_drone_with_the_deck(monkeypatch, capsys):
    import json

    from groundstation.sim import dryrun
    kits = []

    def fly(*a, multiranger=False, camera_latency=0.0, **kw):
        kits.append((multiranger, camera_latency))
        return dryrun.DryRunResult(None, None, 0.2, False, "", [(0, 0, 0), (1, 1, 0)])
    monkeypatch.setattr(dryrun, "dry_run", fly)
    assert cli.main(["eval", "missions", "--n", "2", "--jobs", "1", "--perception", "oracle",
                     "--multiranger", "--camera-latency", "50", "--json"]) == 0
    out = capsys.readouterr().out
    assert "perception: oracle + Multi-ranger" in out
    result = json.loads(out.strip().splitlines()[-1])
    assert result["multiranger"] is True and kits == [(True, 0.05)] * 2

    def follow(*a, multiranger=False, camera_latency=0.0, **kw):
        kits.append((multiranger, camera_latency))
        return dryrun.FollowRunResult(None, None, 1.0, 0.1, 0, "", 10.0, [], 1.0, 1.0, {})
    monkeypatch.setattr(dryrun, "dry_run_follow", follow)
    kits.clear()
    assert cli.main(["eval", "follow", "--maps", "maps/lab.yaml", "--n", "1", "--jobs", "1",
                     "--perception", "oracle", "--detector", "oracle", "--no-ablation",
                     "--multiranger", "--json"]) == 0
    out = capsys.readouterr().out
    assert "Multi-ranger fitted" in out and json.loads(out.strip().splitlines()[-1])["multiranger"]
    assert kits == [(True, 0.0)]
