"""Person following: the detector on rendered frames, ONNX output parsing, the tracker's
identities, the follower's responses, and short follow dry runs through cflib."""
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from groundstation.control.follow import FOLLOWING, SEARCHING, TRAILING, FollowConfig, PersonFollower
from groundstation.maps import load_map
from groundstation.perception.people import (Detection, HogDetector, PersonTracker,
                                             parse_detections, range_from_box)
from groundstation.types import PersonTrack, Pose, WindowDistances

ROOT = Path(__file__).resolve().parent.parent
LAB = ROOT / "maps" / "lab.yaml"


# ------------------------------------------------------------------ detection
def test_hog_finds_a_rendered_person():
    import cv2

    from groundstation.sim.world import MapWorld
    world = MapWorld(load_map(LAB), 1, people=[([(8.0, 0.0), (12.0, 0.0)], 0.0001)])
    try:
        world.walkers[0].travelled = world.walkers[0].offset = 0.0
        world.advance_to(0.05)
        for d in (2.0, 3.0):
            image = cv2.cvtColor(world.render(8.0 - d, 0.0, 1.0, 0.0), cv2.COLOR_RGB2BGR)
            (truth,) = world.person_views(8.0 - d, 0.0, 1.0, 0.0)
            dets = HogDetector()(image)
            assert dets, f"no detection at {d} m"
            best = max(dets, key=lambda det: det.score)
            cx = (best.box[0] + best.box[2]) / 2
            assert abs(cx - (truth.box[0] + truth.box[2]) / 2) < 15
    finally:
        world.close()


def test_ssd_and_yolo_outputs_parse_to_person_boxes():
    ssd = np.zeros((1, 1, 3, 7), np.float32)
    ssd[0, 0, 0] = [0, 1, 0.9, 0.25, 0.1, 0.5, 0.9]  # a person
    ssd[0, 0, 1] = [0, 3, 0.95, 0.0, 0.0, 0.2, 0.2]  # a car
    ssd[0, 0, 2] = [0, 1, 0.2, 0.6, 0.1, 0.8, 0.9]  # a person, low score
    (d,) = parse_detections(ssd, (160, 256, 3), 320, None, 0.5)
    assert d.box == pytest.approx((64, 16, 128, 144)) and d.score == pytest.approx(0.9)
    # YOLOv8: (4 + 80) × N, centre/size in input pixels, class 0 = person.
    v8 = np.zeros((1, 84, 2), np.float32)
    v8[0, :4, 0] = [160, 160, 64, 128]
    v8[0, 4, 0] = 0.8
    v8[0, :4, 1] = [50, 50, 20, 20]
    v8[0, 6, 1] = 0.9  # another class
    (d,) = parse_detections(v8, (160, 256, 3), 320, None, 0.5)
    assert d.box == pytest.approx((102.4, 48, 153.6, 112))
    # YOLOv5: N × (5 + 80) with objectness.
    v5 = np.zeros((1, 2, 85), np.float32)
    v5[0, 0, :6] = [160, 160, 64, 128, 0.9, 0.9]
    v5[0, 1, :6] = [160, 160, 64, 128, 0.3, 0.9]
    assert len(parse_detections(v5, (160, 256, 3), 320, None, 0.5)) == 1


def test_range_from_box_height():
    assert range_from_box((100, 24, 140, 136), 128.0, 160) == pytest.approx(128 * 1.75 / 112)
    assert range_from_box((100, 0, 140, 136), 128.0, 160) is None  # head cut off
    assert range_from_box((100, 20, 140, 160), 128.0, 160) is None  # feet cut off


# ------------------------------------------------------------------ tracking
def _box(cx, w=30, h=90, top=30):
    return (cx - w / 2, top, cx + w / 2, top + h)


def test_tracker_keeps_identity_through_crossing_and_a_missed_frame():
    tr = PersonTracker()
    ids = {}
    for k in range(30):
        t = k / 15
        a, b = 60 + 4 * k, 200 - 4 * k  # two people walking past each other
        dets = [Detection(_box(a), 1.0), Detection(_box(b, h=70, top=45), 1.0)]
        if k in (12, 13):
            dets = dets[1:]  # the first one missed twice
        tracks = tr.update(t, dets)
        for track in tracks:
            if track.t_seen == t:
                cx = (track.box[0] + track.box[2]) / 2
                who = "a" if abs(cx - a) < abs(cx - b) else "b"
                ids.setdefault(who, set()).add(track.id)
    assert ids["a"] == {1} and ids["b"] == {2}
    # The followed one is the nearest (tallest box) and stays so.
    assert tr.target_id == 1


def test_tracker_drops_a_track_after_max_age_and_retargets():
    tr = PersonTracker(max_age_s=0.5)
    for k in range(5):
        tr.update(k / 10, [Detection(_box(100), 1.0)])
    assert tr.target.id == 1
    tr.update(1.2, [Detection(_box(180), 1.0)])
    assert all(t.id != 1 for t in tr.tracks)
    tr.update(1.3, [Detection(_box(182), 1.0)])
    assert tr.target.id == 2


def test_the_first_target_gives_way_to_someone_nearer_for_a_moment_only():
    # On the floor at take-off a stranger far off is seen first; the person in front of
    # the drone comes into the picture as it climbs: they are followed, not the stranger.
    far, near = (60, 60, 72, 100), (110, 10, 160, 150)
    tr = PersonTracker()
    for k in range(6):
        tr.update(k / 10, [Detection(far, 1.0)])
    assert tr.target.box == pytest.approx(far, abs=1)
    for k in range(6, 9):
        tr.update(k / 10, [Detection(far, 1.0), Detection(near, 1.0)])
    assert tr.target.box == pytest.approx(near, abs=2)
    # Once settled (3 s), someone nearer does not take the followed person's place.
    for k in range(9, 45):
        tr.update(k / 10, [Detection(far, 1.0), Detection(near, 1.0)])
    taller = (180, 0, 250, 160)
    for k in range(45, 50):
        tr.update(k / 10, [Detection(far, 1.0), Detection(near, 1.0), Detection(taller, 1.0)])
    assert tr.target.box == pytest.approx(near, abs=2)


def _frame(people, shape=(160, 256)):
    """A grey BGR frame with box-shaped people: (box, shirt BGR, trousers BGR) each."""
    image = np.full((*shape, 3), 128, np.uint8)
    for (x0, y0, x1, y1), shirt, trousers in people:
        mid = int(y0 + 0.52 * (y1 - y0))
        image[int(y0):mid, int(x0):int(x1)] = shirt
        image[mid:int(y1), int(x0):int(x1)] = trousers
    return image


def test_tracker_keeps_the_followed_person_apart_from_a_passer_by_by_their_colours():
    """The followed person (red shirt, blue trousers) stands still; a passer-by (green,
    yellow) steps in front, where the boxes alone hand them the followed person's track, and
    walks on while the followed person shows again. With the frames the colours keep the
    followed person followed; without them the passer-by is."""
    red, blue, green, yellow = (30, 30, 200), (180, 60, 30), (40, 190, 40), (30, 210, 230)
    here, beside = _box(100), _box(170)

    def run(with_colours):
        tr = PersonTracker()
        steps = [[(here, red, blue)]] * 10 + [[(here, green, yellow)]] * 4
        for k in range(1, 11):  # the passer-by walks on; the followed person shows again
            steps.append([(_box(100 + 7 * k), green, yellow)] +
                         ([(here, red, blue)] if k >= 5 else []))
        for k, people in enumerate(steps):
            image = _frame(people)
            tr.update(k / 15, [Detection(box, 1.0) for box, _, _ in people],
                      image if with_colours else None)
        return tr.target

    followed = run(with_colours=True)
    assert followed is not None and followed.box == pytest.approx(here)
    assert run(with_colours=False).box == pytest.approx(beside)  # 100 + 7 · 10


def test_the_person_seen_clear_again_takes_back_a_box_a_passer_by_took_over():
    """A passer-by (green, yellow) stands in front of the followed person (red, blue), boxed
    together with a second, overlapping box that shows no colours: the boxes alone give them
    the followed person's track. The followed person, seen clear beside them frame after
    frame, is followed again (unseen7373 walk 1301); without that rule, the passer-by."""
    red, blue, green, yellow = (30, 30, 200), (180, 60, 30), (40, 190, 40), (30, 210, 230)
    here = _box(100)

    def run(verify_s):
        tr = PersonTracker()
        tr.verify_s = verify_s
        for k in range(10):
            tr.update(k / 15, [Detection(here, 1.0)], _frame([(here, red, blue)]))
        for k in range(10, 30):
            x = 100 + 2 * (k - 10)  # the passer-by walks slowly on
            p, legs = _box(x), (x + 4, 100, x + 26, 150)
            people = [(p, green, yellow)] + ([(_box(30), red, blue)] if k >= 14 else [])
            boxes = [p, legs] + ([_box(30)] if k >= 14 else [])
            tr.update(k / 15, [Detection(b, 1.0) for b in boxes], _frame(people))
        return tr.target.box

    assert run(verify_s=0.5) == pytest.approx(_box(30))
    assert run(verify_s=1e9) == pytest.approx(_box(138))  # 100 + 2 · 19


def test_a_box_that_turns_unlike_them_gives_way_at_once_to_one_that_looks_like_them():
    """A passer-by dressed a little like the followed person steps into their box as they
    walk off to the left, seen clear (unseen9292 walk 1400). Two sightings unlike them in
    the box and two like them beside it are enough: the drone turns after the person before
    the box has gone a half second unverified, and before they leave the picture."""
    red, blue, violet = (30, 30, 200), (180, 60, 30), (60, 40, 170)
    here = _box(100)
    tr = PersonTracker()
    for k in range(10):
        tr.update(k / 15, [Detection(here, 1.0)], _frame([(here, red, blue)]))
    targets = []
    for k in range(10, 16):
        p, a = _box(100 + 2 * (k - 10)), _box(60 - 3 * (k - 10))
        legs = (p[0] + 4, 100, p[0] + 26, 150)
        people = [(p, violet, blue), (a, red, blue)]
        boxes = [p, a] + ([legs] if k >= 12 else [])  # then no colours in the box
        tr.update(k / 15, [Detection(b, 1.0) for b in boxes], _frame(people))
        targets.append(tr.target.box[0] < 80)  # the person on the left
    assert targets[:1] == [False] and targets[2:] == [True] * 4


def test_a_re_pick_at_take_off_leaves_no_count_that_hands_the_target_back():
    """At take-off a stranger far off (red, blue) is picked first and seen clear; the
    person in front of the drone (green, yellow) rises into the picture boxed twice, so
    their box shows no colours. They are taken for the target as the nearer; the stranger's
    count of sightings like the first pick's colours must not hand the target back to the
    stranger once the person's box has gone half a second unverified."""
    red, blue, green, yellow = (30, 30, 200), (180, 60, 30), (40, 190, 40), (30, 210, 230)
    far, near = (30, 60, 42, 100), (110, 10, 160, 150)
    legs = (114, 80, 156, 150)  # the same person boxed a second time
    tr = PersonTracker()
    for k in range(8):
        tr.update(k / 10, [Detection(far, 1.0)], _frame([(far, red, blue)]))
    assert tr.target.box == pytest.approx(far, abs=1)
    targets = []
    for k in range(8, 40):
        image = _frame([(far, red, blue), (near, green, yellow)])
        tr.update(k / 10, [Detection(far, 1.0), Detection(near, 1.0), Detection(legs, 1.0)],
                  image)
        targets.append(tr.target.box[0] > 100)  # the person in front
    assert targets[2:] == [True] * len(targets[2:])


def test_the_tracker_gets_one_box_of_a_near_person_the_detector_boxed_twice():
    from groundstation.perception.people import PersonDetector, PersonPerception
    from groundstation.types import Frame

    class Twice(PersonDetector):
        def __call__(self, image):
            return [Detection((100, 10, 160, 160), 0.9), Detection((104, 0, 158, 156), 0.7),
                    Detection((200, 40, 230, 130), 0.8)]  # and someone else

    people = PersonPerception(Twice(), None, 128.0)
    for k in range(6):
        people(Frame(k / 15, _frame([]), k, "test"))
    assert sorted(tr.box for tr in people.tracker.tracks) == [(100, 10, 160, 160),
                                                               (200, 40, 230, 130)]


def test_colours_say_same_or_other_and_skip_cut_boxes():
    from groundstation.perception.people import appearance, look_distance
    a = _frame([(_box(100), (30, 30, 200), (180, 60, 30))])
    b = _frame([(_box(100), (40, 190, 40), (30, 210, 230))])
    darker = (a.astype(np.float32) * 0.85).astype(np.uint8)
    la, lb, ld = (appearance(im, _box(100)) for im in (a, b, darker))
    assert look_distance(la, la) == pytest.approx(0.0, abs=1e-6)
    assert look_distance(la, ld) < 0.35 < 0.7 < look_distance(la, lb)
    assert appearance(a, (100, 0, 130, 120)) is None  # cut by the top of the picture
    assert appearance(a, (100, 40, 103, 60)) is None  # too small to say


# ------------------------------------------------------------------ the follower
def _pose(x=0.0, y=0.0, yaw=0.0, t=0.0):
    return Pose(t, x, y, 1.0, yaw, 0.0, 0.0, 0)


def _track(t, rng, bearing, heading=None, seen=True):
    return PersonTrack(t, 1, (0, 0, 1, 1), seen, rng, bearing, heading)


def test_follower_turns_toward_a_person_drifting_sideways():
    for bearing, sign in ((0.3, -1), (-0.3, 1)):  # right of the axis → turn right (negative)
        f = PersonFollower()
        cmd = f.step(_pose(), _track(0.0, 2.0, bearing), None, 0.0)
        assert cmd.state == FOLLOWING and math.copysign(1, cmd.yaw_rate) == sign
        assert abs(cmd.yaw_rate) == pytest.approx(2.5 * math.degrees(0.3))


def test_follower_closes_in_on_a_person_walking_away_and_feed_forward_adds_their_speed():
    plain = PersonFollower(FollowConfig(feed_forward=False))
    ahead = PersonFollower(FollowConfig(feed_forward=True))
    for k in range(20):  # walking away along +x at 0.5 m/s, seen walking N (away)
        t = k * 0.1
        track = _track(t, 2.0 + t * 0.5, 0.0, math.pi / 2)
        c_plain = plain.step(_pose(t=t), track, None, t)
        c_ahead = ahead.step(_pose(t=t), track, None, t)
    assert c_plain.vx == pytest.approx(1.0 * (2.95 - 2.0), abs=0.1)  # proportional only
    assert c_ahead.feed_forward == pytest.approx(0.5, abs=0.1)
    assert c_ahead.vx == pytest.approx(min(1.3, c_plain.vx + c_ahead.feed_forward), abs=0.05)
    assert c_ahead.vx > c_plain.vx + 0.3
    # Seen walking towards the drone (S) for a second: feed-forward takes speed off, at most
    # ff_back_max (a front/back mix-up must not send the drone away).
    for k in range(10):
        t = 2.0 + k * 0.1
        towards = ahead.step(_pose(t=t), _track(t, 2.95 - 0.6 * k * 0.1, 0.0, -math.pi / 2),
                             None, t)
    assert towards.feed_forward == pytest.approx(-0.3)
    # One stray estimate does not flip the averaged heading.
    f = PersonFollower()
    for k in range(10):
        f.step(_pose(t=k * 0.1), _track(k * 0.1, 2.0 + 0.05 * k, 0.0, math.pi / 2), None, k * 0.1)
    stray = f.step(_pose(t=1.0), _track(1.0, 2.5, 0.0, -math.pi / 2), None, 1.0)
    assert stray.feed_forward > 0


def test_a_frame_stepped_on_several_ticks_counts_once():
    once, thrice = PersonFollower(), PersonFollower()
    for k in range(3):
        t = k / 15  # frames at 15 fps, control ticks at 50 Hz between them
        for f, n in ((once, 1), (thrice, 3)):
            for i in range(n):
                f.step(_pose(t=t + i * 0.02), _track(t, 2.0 + 0.5 * k, 0.0), None, t + i * 0.02)
    assert thrice.range == pytest.approx(once.range)
    k = FollowConfig().range_smoothing
    second = 2.0 + k * 0.5
    assert thrice.range == pytest.approx(second + k * (3.0 - second))  # smoothed per frame


def test_one_range_far_off_is_doubted_until_it_repeats_or_time_has_passed():
    f = PersonFollower()
    for k in range(5):
        f.step(_pose(t=k * 0.07), _track(k * 0.07, 2.0, 0.0), None, k * 0.07)
    f.step(_pose(t=0.35), _track(0.35, 3.9, 0.0), None, 0.35)  # one bad box
    assert f.range == pytest.approx(2.0)
    f.step(_pose(t=0.42), _track(0.42, 2.1, 0.0), None, 0.42)
    assert f.range == pytest.approx(2.0 + FollowConfig().range_smoothing * 0.1)
    for k, t in enumerate((0.49, 0.56, 0.63)):  # the same far reading three frames running
        f.step(_pose(t=t), _track(t, 3.9, 0.0), None, t)
        assert (f.range == pytest.approx(3.9)) == (k == 2)
    # After a second without a range (feet cut off, say) the person may well be 1 m further.
    f.step(_pose(t=1.7), _track(1.7, 5.2, 0.0), None, 1.7)
    assert f.range == pytest.approx(3.9 + FollowConfig().range_smoothing * 1.3)


def test_a_person_cut_by_the_picture_is_taken_as_near_as_their_box_says():
    f = PersonFollower()
    for k in range(3):
        f.step(_pose(t=k * 0.07), _track(k * 0.07, 2.6, 0.0), None, k * 0.07)
    feet_cut = PersonTrack(0.21, 1, (100, 40, 150, 160), True, None, 0.0, None, cut_below=True)
    f.step(_pose(t=0.21), feet_cut, None, 0.21)
    assert f.range == pytest.approx(2.0)  # no nearer than the feet would show
    # Head cut off too: the box's width says 0.46 m. Once could be a loose box (unseen8181
    # walk 1402); three frames in a row are taken.
    ranges = []
    for k in range(3):
        t = 0.28 + 0.07 * k
        head_cut = PersonTrack(t, 1, (60, 0, 200, 160), True, None, 0.0, None,
                               cut_below=True, width_range_m=0.46)
        cmd = f.step(_pose(t=t), head_cut, None, t)
        ranges.append(f.range)
    assert ranges[:2] == [pytest.approx(2.0)] * 2
    assert f.range == pytest.approx(0.46) and cmd.vx < 0  # backs away


def test_follower_backs_off_slowly_and_stops_for_an_obstacle_before_the_person():
    f = PersonFollower()
    cmd = f.step(_pose(), _track(0.0, 0.8, 0.0), None, 0.0)
    assert -0.41 < cmd.vx < 0
    f = PersonFollower()
    d = WindowDistances(0.0, 3.0, 0.3, 0.3)  # something close ahead and right, person at 4 m
    cmd = f.step(_pose(), _track(0.0, 4.0, 0.0), d, 0.0)
    assert cmd.vx <= 0.0 and cmd.vy > 0  # stops, slides left


def test_a_person_seen_whole_ahead_keeps_the_way_open_through_a_missed_detection():
    # A narrow corridor's walls read 0.8 m in the centre window, the person 4 m ahead.
    def near(t):
        return WindowDistances(t, 1.5, 0.8, 1.5)

    vx = {}
    for bearing in (0.0, 0.4):  # on the axis, and 23° off it (nothing says the way is open)
        f = PersonFollower()
        for k in range(5):  # walking away, seen whole
            t = k * 0.1
            f.step(_pose(t=t), _track(t, 4.0 + 0.1 * k, bearing), near(t), t)
        vx[bearing] = f.step(_pose(t=0.5), _track(0.5, None, bearing, seen=False), near(0.5),
                             0.5).vx
    assert vx[0.0] > 1.0  # no creeping: they were in plain view a moment ago
    assert vx[0.4] <= 0.3 + 1e-9


def test_follower_trails_then_searches_when_the_person_is_lost():
    f = PersonFollower()
    f.step(_pose(), _track(0.0, 3.0, -0.2), None, 0.0)  # last seen ahead, a little left
    cmd = f.step(_pose(t=1.0), None, None, 1.0)
    assert cmd.state == TRAILING and cmd.vx > 0  # on to where they were
    cmd = f.step(_pose(x=2.9, y=0.6, t=5.0), None, None, 5.0)
    assert cmd.state == SEARCHING and cmd.yaw_rate > 0  # they went left: look left
    assert cmd.lost_s == pytest.approx(5.0)


def test_a_person_lost_near_and_in_plain_sight_is_looked_for_at_a_creep():
    """A wide hall: the person walks away east at 1 m/s, 40° right of the camera's axis, and
    is lost. Three seconds on, where they should be is 3-4 m away either way; lost at 2.5 m
    the drone chases it, lost at 0.9 m they were beside it, out of the picture, and it
    creeps while it turns to look."""
    def free(x, y):
        return -5 <= x <= 30 and -5 <= y <= 5

    def clearance(x, y):
        return min(x + 5, 30 - x, y + 5, 5 - y)

    def chase(rng):
        f = PersonFollower(free=free, clearance=clearance)
        for k in range(10):
            t = 0.1 * k
            f.step(_pose(t=t), _track(t, rng + 0.1 * k, 0.7, math.pi / 2), None, t)
        return f.step(_pose(t=3.9), None, None, 3.9)

    far, near = chase(1.6), chase(0.2)
    assert far.state == near.state == TRAILING
    assert math.hypot(far.vx, far.vy) > 1.0
    assert math.hypot(near.vx, near.vy) <= FollowConfig().slow_speed + 1e-9


def test_follower_looks_round_the_corner_a_person_walked_round():
    """An L-shaped corridor: east along y = 0, then north at x = 5. The person walks east to
    the corner and is lost there; the camera turns to where they should be (north, round the
    corner), not straight on or to a fixed side, and the drone follows them there; with no
    corridor to bend into it looks on."""
    def free(x, y):
        return (-1 <= y <= 1 and -1 <= x <= 6) or (4 <= x <= 6 and -1 <= y <= 10)

    f = PersonFollower(free=free)
    for k in range(6):  # seen walking east at 1 m/s, from 2 m to 4.5 m past the drone at x = 0
        f.step(_pose(t=k * 0.5), _track(k * 0.5, 2.0 + 0.5 * k, 0.05), None, k * 0.5)
    ahead = f.predicted(3.0)
    assert ahead[1] > 1.0 and 4 <= ahead[0] <= 6  # round the corner: past the east corridor
    cmd = f.step(_pose(x=1.0, t=4.5), None, None, 4.5)
    assert cmd.state == TRAILING and cmd.yaw_rate > 0  # flying on, the camera turned left
    last = f.trail[-1]  # where they were last seen
    for k in range(1, 13):
        u, t = k / 12, 4.5 + 0.125 * k
        cmd = f.step(_pose(x=1.0 + u * (last[0] - 1.0), y=u * last[1], t=t), None, None, t)
    # There, 3.5 s after the last sighting: on after where they should be, round the corner
    # (left, north), the camera turning that way.
    assert cmd.state == TRAILING and cmd.vy > 0.3 and cmd.yaw_rate > 0
    # Past predict_s (6 s): no guess is trusted; hover at the last sighting and search.
    cmd = f.step(_pose(x=last[0], y=last[1], t=9.0), None, None, 9.0)
    assert cmd.state == SEARCHING and cmd.vx == cmd.vy == 0.0 and cmd.yaw_rate != 0
    straight = PersonFollower(free=lambda x, y: -1 <= y <= 1 and -1 <= x <= 60)
    for k in range(6):
        straight.step(_pose(t=k * 0.5), _track(k * 0.5, 2.0 + 0.5 * k, 0.05), None, k * 0.5)
    x, y = straight.predicted(2.0)  # on along the corridor at their pace
    last = straight.trail[-1]
    assert x - last[0] == pytest.approx(2.0 * straight.walking_speed(), abs=0.25)
    assert abs(y - last[1]) < 0.3


def test_a_person_read_at_a_wall_is_walked_on_from_the_floor_beside_it():
    """A range a few tenths long puts the person nearer the corridor's end wall than the free
    test's margin, as they turn the corner there (office walk 2): their predicted walk still
    goes round it, from the nearest open floor, instead of staying at the wall."""
    def free(x, y):  # the L corridor of _l_corridor, 0.25 m in from its walls
        return (-0.35 <= y <= 0.35 and -1 <= x <= 5.35) or (4.65 <= x <= 5.35 and -0.35 <= y <= 10)

    f = PersonFollower(free=free)
    f._pos, f._last_vel, f._last_bearing = (0.0, 5.5, 0.0), (1.0, 0.0), -0.1
    walk = f._walk_on(3.0)
    assert free(*walk[0]) and math.dist(walk[0], (5.5, 0.0)) <= 0.2 + 1e-9
    assert walk[-1][1] > 2.0 and 4.65 <= walk[-1][0] <= 5.35  # round the corner, north
    f._pos = (0.0, 3.0, 0.0)  # a sighting on open floor is walked on from where it is
    assert f._walk_on(1.0)[0] == (3.0, 0.0)


def test_a_box_cut_at_the_top_gives_its_width_not_its_bottom_edge_as_the_range():
    """A person whose head is out of the picture is too near (at cruise height) for their
    feet to be in it: the box's bottom edge is not their feet, and the width says the range
    (unseen6262 walk 305: read 1.9 m at 0.6 m, crept into)."""
    f = PersonFollower()
    for k in range(4):
        f.step(_pose(t=0.1 * k), _track(0.1 * k, 2.0, 0.0), None, 0.1 * k)
    for t in (0.4, 0.47, 0.54):  # three in a row: a jump that near is doubted once
        near = PersonTrack(t, 1, (60, 0, 166, 146), True, None, 0.0, None, feet_angle=0.48,
                           width_range_m=0.6)
        f.step(_pose(t=t), near, None, t)
    assert f.range == pytest.approx(0.6)
    fresh = PersonFollower()  # the head in the picture: the bottom edge is where they stand
    fresh.step(_pose(), PersonTrack(0.0, 1, (100, 40, 140, 146), True, None, 0.0, None,
                                    feet_angle=0.48), None, 0.0)
    assert fresh.range == pytest.approx(1.0 / math.tan(0.48))


def test_a_sighting_read_at_a_wall_goes_on_the_trail_from_the_floor_beside_it():
    """A range that puts the person a little nearer a wall than the free test allows still
    ends the trail, at the open floor beside it (ring walk 101: left off, the trail's end
    stayed 1.9 m beyond a person who had turned back, and the drone flew on into them); one
    that puts them deep inside a wall does not."""
    f = PersonFollower(free=lambda x, y: abs(y) <= 0.35 and -1 <= x <= 20)
    f.trail = [(3.0, 0.0)]
    f._to_trail(3.6, 0.45)
    assert len(f.trail) == 2 and math.dist(f.trail[-1], (3.6, 0.45)) <= 0.1 + 1e-9
    assert f.free(*f.trail[-1])
    f._to_trail(4.2, 1.5)  # 1.15 m into the wall
    assert len(f.trail) == 2


def _l_corridor(x, y):
    """East along y = 0 (1.2 m wide) to x = 5, then north (x 4.4–5.6)."""
    return (-0.6 <= y <= 0.6 and -1 <= x <= 5.6) or (4.4 <= x <= 5.6 and -0.6 <= y <= 10)


def test_follower_flies_straight_to_the_farthest_trail_point_in_a_clear_line():
    f = PersonFollower(free=_l_corridor)
    f.trail = [(3.0, 0.0), (4.0, 0.0), (5.0, 0.0), (5.0, 1.0), (5.0, 2.0), (5.0, 3.0)]
    point, length = f._trail_ahead(_pose(x=2.0))
    assert point == (5.0, 0.0)  # the corner: the wall hides what is beyond
    assert length == pytest.approx(3.0 + 3.0)
    point, _ = f._trail_ahead(_pose(x=4.9, y=0.2))  # at the corner, slightly past it
    assert point == (5.0, 3.0)  # round it, not back to the points it has passed
    assert f.trail == [(5.0, 3.0)]
    no_map = PersonFollower()  # without a map, point by point
    no_map.trail = [(3.0, 0.0), (4.0, 0.0), (5.0, 0.0)]
    assert no_map._trail_ahead(_pose(x=2.0))[0] == (3.0, 0.0)


def _l_clearance(x, y):
    """Metres to the walls of ``_l_corridor``'s two corridors (the deeper one)."""
    east = min(0.6 - abs(y), x + 1, 5.6 - x)
    north = min(0.6 - abs(x - 5.0), y + 0.6, 10 - y)
    return max(east, north)


def test_follower_closes_in_before_the_person_turns_a_corner_out_of_sight():
    """The L corridor: the person walks east at 1 m/s to 0.2 m short of the corner's middle,
    2 m ahead of the drone. Where the corridor turns, they will be round the corner in a
    second, hidden by its inner wall: the drone closes in to ``corner_distance`` at once (2 m
    behind, it would see them again only 2 s later). In a straight corridor it keeps 2 m."""
    def run(free, clearance, ranges):
        f = PersonFollower(FollowConfig(feed_forward=False), free=free, clearance=clearance)
        for k, rng in enumerate(ranges):
            t = 0.1 * k
            cmd = f.step(_pose(x=2.8, t=t), _track(t, rng, 0.0), None, t)
        return cmd

    def straight(x, y):
        return -0.6 <= y <= 0.6 and -1 <= x <= 60

    away = [1.1 + 0.1 * k for k in range(10)]  # ends 2 m ahead, 0.2 m short of the turn
    corner = run(_l_corridor, _l_clearance, away)
    plain = run(straight, lambda x, y: 0.6 - abs(y), away)
    assert plain.vx < 0.1  # at the set distance (the smoothed range a little short)
    assert corner.vx - plain.vx == pytest.approx(2.0 - FollowConfig().corner_distance, abs=0.1)


def test_follower_lost_near_the_person_stops_short_of_what_it_reads_ahead():
    """Seen last 0.7 m ahead, then lost: it goes on to where they were at a creep, and a
    centre reading in the danger zone stops it. Seen, a reading beyond ``range - 0.6`` would
    be the person themselves; lost, it is whatever it reads (office walk 4 with the deck and
    the re-localiser: the last range let the drone fly on into the person read at 0.25 m)."""
    def run(centre):
        f = PersonFollower()
        f.step(_pose(), _track(0.0, 0.7, 0.0), WindowDistances(0.0, 2.0, 2.0, 2.0), 0.0)
        return f.step(_pose(), None, WindowDistances(1.0, 2.0, centre, 2.0), 1.0)

    clear, near = run(2.0), run(0.3)
    assert clear.state == TRAILING and clear.vx > 0.2  # on to where they were
    assert near.state == TRAILING and near.vx <= 0.0


def test_follower_creeps_past_something_near_ahead_beside():
    """A side window reading in the danger zone (the inner corner of a turn being cut):
    no faster than the creep, and pushed away from it."""
    f = PersonFollower()
    cmd = f.step(_pose(), _track(0.0, 4.0, 0.0), WindowDistances(0.0, 0.3, 2.0, 2.0), 0.0)
    assert cmd.vx <= FollowConfig().slow_speed + 1e-9 and cmd.vy < 0


def test_follower_does_not_fly_into_a_wall_a_misread_window_pushes_it_to():
    """1.2 m corridor along x; the drone 0.45 m left of its axis (0.15 m from the wall);
    the right window misreads near, which pushes the drone left, into the wall."""
    def clearance(x, y):
        return 0.6 - abs(y)

    misread = WindowDistances(0.0, 2.0, 2.0, 0.3)
    guarded, unguarded = (f.step(_pose(y=0.45, t=0.05), _track(0.05, 3.0, 0.0), misread, 0.05)
                          for f in (PersonFollower(clearance=clearance), PersonFollower()))
    assert unguarded.vy > 0.2  # the push, left, toward the wall
    assert guarded.vy <= 1e-9 and guarded.vx > 0.3  # not toward the wall; on along the corridor


# ------------------------------------------------------------------ dry runs
def test_follow_dry_run_keeps_a_walker_in_view():
    from groundstation.sim.dryrun import dry_run_follow
    m = load_map(LAB)
    walk = ([(2.2, 0.0), (9.0, 0.0)], (0.0, 0.0, 0.0))
    for deck in (False, True):
        r = dry_run_follow(m, seed=0, walk=walk, detector="oracle", heading_model=None,
                           progress=lambda line: None, extra_people=False, start_after=3.0,
                           multiranger=deck, relocalise=True)
        assert r.error is None and r.collisions == 0
        assert r.in_view > 0.9
        # It followed: the drone ended near where the walk ended, not where it started.
        t, x, y, px, py = r.trajectory[-1]
        assert x > 4.0
        # Asked to, with the deck, its side ranges correct the estimate on the walls.
        assert (r.report.wall_fixes > 0) == deck


def test_follow_cli_refuses_bad_input():
    def run(*args):
        return subprocess.run([sys.executable, "-m", "groundstation", "follow", *args],
                              capture_output=True, text=True, cwd=ROOT, timeout=120)
    r = run("--dry-run", "--heading", "nope.pt")
    assert r.returncode == 2 and "nope.pt" in r.stderr and len(r.stderr.strip().splitlines()) == 1
    r = run("--uri", "radio://0/80/2M", "--detector", "oracle", "--heading", "none")
    assert r.returncode == 2 and "--dry-run" in r.stderr
    r = run("--dry-run", "--from", "dock")
    assert r.returncode == 2 and "--from is for real flights" in r.stderr
    r = run("--uri", "radio://0/80/2M", "--from", "nowhere", "--heading", "none")
    assert r.returncode == 2 and "no place called 'nowhere'" in r.stderr


def test_the_obstacle_network_reads_a_frame_after_the_people_pipeline():
    # On 2 cores the two networks side by side slowed the detector the setpoint waits for:
    # follow hands each frame on to the obstacle network once its track is out.
    import asyncio

    from groundstation.channels import Latest
    from groundstation.following import run_person_perception
    from groundstation.types import Frame

    order = []

    class Perception:
        name = "people:test"

        def __call__(self, frame):
            order.append(("track", frame.seq))
            return frame.seq

    async def main():
        frames, tracks, then = Latest("frames"), Latest("people"), Latest("after")

        async def obstacle_network():
            seen = then.version
            while True:
                frame = await then.next(seen)
                seen = then.version
                assert tracks.value == frame.seq  # its track was out first
                order.append(("obstacles", frame.seq))

        tasks = [asyncio.create_task(run_person_perception(frames, Perception(), tracks, then)),
                 asyncio.create_task(obstacle_network())]
        await asyncio.sleep(0.01)  # both waiting
        for k in range(3):
            frames.publish(Frame(k / 15, None, k, "test"))
            for _ in range(20):
                await asyncio.sleep(0.005)
                if ("obstacles", k) in order:
                    break
        for t in tasks:
            t.cancel()
        await asyncio.gather(*tasks, return_exceptions=True)

    asyncio.run(main())
    assert order == [(w, k) for k in range(3) for w in ("track", "obstacles")]



def test_the_follower_tests_points_in_arrays_as_the_map_does_one_by_one():
    """``frees`` (the map's clearances for many points at once, as follow flights pass it)
    gives the same predicted walks and lines of sight as ``free`` point by point."""
    m = load_map("maps/lab.yaml")
    one = PersonFollower(free=lambda x, y: m.is_free(x, y, margin=0.25))
    many = PersonFollower(free=lambda x, y: m.is_free(x, y, margin=0.25),
                          frees=lambda xs, ys: m.clearances(xs, ys) >= 0.25)
    rng = np.random.default_rng(5)
    turned = 0
    for _ in range(60):
        x, y = rng.uniform(0, 30), rng.uniform(-8, 8)
        a, bearing = rng.uniform(-math.pi, math.pi), float(rng.choice([-0.2, 0.2]))
        for f in (one, many):
            f._pos, f._last_vel = (0.0, x, y), (math.cos(a), math.sin(a))
            f._heading_xy, f._last_bearing = None, bearing
        walk = many._walk_on(4.0)
        assert walk == one._walk_on(4.0) == _walk_point_by_point(one, 4.0)
        turned += len(walk) > 2 and abs(math.atan2(walk[-1][1] - walk[-2][1],
                                                   walk[-1][0] - walk[-2][0]) - a) > 0.3
        b = (rng.uniform(0, 30), rng.uniform(-8, 8))
        assert many._clear((x, y), b) == one._clear((x, y), b)
    assert turned >= 3  # walks that turn with a corridor were among them


def _walk_point_by_point(f, most_m):
    """``PersonFollower._walk_on`` as it was written before its points went in arrays: the
    open run each way stepped out 0.3 m at a time with the scalar ``free``."""
    from groundstation.control.follow import PATH_STEP_M, TURNS_DEG
    _, x, y = f._pos
    heading = math.atan2(f._last_vel[1], f._last_vel[0])
    side = -1.0 if f._last_bearing > 0 else 1.0
    x, y = f._onto_floor(x, y) or (x, y)  # a start within the free test's margin of a wall
    path = [(x, y)]

    def run(a, most=3.0):
        d = 0.3
        while d <= most and f.free(x + d * math.cos(a), y + d * math.sin(a)):
            d += 0.3
        return d - 0.3

    known = 0.0
    for _ in range(int(most_m / PATH_STEP_M)):
        turn = 0
        if known < 1.5:
            known = run(heading)
        if known < 1.5:
            runs = {t: run(heading + math.radians(t * side)) for t in TURNS_DEG}
            turn = next((t for t in TURNS_DEG if runs[t] >= 1.5), max(runs, key=runs.get))
            if runs[turn] < 0.3:
                break
            known = runs[turn]
        heading += math.radians(turn * side)
        x, y = x + PATH_STEP_M * math.cos(heading), y + PATH_STEP_M * math.sin(heading)
        known -= PATH_STEP_M
        path.append((x, y))
    return path


def test_follow_relocalises_on_the_deck_only_when_asked(dry_run_keywords, monkeypatch, capsys):
    """``--relocalise`` (off by default): with a Multi-ranger deck, ``follow`` and ``eval
    follow`` correct the Flow deck's estimate on the walls, as ``fly`` does."""
    import json

    from groundstation import cli
    from groundstation.sim import dryrun
    argv = ["follow", "--dry-run", "--perception", "oracle", "--detector", "oracle"]
    assert dry_run_keywords(argv)["relocalise"] is False
    assert dry_run_keywords(argv + ["--multiranger", "--relocalise"])["relocalise"] is True
    kits = []

    def follow(*a, relocalise=False, **kw):
        kits.append(relocalise)
        return dryrun.FollowRunResult(None, None, 1.0, 0.1, 0, "", 10.0, [], 1.0, 1.0, {})
    monkeypatch.setattr(dryrun, "dry_run_follow", follow)
    assert cli.main(["eval", "follow", "--maps", "maps/lab.yaml", "--n", "1", "--jobs", "1",
                     "--perception", "oracle", "--detector", "oracle", "--no-ablation",
                     "--multiranger", "--relocalise", "--json"]) == 0
    out = capsys.readouterr().out
    assert "the estimate corrected on the walls" in out
    assert json.loads(out.strip().splitlines()[-1])["relocalise"] is True and kits == [True]


def _tee(x, y):
    """A corridor east along y = 0 (1.2 m wide) and a narrow one south off it (x 4.6-5.4)."""
    return (-0.6 <= y <= 0.6 and -1 <= x <= 10) or (4.6 <= x <= 5.4 and -6 <= y <= 0.6)


def _sighting(drone, person, t):
    """The track of a person at map point ``person`` seen from ``drone`` (facing east)."""
    dx, dy = person[0] - drone[0], person[1] - drone[1]
    return _track(t, math.hypot(dx, dy), -math.atan2(dy, dx))


def test_a_person_read_beyond_a_wall_is_put_back_along_the_line_of_sight():
    """Turning into a narrow corridor, the person is read 0.4 m too far: beyond its wall.
    The floor nearest that reading is the wide corridor's; along the line of sight (the
    bearing holds, the range is what is misread) it is the narrow one's, and their walk,
    once they are lost, goes on down it."""
    f = PersonFollower(FollowConfig(range_smoothing=1.0), free=_tee)  # readings as read
    drone = (3.0, 0.3)
    for k, person in enumerate([(5.7, 0.1), (5.75, -0.45), (5.8, -1.0)]):
        f.step(_pose(*drone, t=0.5 * k), _sighting(drone, person, 0.5 * k), None, 0.5 * k)
    x, y = f.predicted(2.0)
    assert 4.6 <= x <= 5.4 and y < -1.5  # down the narrow corridor


def test_a_lost_person_is_not_predicted_to_walk_back_past_the_drone():
    """Read nearer and nearer while they walked on (a box growing at a corner), a person seems
    to walk at the drone. Walking at it, they would still be in the picture: lost, their
    walk keeps only the rest of that velocity (across the line of sight), and does not come
    back at the drone."""
    f = PersonFollower(FollowConfig(range_smoothing=1.0),
                       free=lambda x, y: abs(y) <= 5 and -10 <= x <= 20)  # a hall
    drone = (0.0, 0.0)
    for k, person in enumerate([(2.2, 0.0), (2.0, 0.3), (1.8, 0.6)]):
        f.step(_pose(*drone, t=0.5 * k), _sighting(drone, person, 0.5 * k), None, 0.5 * k)
    x, y = f.predicted(2.0)
    assert math.hypot(x, y) > math.hypot(1.8, 0.6) + 0.3 and y > 1.5  # on across, away


def test_the_follower_is_not_held_by_a_wall_each_corridor_puts_across_a_junction():
    """Where a corridor leaves another at 40°, each corridor's own walls (the map's
    ``clearance``) cross the junction's floor. Where by them every way within 60° nears a wall,
    the floor's own (``wall_distance``) decide (unseen99 walk 1004: held 14 s by such a wall
    while the person walked on); elsewhere the corridors' own still do."""
    from groundstation.maps import parse_map
    m = parse_map({"name": "y", "cruise_height": 1.0,
                   "places": [{"id": "a", "xy": [0, 0]}, {"id": "b", "xy": [10, 0]},
                              {"id": "c", "xy": [4, 5]}],
                   "corridors": [{"between": ["a", "b"], "width": 3.0},
                                 {"between": ["b", "c"], "width": 2.0}]})
    own = PersonFollower(free=lambda x, y: m.is_free(x, y, margin=0.25),
                         clearance=m.clearance, clearances=m.clearances)
    floor = PersonFollower(free=lambda x, y: m.is_free(x, y, margin=0.25),
                           clearance=m.clearance, clearances=m.clearances,
                           floor_clearance=m.wall_distance)
    # In the junction, facing down into the wide corridor: 0.39 m from the slanting
    # corridor's wall and the wide one's, both open floor here; 0.63 m from a real one.
    pose = Pose(0.0, 7.25, 1.5, 1.0, 225.0, 0.0, 0.0, 0)
    assert own._within_walls(pose, 0.5, 0.0) == (0.0, 0.0)
    assert floor._within_walls(pose, 0.5, 0.0) == pytest.approx((0.5, 0.0))
    # Facing the wedge between the corridors, 0.4 m from its wall: stopped either way.
    pose = Pose(0.0, 4.0, 1.1, 1.0, 90.0, 0.0, 0.0, 0)
    assert own._within_walls(pose, 1.0, 0.0) == floor._within_walls(pose, 1.0, 0.0) == (0, 0)

